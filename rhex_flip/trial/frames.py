"""What each frame of a trial's animation shows, sampled from its bag (numpy and the model's kinematics).

Frames sample the bag every 1/(fps * slow) s (real time at slow = 1), each
holding the newest message of every topic at that time. The body as the
robot measured it: the estimated pitch (rhex/attitude), resting on its tail
corner (estimated_com), the leg pairs at the encoders' angles (joint_states),
the commanded pair torques (rhex/hip_torque), the detector's contacts and
stuck rear toe (rhex/toe_contact); in simulation also the true pose and
stuck toes (rhex/ground_truth). Every topic and field but the pitch may be
missing (a robot bag, an older or newer message definition): its entry is None.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import RobotParams
from rhex_flip.trial.bag_io import Trial, hip_order

FPS = 25.0  # 100/FPS must be whole: a GIF's frame delays are in 1/100 s


class AnimationError(ValueError):
    """The bag holds nothing to animate (no pitch)."""


def frame_times(duration: float, fps: float = FPS, slow: float = 1.0) -> np.ndarray:
    """Bag times [s] of the frames: one every 1/(fps * slow) s from 0 through duration."""
    return np.arange(int(math.floor(duration * fps * slow + 1e-9)) + 1) / (fps * slow)


def held(trial: Trial, key: str, field: str, times, width: int | None = None):
    """The field's newest value at each time (its first before the topic starts), or None if absent.

    width: the length each row must have (3 per pair, 6 per hip); otherwise None.
    """
    series = trial.get(key)
    if series is None or field not in series:
        return None
    values = series[field]
    if width is not None and (values.ndim != 2 or values.shape[1] != width):
        return None
    return values[np.clip(np.searchsorted(series["t"], times, side="right") - 1, 0, None)]


def hip_angles(trial: Trial, times) -> np.ndarray | None:
    """The encoders' six hip angles (n, 6) at each time, in bag_io.HIPS order; None without joint_states."""
    phi = held(trial, "joint_states", "position", times, 6)
    if phi is None:
        return None
    names = trial.get("joint_states").get("name")
    return phi[:, hip_order(names[0]) if names is not None else list(range(6))]


def estimated_com(p: RobotParams, alpha: float, phi_pairs=None, x: float | None = None) -> np.ndarray:
    """COM (y, z) of the body as the robot sees it: at pitch alpha, its lowest point on the ground.

    Up to pi/2 the tail corner is on the ground (the model's configurations),
    at y = 0; past pi/2 the body has rolled over its tail end onto the corner
    (-d, +h), at (-2h, 0), and rests on it or on its rigid legs (hip angles
    phi_pairs), whichever is lower. The robot measures no horizontal position:
    x, when given (ground truth), replaces the COM's y.
    """
    if alpha <= 0.5 * math.pi:
        com = np.array(kin.com_from_tail(p, alpha))
    else:
        com = np.array([-2.0 * p.h, 0.0]) - kin.body_point(p, alpha, 0.0, 0.0, -p.d, p.h)
        if phi_pairs is not None:
            com[1] = max(com[1], -float(np.min(kin.toe_heights(p, alpha, 0.0, kin.toe_angles(alpha, phi_pairs)))))
    com[1] = max(com[1], p.d * abs(math.sin(alpha)) + p.h * abs(math.cos(alpha)))  # no corner below the ground
    if x is not None:
        com[0] = x
    return com


def robot_points(p: RobotParams, alpha: float, com, phi_pairs):
    """(body corners (5, 2) closed, hips (3, 2), toes (3, 2) or None) in the plane."""
    corners = np.array([kin.body_point(p, alpha, *com, a, c) for a, c in
                        ((-p.d, -p.h), (p.d, -p.h), (p.d, p.h), (-p.d, p.h), (-p.d, -p.h))])
    hips = kin.hip_positions(p, alpha, *com)
    toes = None if phi_pairs is None else kin.toe_positions(p, alpha, *com, kin.toe_angles(alpha, phi_pairs))
    return corners, hips, toes


@dataclass
class Frames:
    """What each frame shows, sampled at the frame times; None where the bag does not have it."""
    times: np.ndarray
    alpha: np.ndarray
    com: np.ndarray                 # (n, 2) estimated_com
    phi: np.ndarray | None          # (n, 3) pair hip angles
    torque: np.ndarray | None       # (n, 3) commanded pair torques
    contact: np.ndarray | None      # (n, 3) detector's toes in contact
    stuck: np.ndarray | None        # (n,) detector's stuck rear toe
    phase: np.ndarray | None
    thrusts: np.ndarray | None
    true_alpha: np.ndarray | None
    true_com: np.ndarray | None     # (n, 2) world (x, z)
    true_stuck: np.ndarray | None   # (n, 3)

    def legs(self, k: int) -> np.ndarray | None:
        """The pair hip angles of frame k, None without encoders."""
        return None if self.phi is None else self.phi[k]


def sample_frames(trial: Trial, p: RobotParams, times) -> Frames:
    """The Frames at the bag times `times`; AnimationError without a pitch estimate."""
    att = trial.get("rhex/attitude")
    if att is None or "pitch" not in att:
        raise AnimationError(f"{trial.path}: no rhex/attitude pitch in the bag, nothing to animate")
    # unwrapped: a flip carries the pitch continuously past pi
    alpha = np.interp(times, att["t"], np.unwrap(att["pitch"]))
    phi = hip_angles(trial, times)
    if phi is not None:
        phi = np.array([kin.pair_angles(row) for row in phi])
    truth = trial.get("rhex/ground_truth")
    position = held(trial, "rhex/ground_truth", "position", times, 3)
    true_alpha = true_com = None
    if position is not None and "pitch" in truth:
        true_alpha = np.interp(times, truth["t"], np.unwrap(truth["pitch"]))
        true_com = position[:, [0, 2]].astype(float)
    legs = [None] * len(times) if phi is None else phi
    x = [None] * len(times) if true_com is None else true_com[:, 0]
    com = np.array([estimated_com(p, a, legs[k], x[k]) for k, a in enumerate(alpha)])
    return Frames(times, alpha, com, phi, held(trial, "rhex/hip_torque", "pair_torque", times, 3),
                  held(trial, "rhex/toe_contact", "in_contact", times, 3),
                  held(trial, "rhex/toe_contact", "rear_toe_stuck", times),
                  held(trial, "rhex/flip_state", "phase", times), held(trial, "rhex/flip_state", "thrust_count", times),
                  true_alpha, true_com, held(trial, "rhex/ground_truth", "toe_stuck", times, 3))
