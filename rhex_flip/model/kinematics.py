"""Planar kinematics of the flipping model (paper Sec. III-B, Fig. 3).

Body points, toe angles, which legs reach the ground (eqs. 1-2), toe
velocities for checking assumed sliding directions, and the pitch implied by
a leg angle when the tail corner and that toe both touch the ground (the
estimator's orientation reset after a collision).

The toe is round (robot.toe_radius r, its far surface at l from the hip):
it touches the ground at its lowest point, hip + (l - r) u + (0, -r) with u
the leg's direction, and rolls with the leg. r = 0 is the paper's point toe.

Conventions (docs/CONVENTIONS.md): plane (y, z) = world (x, z); alpha
nose-up positive; body point (along, across) sits at
COM + along * (cos a, sin a) + across * (-sin a, cos a); hips at (d_i, 0),
tail corner at (-d, -h), nose corner at (+d, -h) (the ground-facing face);
toe = hip + l (cos gamma, -sin gamma); gamma = 3 pi/2 - alpha - phi.
Leg arrays are ordered rear, middle, front.
"""
from __future__ import annotations

import math

import numpy as np

from rhex_flip.spec import ParameterError, check, vector

from .params import RobotParams

_TWO_PI = 2.0 * math.pi


def wrap(angle):
    """Angle(s) wrapped to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(angle, dtype=float), _TWO_PI)


def toe_angles(alpha: float, phi) -> np.ndarray:
    """Toe angles gamma_i = 3 pi/2 - alpha - phi_i, wrapped to (-pi, pi] (toe below hip: 0 < gamma < pi)."""
    return wrap(1.5 * math.pi - alpha - np.asarray(phi, dtype=float))


def hip_angles(alpha: float, gamma) -> np.ndarray:
    """Inverse of toe_angles: JointState hip angles phi_i in (-pi, pi]."""
    return wrap(1.5 * math.pi - alpha - np.asarray(gamma, dtype=float))


def body_point(p: RobotParams, alpha: float, y_b: float, z_b: float, along: float, across: float) -> np.ndarray:
    """World (y, z) of the body point at (along, across) in body coordinates."""
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([y_b + along * c - across * s, z_b + along * s + across * c])


def tail_corner(p: RobotParams, alpha: float, y_b: float, z_b: float) -> np.ndarray:
    """The tail contact corner (-d, -h): the point that stays on the ground in eqs. (7-11)."""
    return body_point(p, alpha, y_b, z_b, -p.d, -p.h)


def nose_corner(p: RobotParams, alpha: float, y_b: float, z_b: float) -> np.ndarray:
    """The nose corner (+d, -h) of the ground-facing face (lowest point for alpha < 0)."""
    return body_point(p, alpha, y_b, z_b, p.d, -p.h)


def com_from_tail(p: RobotParams, alpha: float) -> tuple[float, float]:
    """(e_y, e_z): COM minus tail corner; e_z is z_b with the tail on the ground."""
    c, s = math.cos(alpha), math.sin(alpha)
    return p.d * c - p.h * s, p.d * s + p.h * c


def hip_positions(p: RobotParams, alpha: float, y_b: float, z_b: float) -> np.ndarray:
    """Hips on the midline at d_i: array (3, 2) of world (y, z)."""
    offs = np.asarray(p.leg_offsets)
    return np.column_stack((y_b + offs * math.cos(alpha), z_b + offs * math.sin(alpha)))


def toe_positions(p: RobotParams, alpha: float, y_b: float, z_b: float, gamma) -> np.ndarray:
    """Lowest points of the toes, hip + (l - r) (cos gamma_i, -sin gamma_i) - (0, r): array (3, 2)."""
    g = vector("gamma", gamma)
    reach = p.l - p.toe_radius
    return hip_positions(p, alpha, y_b, z_b) + np.column_stack((reach * np.cos(g), -reach * np.sin(g) - p.toe_radius))


def body_clearance(p: RobotParams, alpha: float, z_b: float) -> float:
    """Height of the lowest body corner, z_b - d|sin a| - h|cos a|; eq. (1) asks > 0 (0: touching)."""
    return z_b - p.d * abs(math.sin(alpha)) - p.h * abs(math.cos(alpha))


def legs_reach(p: RobotParams, alpha: float, z_b: float) -> np.ndarray:
    """Eq. (2): leg i can reach the ground when its hip is at most l above it (and not below it)."""
    hip_z = z_b + np.asarray(p.leg_offsets) * math.sin(alpha)
    return (hip_z >= 0.0) & (hip_z <= p.l)


def toe_heights(p: RobotParams, alpha: float, z_b: float, gamma) -> np.ndarray:
    """Heights of the toes' lowest points above the ground (negative: a rigid leg would penetrate)."""
    g = vector("gamma", gamma)
    return z_b + np.asarray(p.leg_offsets) * math.sin(alpha) - (p.l - p.toe_radius) * np.sin(g) - p.toe_radius


def touch_angle(p: RobotParams, hip_z) -> np.ndarray:
    """Toe angle(s) gamma in [0, pi/2] at which a toe whose hip is hip_z above the ground just touches it
    ((l - r) sin gamma + r = hip_z); nan where the hip is too high."""
    s = (np.asarray(hip_z, dtype=float) - p.toe_radius) / (p.l - p.toe_radius)
    return np.where((s >= 0.0) & (s <= 1.0), np.arcsin(np.clip(s, 0.0, 1.0)), np.nan)


