"""Toe-contact and rear-toe stiction detector (paper Sec. V-C).

RHex has no toe contact sensors and no body velocity estimate. Contacts follow
from the leg kinematics with the tail on the ground; stiction from the
paper's filter: beyond a pitch where the front and middle legs are in flight,
a sharp rise of the (filtered) pitch acceleration marks the rear toes
sticking. The arming pitch and the rise threshold are hand-tuned per surface
(config/surfaces/*.yaml: stiction_pitch, stiction_alpha_dd_jump), as in the
paper.

Why a low rise threshold (5 rad/s^2, every surface): on the simulated RHex,
with the sliding-toe model's torques the rear toes slide on to near the apex
and the thrust dies (~13 J of the 17 J barrier at 21 V); the stuck-toe model's
torques stick them within ~8 ms. So the switch, not the detector's patience,
decides the flip. 15 rad/s^2 is reached only with a full battery (at 21 V the
rise peaks ~14): closed loop, seeds 101-110, six surfaces, tail margin 10 N,
it flips 115/120 at 21 V (carpet 5/10); 5 rad/s^2 flips 120/120 at 21 and
23.5 V. The cost: the switch comes earlier still before the true stick
(test_flip_outcomes keeps that gap as an expected failure).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import RobotParams, SurfaceParams


@dataclass
class ToeContactEstimate:
    in_contact: np.ndarray   # (3,) bool, rear, middle, front
    rear_toe_stuck: bool
    evidence: float          # [rad/s^2] rise of pitch acceleration since arming (0 unarmed)
    threshold: float         # [rad/s^2]
    armed: bool


class StictionDetector:
    """Call update() once per attitude sample."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, contact_tolerance: float = 0.02):
        self.robot, self.surface = robot, surface
        self.contact_tolerance = contact_tolerance   # [m] rigid-toe height counted as touching
        self._min_acc = np.inf
        self.stuck = False

    def contacts(self, pitch: float, hip_angle6) -> np.ndarray:
        """Leg pairs that touch the ground with the tail corner on it (eq. 2 + toe height)."""
        gamma = kin.toe_angles(pitch, kin.pair_angles(hip_angle6))
        _, z_b = kin.com_from_tail(self.robot, pitch)
        return kin.legs_in_contact(self.robot, pitch, z_b, gamma, tol=self.contact_tolerance)

    def update(self, pitch: float, pitch_rate: float, pitch_acceleration: float, hip_angle6) -> ToeContactEstimate:
        contact = self.contacts(pitch, hip_angle6)
        s = self.surface
        armed = pitch > s.stiction_pitch and not contact[1] and not contact[2] and pitch_rate > 0.0
        if not armed:
            self._min_acc = np.inf
            self.stuck = False
            evidence = 0.0
        else:
            self._min_acc = min(self._min_acc, pitch_acceleration)
            evidence = pitch_acceleration - self._min_acc
            # Latched while armed: stick-slip chatter must not toggle the model.
            self.stuck = self.stuck or evidence > s.stiction_alpha_dd_jump
        return ToeContactEstimate(contact, self.stuck, float(evidence), s.stiction_alpha_dd_jump, armed)
