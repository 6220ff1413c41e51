"""The paper's rear-toe stiction detector (Sec. V-C), kept as the baseline of the kinematic one.

Beyond a pitch where the front and middle legs are in flight, a sharp rise of
the (filtered) pitch acceleration marks the rear toes sticking. The paper
tunes the arming pitch and the rise threshold by hand per surface; here they
are one setting for every surface (stiction_method: acceleration), so that a
sweep compares the two detectors under the same conditions.
"""
from __future__ import annotations

import math
import numpy as np


class AccelerationStiction:
    """Call update() once per attitude sample with the contacts the kinematics give (settings: ContactConfig)."""

    def __init__(self, arming_pitch: float, alpha_dd_jump: float):
        self.arming_pitch = arming_pitch     # [rad] the front and middle legs leave the ground before this
        self.alpha_dd_jump = alpha_dd_jump   # [rad/s^2] rise of filtered pitch acceleration that marks the stick
        self._min_acc = math.inf
        self.stuck = False

    def reset(self) -> None:
        self._min_acc, self.stuck = math.inf, False

    def update(self, pitch: float, pitch_rate: float, pitch_acceleration: float, in_contact) -> tuple[bool, float, bool]:
        """(stuck, evidence [rad/s^2]: the rise since arming, armed)."""
        contact = np.asarray(in_contact, dtype=bool)
        armed = pitch > self.arming_pitch and not contact[1] and not contact[2] and pitch_rate > 0.0
        if not armed:
            self.reset()
            return False, 0.0, False
        self._min_acc = min(self._min_acc, pitch_acceleration)
        evidence = pitch_acceleration - self._min_acc
        # Latched while armed: stick-slip chatter must not toggle the model.
        self.stuck = self.stuck or evidence > self.alpha_dd_jump
        return self.stuck, float(evidence), True