def legs_in_contact(p: RobotParams, alpha: float, z_b: float, gamma, tol: float = 0.005) -> np.ndarray:
    """Legs whose hip can reach the ground (eq. 2) and whose rigid toe is within tol [m] of it.

    tol absorbs the legs' radial compliance and encoder noise: a loaded
    compliant leg reads as a rigid toe slightly below the ground.
    """
    return legs_reach(p, alpha, z_b) & (toe_heights(p, alpha, z_b, gamma) <= tol)


def _hip_from_tail(p: RobotParams, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Hips minus tail corner: (r_y, r_z), each (3,)."""
    c, s = math.cos(alpha), math.sin(alpha)
    along = p.d + np.asarray(p.leg_offsets)
    return along * c - p.h * s, along * s + p.h * c


def toe_velocities(p: RobotParams, alpha: float, alpha_dot: float, gamma, gamma_dot, y_t_dot: float) -> np.ndarray:
    """Horizontal velocities y_i_dot of the toes' ground-contact material points, rigid legs, given the
    tail corner's horizontal velocity y_t_dot (the round toe rolls with its leg: its lowest point moves
    ((l - r) sin gamma + r) gamma_dot back relative to the hip)."""
    g, gd = vector("gamma", gamma), vector("gamma_dot", gamma_dot)
    _, r_z = _hip_from_tail(p, alpha)
    return y_t_dot - alpha_dot * r_z - ((p.l - p.toe_radius) * np.sin(g) + p.toe_radius) * gd


def tail_velocity_stuck_rear(p: RobotParams, alpha: float, alpha_dot: float, gamma, gamma_dot) -> float:
    """Tail corner velocity y_t_dot for which the rear toe is at rest (eq. 9-11 configuration)."""
    return -float(toe_velocities(p, alpha, alpha_dot, gamma, gamma_dot, 0.0)[0])


def pitch_from_leg(p: RobotParams, leg: int, phi: float) -> float | None:
    """Pitch alpha at which the tail corner and toe ``leg`` both touch the ground, given its hip angle phi.

    With the tail corner on the ground the hip is at height
    (d + d_i) sin a + h cos a, and the round toe is on the ground when that
    equals (l - r) sin(gamma) + r = r - (l - r) cos(a + phi). Hence
    A sin a + B cos a = r with A = d + d_i - (l - r) sin phi and
    B = h + (l - r) cos phi, solved in closed form. Returns None when no
    solution puts the tail corner lowest (0 <= a <= pi/2, eq. 1) with the toe
    below its hip.
    """
    if leg not in (0, 1, 2):
        raise ParameterError(f"input 'leg' = {leg!r} must be 0 (rear), 1 (middle) or 2 (front)")
    return _pitch_from_leg(p, leg, check("phi", phi))


def _pitch_from_leg(p: RobotParams, leg: int, phi: float) -> float | None:
    """pitch_from_leg on checked input, in Python floats (the estimator calls it three times a sample)."""
    reach, r = p.l - p.toe_radius, p.toe_radius
    a_coef = p.d + p.leg_offsets[leg] - reach * math.sin(phi)
    b_coef = p.h + reach * math.cos(phi)
    norm = math.hypot(a_coef, b_coef)
    if norm < 1e-12 or r > norm:
        return None  # no pitch, or every pitch, satisfies the toe equation: the pitch is not observable
    base = math.atan2(b_coef, a_coef)   # A sin a + B cos a = norm sin(a + base)
    s = math.asin(r / norm)
    for alpha in (s - base, math.pi - s - base):
        alpha = math.remainder(alpha, 2.0 * math.pi)
        gamma = math.pi - (math.pi - (1.5 * math.pi - alpha - phi)) % _TWO_PI   # toe_angles(alpha, phi)
        if 0.0 <= alpha <= 0.5 * math.pi and 0.0 < gamma < math.pi:
            return alpha
    return None


def swing_through_air(alpha: float, phi, target_phi) -> np.ndarray:
    """Hip rotation [rad] from phi to target_phi whose toe never points straight down (gamma = pi/2).

    The shorter way round may sweep a toe resting on the far side of the
    ground arc through it, levering the body; the other way the toe passes
    overhead.
    """
    phi, target = np.asarray(phi, dtype=float), np.asarray(target_phi, dtype=float)
    short = wrap(target - phi)
    # gamma runs opposite to phi, from its start (measured from straight down) by -short
    start = np.mod(toe_angles(alpha, phi) - 0.5 * math.pi, _TWO_PI)
    end = start - short
    through = (end < 0.0) | (end > _TWO_PI)
    return np.where(through, short - np.sign(short) * _TWO_PI, short)


def pair_mean(values6) -> np.ndarray:
    """Per leg pair (rear, middle, front), the mean of its left and right values (e.g. hip speeds)."""
    v = np.asarray(values6, dtype=float).reshape(6)
    return 0.5 * (v[0::2] + v[1::2])


def pair_angles(hip_angle6) -> np.ndarray:
    """Hip angle of each leg pair (rear, middle, front): the circular mean of its left and right hips."""
    phi = np.asarray(hip_angle6, dtype=float).reshape(6)
    s, c = np.sin(phi), np.cos(phi)
    return wrap(np.arctan2(s[0::2] + s[1::2], c[0::2] + c[1::2]))   # left + right (.sum(1) costs more)


def pitch_from_legs(p: RobotParams, hip_angle6) -> float | None:
    """Pitch with the tail and the highest-propping toe on the ground (the estimator's reset), or None."""
    pair = pair_angles(hip_angle6).tolist()
    values = [a for a in (_pitch_from_leg(p, i, pair[i]) for i in range(3)) if a is not None]
    return max(values) if values else None
