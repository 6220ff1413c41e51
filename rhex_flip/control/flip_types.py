"""What the state machine and its thrust policies exchange: the phases, a measurement, a thrust command.

Kept apart from the machine (control.flip_machine, which re-exports them) so
that a policy, a node or a tool can name them without the machine.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rhex_flip.model import kinematics as kin


class Phase(enum.IntEnum):
    """Values equal rhex_flip_msgs/FlipState's constants."""

    IDLE = 0
    START = 1
    POSE_I = 2
    POSE_II = 3
    THRUST_I = 4
    THRUST_II = 5
    ASCENT = 6
    APEX = 7
    DESCENT = 8
    COLLISION = 9
    FALLBACK = 10
    FLIPPED = 11
    ABORTED = 12


THRUST_PHASES = (Phase.THRUST_I, Phase.THRUST_II, Phase.FALLBACK)
DONE_PHASES = (Phase.IDLE, Phase.FLIPPED, Phase.ABORTED)
POSING_PHASES = (Phase.START, Phase.POSE_I, Phase.POSE_II)   # before the first thrust: legs servoed, body at rest


@dataclass
class Measurement:
    """One control cycle's view of the robot (estimates, not ground truth)."""

    t: float                    # [s]
    pitch: float                # [rad] alpha
    pitch_rate: float           # [rad/s]
    pitch_acceleration: float   # [rad/s^2], filtered
    hip_angle: np.ndarray       # (6,) [rad] phi, hip order
    hip_speed: np.ndarray       # (6,) [rad/s]
    battery_voltage: float      # [V]
    in_contact: np.ndarray      # (3,) bool, pairs that reach the ground
    rear_toe_stuck: bool
    compression: np.ndarray | None = None  # (3,) [m] estimated radial leg compression (nan: not touching)
    acceleration: np.ndarray | None = None  # (3,) [m/s^2] body acceleration, world frame, gravity removed
    toe_speed: np.ndarray | None = None     # (3,) [m/s] estimated toe speed along the ground, + forward
    toe_speed_sigma: np.ndarray | None = None  # (3,) [m/s] its 1-sigma
    velocity: np.ndarray | None = None      # (3,) [m/s] body velocity since the last rest, world frame
    velocity_sigma: float = float("nan")    # [m/s] its 1-sigma per axis
    at_rest: bool | None = None             # the attitude estimator reports rest (bias learnt, pitch re-levelled)

    def pair_angle(self) -> np.ndarray:
        """Mean hip angle of each pair (left and right legs move together)."""
        return kin.pair_angles(self.hip_angle)

    def pair_speed(self) -> np.ndarray:
        """Mean hip speed of each pair."""
        return kin.pair_mean(self.hip_speed)


def compression_rate(m: Measurement, before: Measurement | None) -> np.ndarray:
    """(3,) [m/s] each pair's compression rate over the period from the sample before (0 where either sample
    does not know it)."""
    if before is None or m.compression is None or before.compression is None or not m.t > before.t:
        return np.zeros(3)
    rate = (np.asarray(m.compression, float) - np.asarray(before.compression, float)) / (m.t - before.t)
    return np.nan_to_num(rate, nan=0.0, posinf=0.0, neginf=0.0)


@dataclass
class ThrustCommand:
    """What a thrust policy returns: pair torques and what the model predicted."""

    pair_torque: np.ndarray               # (3,) [N m]
    ok: bool = True                       # False: no consistent solution; the machine holds instead
    status: str = "optimal"
    contact_model: int = 0                # HipTorque.MODEL_*
    predicted_pitch_acceleration: float = float("nan")
    predicted_tail_normal_force: float = float("nan")
    active_constraints: int = 0           # HipTorque.ACTIVE_* bits
    solve_time: float = 0.0


class ThrustPolicy(Protocol):
    """Pair torques during a thrust phase, for the legs flagged active.

    tail_constrained: the policy keeps the tail down, so that the machine's tail-free retry
    (FlipConfig.tail_free_retry) has a constraint to spend; False (the default when absent) for one without.
    """

    tail_constrained: bool

    def begin(self, m: Measurement, phase: Phase, tail_free: bool = False) -> None:
        """A thrust starts; tail_free: this one may lift the tail (the machine's retry)."""

    def thrust(self, m: Measurement, active: np.ndarray, phase: Phase) -> ThrustCommand: ...

    def commanded(self, m: Measurement, phase: Phase, motor_torque: np.ndarray) -> None:
        """Every cycle: the motor torques the machine sends for m, in phase (what acts a period later)."""

    def friction(self) -> tuple:
        """(the toe friction mu_t the policy's model uses now, nan without a model; the online fit,
        a control.friction_estimate.FrictionEstimate, or None without one)."""
