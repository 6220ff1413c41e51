"""Torque command -> PWM duty per motor, the inverse amplifier model (eq. 17).

Safety rules live here, not in the node: a torque command older than the
timeout, stale or missing hip speeds or battery voltage, or any non-finite
value yields zero duty for the affected motors; the duty is clipped to
[-1, 1]. Times are in seconds of whatever clock the caller uses.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rhex_flip.model.motor import duty_from_torque
from rhex_flip.model.params import RobotParams
from rhex_flip.spec import all_finite

N_MOTORS = 6


@dataclass
class DutyMapperStatus:
    """Counters of what the mapper refused, for diagnostics."""

    rejected_torque: int = 0     # torque messages with a wrong size or non-finite values
    rejected_joint_state: int = 0
    rejected_battery: int = 0
    stale_zeroed: int = 0        # outputs zeroed because an input was too old or missing
    clipped: int = 0             # motor outputs clipped to [-1, 1]
    last_error: str = ""


@dataclass
class DutyMapper:
    """Holds the latest inputs and maps them to six duties on demand."""

    robot: RobotParams
    command_timeout: float = 0.02   # [s] torque command older than this -> zero duty
    state_timeout: float = 0.02     # [s] hip speeds older than this -> zero duty
    battery_timeout: float = 1.0    # [s] battery voltage older than this -> zero duty
    status: DutyMapperStatus = field(default_factory=DutyMapperStatus)

    def __post_init__(self):
        self._tau = None
        self._tau_t = -np.inf
        self._speed = None
        self._speed_t = -np.inf
        self._v_s = None
        self._v_t = -np.inf

    def _reject(self, counter: str, why: str) -> bool:
        setattr(self.status, counter, getattr(self.status, counter) + 1)
        self.status.last_error = why
        return False

    def set_torque(self, motor_torque, t: float) -> bool:
        """Latest per-motor torque command [N m] received at time t; False if rejected."""
        tau = np.asarray(motor_torque, dtype=float)
        if tau.shape != (N_MOTORS,):
            return self._reject("rejected_torque", f"torque command has {tau.size} entries, expected 6")
        if not all_finite(tau):
            return self._reject("rejected_torque", "torque command holds NaN or Inf")
        self._tau, self._tau_t = tau, t
        return True

    def set_hip_speeds(self, velocity, t: float) -> bool:
        """Hip speeds phi_dot [rad/s] in hip order, measured at time t."""
        v = np.asarray(velocity, dtype=float)
        if v.shape != (N_MOTORS,) or not all_finite(v):
            return self._reject("rejected_joint_state", "joint state velocity is not 6 finite values")
        self._speed, self._speed_t = v, t
        return True

    def set_battery(self, voltage: float, t: float) -> bool:
        """Measured battery voltage v_s [V] at time t."""
        if not np.isfinite(voltage) or not 0.0 < voltage < 100.0:
            return self._reject("rejected_battery", f"battery voltage {voltage} is not in (0, 100) V")
        self._v_s, self._v_t = float(voltage), t
        return True

    def command_fresh(self, now: float) -> bool:
        """True while the torque command is younger than the timeout."""
        return self._tau is not None and now - self._tau_t <= self.command_timeout

    def duty(self, now: float) -> np.ndarray:
        """Six duties in [-1, 1] for time now: eq. (17), or zeros when any input is stale."""
        fresh = (self.command_fresh(now)
                 and self._speed is not None and now - self._speed_t <= self.state_timeout
                 and self._v_s is not None and now - self._v_t <= self.battery_timeout)
        if not fresh:
            self.status.stale_zeroed += 1
            return np.zeros(N_MOTORS)
        d = duty_from_torque(self.robot, self._tau, self._speed, self._v_s)
        over = np.abs(d) > 1.0
        if over.any():
            self.status.clipped += int(over.sum())
        return np.clip(d, -1.0, 1.0)
