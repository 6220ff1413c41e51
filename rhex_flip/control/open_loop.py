"""The paper's first-generation flipping controller (Sec. II-A, V-F), the baseline.

Open loop at the task level: each thrust, the legs track constant-velocity
sweeps with local PD loops; a thrust ends at the (crudely detected) maximum
pitch, which the state machine handles. No model, no tail-contact constraint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.spec import param, validate

from .flip_machine import Measurement, Phase, ThrustCommand


@dataclass(frozen=True)
class SweepConfig:
    """One sweep for every thrust; the defaults are the choice of bench.open_loop_tuning (the paper's rule)."""

    PREFIX: ClassVar[str] = "open_loop."

    speed: float = param(40.0, "open-loop leg sweep rate (toes pushed backward: phi decreasing)", "rad/s",
                         0.1, 50.0, name="sweep_speed")
    angle: float = param(2.5, "open-loop sweep length, after which the reference holds", "rad", 0.1, 6.3,
                         name="sweep_angle")
    kp: float = param(20.0, "open-loop PD stiffness per motor", "N m/rad", 0.0, 200.0)
    kd: float = param(0.5, "open-loop PD damping per motor", "N m s/rad", 0.0, 10.0)
    pair_speed_scale: tuple[float, float, float] = param(
        (1.0, 1.0, 1.0), "per pair factor on speed and angle (the sweep lasts angle/speed for every pair)", "-",
        0.0, 10.0, size=3, items="rear, middle, front", declared=False)
    pair_gain_scale: tuple[float, float, float] = param(
        (0.05, 1.0, 1.0), "per pair factor on kp and kd", "-", 0.0, 10.0, size=3, items="rear, middle, front",
        declared=False)

    def __post_init__(self):
        validate(self)


class OpenLoopSweep:
    """ThrustPolicy: PD tracking of phi_ref(t) = phi_0 - speed t for the legs in contact."""

    tail_constrained = False   # no tail constraint to spend: a retry would repeat the same sweeps

    def __init__(self, config: SweepConfig = SweepConfig()):
        self.cfg = config
        self._phi0 = np.zeros(3)
        self._t0 = 0.0

    def begin(self, m: Measurement, phase: Phase, tail_free: bool = False) -> None:
        self._phi0 = m.pair_angle()
        self._t0 = m.t

    def thrust(self, m: Measurement, active: np.ndarray, phase: Phase) -> ThrustCommand:
        c = self.cfg
        elapsed = min(m.t - self._t0, c.angle / c.speed)
        moving = (m.t - self._t0) < c.angle / c.speed
        v = c.speed * np.asarray(c.pair_speed_scale, dtype=float)
        g = np.asarray(c.pair_gain_scale, dtype=float)
        ref = self._phi0 - v * elapsed
        err = kin.wrap(ref - m.pair_angle())
        per_motor = g * (c.kp * err + c.kd * ((-v if moving else 0.0) - m.pair_speed()))
        return ThrustCommand(pair_torque=np.where(active, 2.0 * per_motor, 0.0), status="open_loop")

    def commanded(self, m: Measurement, phase: Phase, motor_torque: np.ndarray) -> None:
        """Open loop: what was sent does not feed back."""

    def friction(self) -> tuple:
        return math.nan, None
