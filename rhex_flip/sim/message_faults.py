"""Message faults of the simulated hardware: IMU messages dropped, sensor messages late.

imu_drop_rate drops each IMU message with that probability, from a stream of
its own (seeded: the same seed drops the same samples, and the plant's noise
streams stay as they were). latency holds every IMU and joint-state message
back that long on the node's clock (so rounded up to whole control periods;
the stamp stays the sample's), as a late message would be: it does arrive,
later.
"""
from __future__ import annotations

from collections import deque

import numpy as np

# rhex_sim's parameter names of these faults (the closed loop reads its presets by them too)
SENSOR_LATENCY, IMU_DROP_RATE = "fault.sensor_latency", "fault.imu_drop_rate"


class SensorMessageFaults:
    def __init__(self, latency: float = 0.0, imu_drop_rate: float = 0.0, seed: int = 1):
        self.latency = latency              # [s]
        self.imu_drop_rate = imu_drop_rate  # [-]
        self._rng = np.random.default_rng([seed, 7])
        self._line = deque()                # (release time [s], stamp [ns], joints, imu or None)

    def drop_imu(self) -> bool:
        """Whether this sample's IMU message is lost (one draw per sample when the fault is on)."""
        return self.imu_drop_rate > 0.0 and self._rng.random() < self.imu_drop_rate

    def push(self, now: float, stamp: int, joints, imu) -> None:
        """A sample's messages taken at node time now [s] (imu None: dropped)."""
        self._line.append((now + self.latency - 1e-9, stamp, joints, imu))

    def due(self, now: float):
        """The (stamp, joints, imu or None) whose time has come at node time now [s], oldest first."""
        while self._line and self._line[0][0] <= now:
            _, stamp, joints, imu = self._line.popleft()
            yield stamp, joints, imu

    def clear(self) -> None:
        self._line.clear()
