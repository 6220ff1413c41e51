"""Resistive hip-motor and voltage-mode amplifier model (paper Sec. IV-B, Fig. 6).

Per motor: the amplifier is a resistor r_d in series with an ideal
transformer of duty d, so the armature sees d * v_s; the armature current
i = (d v_s - e) / (r_a + r_d) with back-EMF e = phi_dot / (m_g K_s); the gear
delivers hip torque tau = h_g K_tau i / m_g. Hip speed phi_dot [rad/s] and
torque tau [N m] follow docs/CONVENTIONS.md.
"""
from __future__ import annotations

import numpy as np

from .params import RobotParams


def back_emf(p: RobotParams, phi_dot):
    """Motor back-EMF [V] at hip speed phi_dot [rad/s]."""
    return np.asarray(phi_dot, dtype=float) / (p.m_g * p.K_s)


def torque_from_duty(p: RobotParams, duty, phi_dot, v_s):
    """Hip torque of one motor [N m] for duty d at hip speed and battery voltage."""
    current = (np.asarray(duty, dtype=float) * v_s - back_emf(p, phi_dot)) / p.r_total
    return p.h_g * p.K_tau * current / p.m_g


def duty_from_torque(p: RobotParams, tau, phi_dot, v_s):
    """Eq. (17): duty that makes one motor deliver tau; not clipped to [-1, 1]."""
    tau = np.asarray(tau, dtype=float)
    return p.m_g * p.r_total * tau / (p.h_g * p.K_tau * v_s) + back_emf(p, phi_dot) / v_s


def motor_torque_limits(p: RobotParams, phi_dot, v_s):
    """Eq. (14): (lower, upper) hip torque of one motor [N m], the duty at -1 and +1."""
    return torque_from_duty(p, -1.0, phi_dot, v_s), torque_from_duty(p, 1.0, phi_dot, v_s)


def pair_torque_limits(p: RobotParams, phi_dot_pairs, v_s, scale=(1.0, 1.0, 1.0)):
    """Limits on the three leg-pair torques: motors_per_pair x (14), times the per-pair scale.

    phi_dot_pairs: the pair's hip speed (3,) [rad/s]. Returns (lower, upper), each (3,).
    """
    lo, hi = motor_torque_limits(p, phi_dot_pairs, v_s)
    s = np.asarray(scale, dtype=float) * p.motors_per_pair
    return lo * s, hi * s


def rotor_armature(p: RobotParams) -> float:
    """Rotor inertia reflected to the hip, J_r / m_g^2 [kg m^2]."""
    return p.rotor_inertia / (p.m_g * p.m_g)


def leg_inertia(p: RobotParams) -> float:
    """What one motor turns with its leg swinging free [kg m^2]: the rotor armature and the leg, a uniform
    rod about its hip, m_leg l^2 / 3."""
    return rotor_armature(p) + p.leg_mass * p.l * p.l / 3.0
