"""Duty bookkeeping of the simulated motor drivers: actuation delay and watchdog.

The real loop samples at t_k and the duty computed from that sample acts from
about t_k+1: the latch applies each answer one control period after it
arrives. A duty older than the watchdog timeout (in the driver's clock) is
replaced by zero, as the robot's motor drivers do when commands stop.
"""
from __future__ import annotations

import numpy as np

ZERO = np.zeros(6)


class DutyLatch:
    def __init__(self, timeout: float = 0.02, delay_steps: int = 1):
        self.timeout = timeout
        self.delay_steps = delay_steps
        self._queue: list[tuple[np.ndarray, float]] = []
        self._active: tuple[np.ndarray, float] | None = None
        self.watchdog_trips = 0
        self.last_received: float | None = None   # [s] when the newest command arrived

    def receive(self, duty, t: float) -> None:
        """A duty command (6,) arrived at time t [s]."""
        self._queue.append((np.asarray(duty, dtype=float), t))
        self.last_received = t

    def for_next_step(self, t: float) -> np.ndarray:
        """The duty to hold during the step that starts at t."""
        while len(self._queue) > self.delay_steps:
            self._active = self._queue.pop(0)
        if self._active is None:
            return ZERO
        duty, t_rx = self._active
        if t - t_rx > self.timeout + 1e-9:
            self.watchdog_trips += 1
            self._active = None
            return ZERO
        return duty

    def clear(self) -> None:
        self._queue.clear()
        self._active = None
