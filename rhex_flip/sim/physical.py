"""Physical quantities of the simulated robot derived from RobotParams (the legs' masses and damping:
model/legs.py).

Every number the MJCF needs that is not a robot.yaml constant is computed
here, once, from the constants (Table II/III, the legs of Sec. V) and the few
sim-only choices of config/sim.yaml; the reasoning sits next to each.
Frames and signs: docs/CONVENTIONS.md (base_link x to the nose, hip angle phi
about base_link +y, zero along base_link -z).
"""
from __future__ import annotations

import math

import numpy as np

from rhex_flip import suite
from rhex_flip.model.kinematics import touch_angle, wrap
from rhex_flip.model.legs import leg_masses
from rhex_flip.model.motor import rotor_armature, torque_from_duty
from rhex_flip.model.params import RobotParams

HIP_NAMES = suite.HIP_NAMES


def hip_positions(p: RobotParams) -> np.ndarray:
    """(6, 3) hip axis points in base_link: (d_i, +-leg_lateral_offset, 0), CONVENTIONS order.

    The hips lie on the midline height (the planar model's legs are attached
    along the body midline); left is base_link +y.
    """
    out = np.zeros((6, 3))
    for k in range(6):
        out[k, 0] = p.leg_offsets[k // 2]
        out[k, 1] = p.leg_lateral_offset if k % 2 == 0 else -p.leg_lateral_offset
    return out


def n_legs(p: RobotParams) -> int:
    """Number of legs: one per motor, motors_per_pair per planar leg pair."""
    return 3 * p.motors_per_pair


def body_mass(p: RobotParams) -> float:
    """Rigid body mass [kg]: the total m less the legs."""
    return p.m - n_legs(p) * p.leg_mass


def body_com_x(p: RobotParams) -> float:
    """x of the body's own COM in base_link, so that the robot's COM is the origin.

    The paper's d_i are measured from the robot's COM. Averaged over hip angle
    a leg's mass sits at its hip (the toe circles it), so the legs' COM is at
    the mass-weighted mean hip position, and the body's is offset to cancel it.
    """
    legs_first_moment = p.motors_per_pair * p.leg_mass * sum(p.leg_offsets)
    return -legs_first_moment / body_mass(p)


def legs_pitch_inertia(p: RobotParams) -> float:
    """Pitch inertia of all legs about the robot's COM [kg m^2], averaged over hip angle.

    A hip point mass at distance |d_i| adds m_h d_i^2; a toe circling its hip at
    radius l adds, on average over the hip angle, m_t (d_i^2 + l^2) (the cross
    term averages to zero). While all legs are parallel, as in the flip, the
    cross terms also cancel pairwise up to the small mean hip offset, so this
    is within ~0.3 % of the pose-dependent value.
    """
    _, m_toe = leg_masses(p)
    per_pair = sum(p.leg_mass * d * d + m_toe * p.l * p.l for d in p.leg_offsets)
    return p.motors_per_pair * per_pair


def body_inertia(p: RobotParams) -> tuple[float, float, float]:
    """Principal inertia (roll, pitch, yaw) of the rigid body about its own COM [kg m^2].

    Pitch: chosen so that the whole robot's pitch inertia about its COM equals
    the paper's I (Table II): I_body = I - legs - m_body * x_b^2. The paper
    gives no roll or yaw inertia (3D model only): a uniform box of the contact
    box's size (2d x width x 2h) has pitch inertia m(4d^2 + 4h^2)/12, more
    than I_body (the batteries and motors are concentrated near the middle),
    so its roll and yaw inertias are scaled by the same ratio.
    """
    mb = body_mass(p)
    pitch = p.I - legs_pitch_inertia(p) - mb * body_com_x(p) ** 2
    if pitch <= 0.0:
        raise ValueError(f"robot.I = {p.I} is less than the legs' own pitch inertia; no body inertia is left")
    L, W, H = 2 * p.d, p.width, 2 * p.h
    box = np.array([W * W + H * H, L * L + H * H, L * L + W * W]) * mb / 12.0
    roll, _, yaw = box * (pitch / box[1])
    return float(roll), float(pitch), float(yaw)


def hip_armature(p: RobotParams) -> float:
    """The hip joint's armature: the rotor inertia reflected to the hip (model.motor.rotor_armature)."""
    return rotor_armature(p)


# --- Motor as a MuJoCo actuator ----------------------------------------------
def motor_coefficients(p: RobotParams, v_s: float) -> tuple[float, float]:
    """(gain [N m per unit duty], back-EMF damping [N m s/rad]) of one hip motor.

    rhex_flip.model.motor.torque_from_duty (Fig. 6) is affine in duty d and
    hip speed w: tau = G d - B w. The actuator applies G*ctrl + bias2*w with
    these coefficients, read off torque_from_duty itself, every physics step
    from the actual hip speed; the affinity is checked, so a change of the
    motor model that broke it would fail here rather than silently differ.
    """
    t00 = float(torque_from_duty(p, 0.0, 0.0, v_s))
    gain = float(torque_from_duty(p, 1.0, 0.0, v_s)) - t00
    damping = t00 - float(torque_from_duty(p, 0.0, 1.0, v_s))
    for d, w in ((0.7, -3.0), (-0.4, 11.0)):
        exact = float(torque_from_duty(p, d, w, v_s))
        if not math.isclose(exact, t00 + gain * d - damping * w, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError("rhex_flip.model.motor.torque_from_duty is not affine in duty and speed")
    return gain, damping


def electrical_time_constant(p: RobotParams, inductance: float) -> float:
    """Armature circuit time constant L / (r_a + r_d) [s]."""
    return inductance / p.r_total


def supply_voltage(p: RobotParams, emf: float, r_int: float, duty, hip_speed) -> float:
    """Amplifier supply v_s under battery sag, for the duties and hip speeds of all motors.

    Each amplifier is an ideal transformer of ratio d_k: it draws d_k i_k from
    the battery, i_k = (d_k v_s - e_k) / R with back-EMF e_k. With v_s = E -
    r sum d_k i_k: v_s = (E + r sum d_k e_k / R) / (1 + r sum d_k^2 / R).
    """
    if r_int == 0.0:
        return emf
    d = np.asarray(duty, dtype=float)
    e = np.asarray(hip_speed, dtype=float) / (p.m_g * p.K_s)
    return float((emf + r_int * np.dot(d, e) / p.r_total) / (1.0 + r_int * np.dot(d, d) / p.r_total))


# --- Start pose ---------------------------------------------------------------
def default_hip_angles(p: RobotParams) -> np.ndarray:
    """The start pose (6,) [rad]: all toes ahead of their hips, just touching the ground.

    The back flip thrusts with negative hip torque from toes ahead of the hips
    (gamma < pi/2, Sec. III); with the body lying on its back the toes reach
    the ground at the shallow angle of kinematics.touch_angle with the hips at
    height h. phi = 3 pi/2 - alpha - gamma (CONVENTIONS) at alpha = 0, wrapped
    to (-pi, pi].
    """
    phi = wrap(1.5 * math.pi - float(touch_angle(p, p.h)))
    return np.full(n_legs(p), phi)
