"""Unit quaternions [w, x, y, z] for attitude integration (Hamilton convention).

q maps body vectors to the world: v_world = R(q) v_body. The functions take
sequences or arrays and return arrays; they compute on Python floats (numpy
scalar arithmetic costs several times more, and they run at the IMU rate).
"""
from __future__ import annotations

import math

import numpy as np


def _floats(v) -> list:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def _cross(a, b) -> tuple[float, float, float]:
    """a x b of two 3-vectors of floats (np.cross costs ~20 us a call)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


def multiply(a, b) -> np.ndarray:
    """Hamilton product a * b."""
    aw, ax, ay, az = _floats(a)
    bw, bx, by, bz = _floats(b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def from_axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation by angle [rad] about a unit axis."""
    s = math.sin(0.5 * angle)
    return np.array([math.cos(0.5 * angle), axis[0] * s, axis[1] * s, axis[2] * s])


def exp_rotation(omega, dt: float) -> np.ndarray:
    """The rotation of constant body rate omega [rad/s] over dt, exact (no small-angle cut)."""
    w = _floats(omega)
    rate = _norm(w)
    if rate * dt < 1e-12:
        return np.array([1.0, 0.5 * w[0] * dt, 0.5 * w[1] * dt, 0.5 * w[2] * dt])
    return from_axis_angle([x / rate for x in w], rate * dt)


def rotate(q, v) -> np.ndarray:
    """R(q) v."""
    return np.array(_rotated(_floats(q), _floats(v)))


def _rotated(q, v) -> list:
    w, x, y, z = q
    return [
        (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y - w * z) * v[1] + 2 * (x * z + w * y) * v[2],
        2 * (x * y + w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z - w * x) * v[2],
        2 * (x * z - w * y) * v[0] + 2 * (y * z + w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2],
    ]


def normalized(q) -> np.ndarray:
    q = _floats(q)
    n = _norm(q)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError("quaternion has no direction")
    n = n if q[0] >= 0 else -n
    return np.array([x / n for x in q])


def from_two_vectors(a, b) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b."""
    a, b = _floats(a), _floats(b)
    na, nb = _norm(a), _norm(b)
    a, b = [x / na for x in a], [x / nb for x in b]
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if c < -1 + 1e-12:  # opposite: any perpendicular axis
        axis = _cross(a, (1.0, 0.0, 0.0))
        if _norm(axis) < 1e-6:
            axis = _cross(a, (0.0, 1.0, 0.0))
        n = _norm(axis)
        return from_axis_angle([x / n for x in axis], math.pi)
    return normalized([1.0 + c, *_cross(a, b)])


def from_matrix(r) -> np.ndarray:
    """Quaternion of a rotation matrix (Shepperd's method, stable at every angle)."""
    r = np.asarray(r, dtype=float)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    return normalized(q)


def level_with_heading(up_body) -> np.ndarray:
    """The attitude whose world z is up_body and whose nose heads along world +x.

    This fixes the yaw that gravity cannot observe the way docs/CONVENTIONS.md
    defines the world frame: x is the nose's horizontal direction.
    """
    z = np.asarray(up_body, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    if np.linalg.norm(x) < 1e-6:  # nose vertical: heading from the body's top instead
        x = np.array([0.0, 0.0, 1.0]) - z[2] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return from_matrix(np.vstack([x, y, z]))


def level_pitch(up_body) -> float:
    """paper_pitch(level_with_heading(up_body)) in closed form: the nose heads horizontally forward, so its
    pitch is the angle whose sine is the nose's share of up (~100 us less a call, once per sample at rest)."""
    x, y, z = _floats(up_body)
    norm = math.sqrt(x * x + y * y + z * z)
    return math.asin(max(-1.0, min(1.0, x / norm)))


def paper_pitch(q) -> float:
    """The paper's alpha: the nose direction's angle above the horizontal in the x-z plane."""
    n = _rotated(_floats(q), (1.0, 0.0, 0.0))
    return math.atan2(n[2], n[0])


def paper_pitch_rate(q, omega_body) -> float:
    """d(alpha)/dt for body rate omega_body: exact, from n_dot = omega_world x n."""
    q = _floats(q)
    n = _rotated(q, (1.0, 0.0, 0.0))
    nd = _cross(_rotated(q, _floats(omega_body)), n)
    den = n[0] * n[0] + n[2] * n[2]
    return (n[0] * nd[2] - n[2] * nd[0]) / den if den > 1e-12 else 0.0
