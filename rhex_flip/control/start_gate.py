"""The start gate: a flip may start only with the robot lying upside down, flat and at rest.

Shared by the thrust_optimizer node (it refuses a self_right goal with the
reason) and the closed loop, so that both start an attempt at the same sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from rhex_flip.model.params import RobotParams


@dataclass(frozen=True)
class StartGateConfig:
    max_pitch: float | None = None   # [rad] |pitch| at most this: lying on its back (None: propped_pitch)
    max_up_z: float = -0.7           # [-] base_link z's up-component at most this: upside down
    rest_rate: float = 0.05          # [rad/s] |low-passed pitch rate| below this counts as at rest
    rest_time: float = 0.2           # [s] ... for this long
    rate_time_constant: float = 0.05  # [s] low-pass of the pitch rate against gyro noise


def propped_pitch(robot: RobotParams) -> float:
    """[rad] the steepest rest on its back: a front leg straight down props the body on its tail corner.

    A fall can leave the robot so (legs anywhere); Pose I then lays it flat.
    The body's thickness and the toe radius are neglected.
    """
    return math.asin(min(1.0, robot.l / (robot.d + max(robot.leg_offsets))))


class StartGate:
    """Watches the estimated attitude each cycle; refusal() says why a start is not allowed now ("" if it is)."""

    def __init__(self, robot: RobotParams, config: StartGateConfig = StartGateConfig()):
        self.cfg = config
        self.max_pitch = propped_pitch(robot) if config.max_pitch is None else config.max_pitch
        self.rate_lp = 0.0
        self.rest_since: float | None = None
        self.pitch = math.nan
        self.up_z = math.nan
        self.t = math.nan
        self.seen = False

    def update(self, t: float, pitch: float, pitch_rate: float, up_z: float, dt: float) -> None:
        """One estimate: time [s], pitch [rad], pitch rate [rad/s], base_link z's up-component, period [s]."""
        c = self.cfg
        self.seen = True
        self.t, self.pitch = t, pitch
        self.up_z = up_z if math.isfinite(up_z) else math.nan
        self.rate_lp += (pitch_rate - self.rate_lp) * min(1.0, dt / c.rate_time_constant)
        if abs(self.rate_lp) >= c.rest_rate:
            self.rest_since = None
        elif self.rest_since is None:
            self.rest_since = t

    def refusal(self) -> str:
        c = self.cfg
        if not self.seen:
            return "no sensor data yet"
        if not (self.up_z <= c.max_up_z and abs(self.pitch) <= self.max_pitch):  # NaN: refused
            return (f"not lying on its back (pitch {self.pitch:.2f} rad, at most {self.max_pitch:.2f}; "
                    f"body z up-component {self.up_z:.2f}, at most {c.max_up_z})")
        if self.rest_since is None or self.t - self.rest_since < c.rest_time:
            return "not at rest"
        return ""
