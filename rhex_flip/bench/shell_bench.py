"""Per-sample cost of the composed controller in Python, without DDS: the four nodes of flip_controller on one
LocalBus, handed a robot at rest sample by sample.

Run: ``python -m rhex_flip.bench.shell_bench [--samples N] [--blocks K]``.

Each sample is what rhex_sim sends at 500 Hz (imu/data_raw and joint_states; battery every tenth), handed to
the bus's outside subscriptions directly at its stamp's wall time (paced as the robot runs, so that no input
reads stale), and timed from hand-over to return, so the figure is the nodes' own work: message checks, the cores,
building and handing on the messages, diagnostics. DDS, the executor and the recorder's publishes come on top
(latency_bench measures the whole). Printed: median and best microseconds per sample over K blocks of N
samples and the share of a 2 ms period, paced (how the robot runs: each sample after an idle gap) and back
to back (warm caches). model_bench times the cores alone.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from sensor_msgs.msg import BatteryState, Imu, JointState

from rhex_flip import suite
from rhex_flip.nodes.local_bus import LocalBus

PERIOD = 0.002   # [s]


class RestingRobot:
    """The simulator's messages for a robot lying still on its back, legs folded (stamps 2 ms apart)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.t0 = time.time_ns()
        self.names = [f"hip_{k}" for k in range(6)]

    def messages(self, k: int):
        ns = self.t0 + round(k * PERIOD * 1e9)
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, "imu_link"
        gyro, accel = self.rng.normal(0.0, 0.002, 3), self.rng.normal(0.0, 0.02, 3) + (0.0, 0.0, -9.81)
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = gyro.tolist()
        imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = accel.tolist()
        imu.orientation_covariance[0] = -1.0
        joints = JointState(name=self.names, position=[1.75] * 6, velocity=[0.0] * 6, effort=[0.0] * 6)
        joints.header.stamp = stamp
        battery = None
        if k % 10 == 0:
            battery = BatteryState(voltage=24.0)
            battery.header.stamp = stamp
        return imu, joints, battery


def run(samples: int = 1000, blocks: int = 5) -> tuple[list[float], list[float]]:
    """[us] per sample of each block (after a warm-up block): paced at 500 Hz, then back to back."""
    rclpy.init()
    try:
        bus = LocalBus()
        nodes = [suite.node_class(n)(bus=bus) for n in suite.CONTROLLER_NODES]
        robot, k = RestingRobot(), 0

        def feed(n, paced: bool = True) -> float:
            """[s] busy handing on n samples, each at its stamp's wall time (the nodes judge staleness by it), or
            back to back (stamps ahead of the clock: never stale)."""
            nonlocal k
            busy = 0.0
            for _ in range(n):
                imu, joints, battery = robot.messages(k)
                wait = (robot.t0 + k * PERIOD * 1e9 - time.time_ns()) * 1e-9
                if paced and wait > 0:
                    time.sleep(wait)
                t = time.perf_counter()
                bus.deliver("imu/data_raw", imu, nodes[0])
                bus.deliver("joint_states", joints, nodes[0])
                if battery is not None:
                    bus.deliver("battery", battery, nodes[0])
                busy += time.perf_counter() - t
                k += 1
            return busy
        feed(samples)
        paced = [feed(samples) / samples * 1e6 for _ in range(blocks)]
        back_to_back = [feed(samples, paced=False) / samples * 1e6 for _ in range(blocks)]
        for node in nodes:
            node.destroy_node()
        return paced, back_to_back
    finally:
        rclpy.try_shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--blocks", type=int, default=5)
    a = ap.parse_args(argv)
    print(f"composed controller nodes, robot at rest, {a.blocks} blocks of {a.samples} samples, no DDS:")
    for how, per in zip(("paced at 500 Hz", "back to back"), run(a.samples, a.blocks)):
        med = float(np.median(per))
        print(f"  {how:16s} median {med:5.0f} us per sample (best {min(per):.0f}), "
              f"{100 * med * 1e-6 / PERIOD:.0f} % of a {PERIOD * 1e3:g} ms period")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
