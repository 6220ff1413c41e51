"""The start gate: a flip may start only with the robot lying upside down, flat and at rest.

Shared by the thrust_optimizer node (it refuses a self_right goal with the
reason) and the closed loop, so that both start an attempt at the same sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from rhex_flip.model.params import RobotParams
from rhex_flip.spec import param, validate


@dataclass(frozen=True)
class StartGateConfig:
    """When a self_right goal may start (thrust_optimizer's start_gate.* parameters)."""

    PREFIX: ClassVar[str] = "start_gate."
    max_pitch: float = param(0.0, "|pitch| at most this counts as lying on its back; 0: the steepest rest the "
                             "legs allow (a front leg straight down, asin(l / (d + front hip offset)))", "rad",
                             0.0, 1.5)
    max_up_z: float = param(-0.7, "base_link z's up-component at most this counts as upside down", "-", -1.0, 0.0)
    rest_rate: float = param(0.05, "|low-passed pitch rate| below this counts as at rest", "rad/s", 0.0, 1.0)
    rest_time: float = param(0.2, "at rest this long before a start", "s", 0.0, 10.0)
    rate_time_constant: float = param(0.05, "low-pass of the pitch rate against gyro noise", "s", 0.001, 1.0)

    def __post_init__(self):
        validate(self)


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
        self.max_pitch = config.max_pitch or propped_pitch(robot)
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

    def on_back(self) -> bool:
        """Lying on its back: upside down and flat enough (False before any estimate, or on NaN)."""
        return self.seen and self.up_z <= self.cfg.max_up_z and abs(self.pitch) <= self.max_pitch

    def at_rest(self) -> bool:
        """The low-passed pitch rate has stayed below rest_rate for rest_time."""
        return self.rest_since is not None and self.t - self.rest_since >= self.cfg.rest_time

    def refusal(self) -> str:
        c = self.cfg
        if not self.seen:
            return "no sensor data yet"
        if not self.on_back():
            return (f"not lying on its back (pitch {self.pitch:.2f} rad, at most {self.max_pitch:.2f}; "
                    f"body z up-component {self.up_z:.2f}, at most {c.max_up_z})")
        if not self.at_rest():
            return "not at rest"
        return ""
