"""Stamp and clock conversions shared by the nodes."""
import time


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def wall_ns() -> int:
    return time.monotonic_ns()
