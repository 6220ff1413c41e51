"""A sensor stream's sample period, learnt from the time between consecutive samples.

The estimators integrate or difference per sample; a gap (a lost message) is
more than one period since the last sample and must not be mistaken for one
long period: the encoders' and the gyro's figures are per period, and what
the lost samples carried has to be bridged.
"""
from __future__ import annotations

import math

GAP_FACTOR = 1.5      # a step longer than this many periods has lost samples
LEARNING_RATE = 0.05  # per regular sample: the period follows a slow drift of the stamps' rate


class SamplePeriod:
    """Call update(dt) once per sample with the time since the last one."""

    def __init__(self):
        self.period = math.nan   # [s]
        self.lost = 0            # samples missing since construction

    def update(self, dt: float) -> int:
        """The number of samples lost before this one (0: it follows the last by one period)."""
        if not math.isfinite(self.period):
            self.period = dt
        if dt > GAP_FACTOR * self.period:
            lost = max(round(dt / self.period) - 1, 1)
            self.lost += lost
            return lost
        self.period += LEARNING_RATE * (dt - self.period)
        return 0
