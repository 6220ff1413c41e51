"""Random states in the flip's operating region (paper Sec. III-G), for benchmarks and tests.

Tail corner on the ground, pitch 0..1.4 rad; every leg whose hip is within
reach has its toe on the ground (rear toe ahead of its hip, middle and front
toes either side); velocities are those of the rigid model (toes stay on the
ground) and are kept only when they match the operating region: tail and
rear toe sliding forward (or the rear toe stuck), middle and front toes
sliding backward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rhex_flip.control.flip_machine import Measurement
from rhex_flip.model import kinematics as kin
from rhex_flip.model.dynamics import OPERATING_REGION, Contact
from rhex_flip.model.params import RobotParams


@dataclass(frozen=True)
class OperatingState:
    """A rigid-model state of the flip, per leg pair (rear, middle, front); SI units, docs/CONVENTIONS.md."""

    alpha: float                 # [rad] pitch, nose-up positive
    alpha_dot: float             # [rad/s]
    phi: np.ndarray              # (3,) [rad] pair hip angles
    phi_dot: np.ndarray          # (3,) [rad/s] pair hip speeds
    v_s: float                   # [V] battery voltage
    in_contact: np.ndarray       # (3,) bool: the pair's toe is on the ground
    contact: Contact             # SLIDING or STUCK_REAR
    y_t_dot: float | None = None  # [m/s] tail corner speed (SLIDING)

    def measurement(self, t: float = 0.0) -> Measurement:
        """What the thrust policy sees in this state: exact estimates, both motors of a pair alike, legs uncompressed."""
        return Measurement(t, self.alpha, self.alpha_dot, 0.0, np.repeat(self.phi, 2), np.repeat(self.phi_dot, 2),
                           self.v_s, self.in_contact.copy(), self.contact is Contact.STUCK_REAR, np.zeros(3))


def contact_toe_angles(robot: RobotParams, alpha: float, rng, ahead=(True, None, None)) -> np.ndarray:
    """Toe angles putting every reachable toe on the ground with the tail down; NaN for legs in flight.

    ahead[i]: True toe ahead of its hip, False behind, None either (random).
    """
    hip_z = kin.com_from_tail(robot, alpha)[1] + np.asarray(robot.leg_offsets) * math.sin(alpha)
    gamma = np.full(3, np.nan)
    for i in range(3):
        if 0.0 < hip_z[i] < robot.l:
            g = math.asin(hip_z[i] / robot.l)
            side = ahead[i] if ahead[i] is not None else bool(rng.random() < 0.5)
            gamma[i] = g if side else math.pi - g
    return gamma


def rigid_rates(robot: RobotParams, alpha: float, alpha_dot: float, gamma) -> np.ndarray:
    """gamma_dot keeping toes on the ground (tail down): l cos g_i gamma_dot_i = d/dt hip_z_i."""
    c, s = math.cos(alpha), math.sin(alpha)
    r_y = (robot.d + np.asarray(robot.leg_offsets)) * c - robot.h * s
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(gamma), alpha_dot * r_y / (robot.l * np.cos(gamma)), 0.0)


def random_state(robot: RobotParams, rng, contact: Contact, alpha_range=(0.0, 1.4), alpha_dot_range=(0.0, 8.0),
                 v_s_range=(20.0, 25.2), max_tries=1000) -> OperatingState:
    """One operating-region OperatingState for ``contact`` (SLIDING or STUCK_REAR); flight legs get random angles."""
    sl = OPERATING_REGION
    for _ in range(max_tries):
        alpha = rng.uniform(*alpha_range)
        alpha_dot = rng.uniform(*alpha_dot_range)
        gamma = contact_toe_angles(robot, alpha, rng)
        gamma_dot = rigid_rates(robot, alpha, alpha_dot, gamma)
        if np.abs(gamma_dot).max() > 60.0:
            continue
        on = np.isfinite(gamma)
        g = np.where(on, gamma, 0.5)
        if contact is Contact.STUCK_REAR:
            y_t_dot = kin.tail_velocity_stuck_rear(robot, alpha, alpha_dot, g, gamma_dot)
        else:
            y_t_dot = rng.uniform(0.05, 1.0)
        toe_v = kin.toe_velocities(robot, alpha, alpha_dot, g, gamma_dot, y_t_dot)
        first = 1 if contact is Contact.STUCK_REAR else 0
        if y_t_dot <= 0.0 or any(on[i] and toe_v[i] * sl.toes[i] <= 0.0 for i in range(first, 3)):
            continue
        # legs in flight: hip angles that keep their toes clear of the ground
        flight_gamma = rng.uniform(-0.5 * math.pi, 0.0, 3)
        gamma = np.where(on, gamma, flight_gamma)
        phi = kin.hip_angles(alpha, gamma)
        phi_dot = np.where(on, -alpha_dot - gamma_dot, rng.uniform(-10.0, 10.0, 3))
        return OperatingState(alpha, alpha_dot, phi, phi_dot, rng.uniform(*v_s_range), on, contact,
                              y_t_dot=y_t_dot if contact is Contact.SLIDING else None)
    raise RuntimeError("no operating-region state found")  # pragma: no cover
