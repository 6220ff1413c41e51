"""What the simulated robot cannot measure, from the simulator's state: for tests, trials and reports."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import RobotParams


@dataclass(frozen=True)
class GroundTruth:
    """What the robot cannot measure, from the simulator's state.

    position, velocity: base_link origin (the COM) in the world [m, m/s];
    orientation: base_link quaternion (w, x, y, z) in the world;
    angular_velocity: base_link rate in base_link [rad/s] (what a perfect gyro reads);
    hip_angle, hip_velocity: exact phi (wrapped) and phi_dot;
    leg_compression: radial compression of each leg [m] (> 0 shorter);
    tail_normal_force: sum of the normal forces on the body's contacts [N] (the paper's F_zc);
    toe_normal_force (6,) [N]; toe_slip_speed (6,): tangential speed of each
    touching toe's contact point [m/s]; toe_slip_velocity (6,): its world-x
    component, positive forward (the paper's front toes slide backward, the
    rear toes forward); both 0 when the toe does not touch;
    toe_contact (6,), toe_stuck (6,): touching; touching and slipping slower
    than sim.stuck_speed;
    pair_contact (3,), pair_stuck (3,): rear, middle, front pair: a toe of the
    pair touches; the pair touches and every touching toe of it is stuck;
    supply_voltage: the amplifiers' actual v_s [V];
    toe_tangential_force (6,), tail_tangential_force: the ground's force on
    each toe and on the body along world x [N], means over the last period
    like the normal forces (nan where the plant does not resolve them: the
    model plant).
    """

    alpha: float
    alpha_dot: float
    position: np.ndarray
    velocity: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray
    hip_angle: np.ndarray
    hip_velocity: np.ndarray
    leg_compression: np.ndarray
    tail_normal_force: float
    toe_normal_force: np.ndarray
    toe_slip_speed: np.ndarray
    toe_slip_velocity: np.ndarray
    toe_contact: np.ndarray
    toe_stuck: np.ndarray
    pair_contact: np.ndarray
    pair_stuck: np.ndarray
    supply_voltage: float
    toe_tangential_force: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    tail_tangential_force: float = math.nan

    def body_energy(self, robot: RobotParams, z_rest: float) -> float:
        """Kinetic + potential energy of the body [J] (potential from the resting COM height z_rest)."""
        v = np.asarray(self.velocity)
        return (0.5 * robot.m * float(v @ v) + 0.5 * robot.I * self.alpha_dot ** 2
                + robot.m * GRAVITY * (self.position[2] - z_rest))

    def pair_slip_velocity(self) -> list[float]:
        """Per pair (rear, middle, front): the mean slip velocity of its touching toes [m/s], 0 when none touches."""
        slip, touch = self.toe_slip_velocity.tolist(), self.toe_contact.tolist()
        pairs = []
        for i in (0, 2, 4):
            v = [slip[k] for k in (i, i + 1) if touch[k]]
            pairs.append(sum(v) / len(v) if v else 0.0)
        return pairs

    def pair_compression(self) -> np.ndarray:
        """(3,) mean radial compression of each pair's legs [m]."""
        return self.leg_compression.reshape(3, 2).mean(1)
