"""Stamp and clock conversions shared by the nodes."""
import time


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def clock_ns(clock) -> int:
    """A node's clock (rclpy ROSClock) now, in ns: without sim time that is the system clock, read directly
    (rclpy's Clock.now costs ~7 us; the recorder reads it once a message)."""
    return clock.now().nanoseconds if clock.ros_time_is_active else time.time_ns()


def wall_ns() -> int:
    return time.monotonic_ns()
