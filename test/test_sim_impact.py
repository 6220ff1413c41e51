"""Front-leg impact restitution, the paper's collision law (16): alpha_dot+ = -k_r alpha_dot-.

The experiment of Sec. IV-E / VI-E: the body falls back pivoting on its tail,
local PD loops hold every hip (front legs vertical at impact, Pose I; the
middle and rear legs pointed away from the floor so only the front legs
collide), and the pitch rate is read just before the front toes touch and
as they leave. The paper measures k_r ~ 0.67 on linoleum (that figure also
holds the middle legs' thrust during decompression, absent here).
"""
import math

import numpy as np
import pytest

from rhex_flip.model import legs
from rhex_flip.model.kinematics import wrap
from rhex_flip.model.motor import duty_from_torque
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Pose, Simulator, load_sim_params

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()


def hold(sample, target, kp=20.0, kd=0.5):
    """The paper's local PD loops on the hips, through the inverse motor model (17)."""
    tau = kp * wrap(target - sample.hip_angle) - kd * sample.hip_velocity
    return np.clip(duty_from_torque(ROBOT, tau, sample.hip_velocity, PARAMS.battery_voltage), -1.0, 1.0)


def fallback_impact(dimension: str, alpha0: float):
    """(alpha_dot before, alpha_dot after, min tail force during the collision, tail slide [m])."""
    sim = Simulator(ROBOT, PARAMS.replace(dimension=dimension), SURFACE, seed=0)
    alpha_i, _ = legs.front_impact(ROBOT)
    target = np.array([0.0, 0.0, 0.0, 0.0, math.pi - alpha_i, math.pi - alpha_i])  # front: vertical at impact
    prev = sim.reset(Pose(alpha=alpha0, hip_angles=target), settle=False)
    before = None
    tail = []
    for _ in range(1000):
        sim.step(hold(prev, target))
        s = sim.sample()
        front = bool(s.truth.pair_contact[2])
        if before is None and front:
            before, x0 = prev.truth.alpha_dot, s.truth.position[0]
        elif before is not None:
            tail.append(s.truth.tail_normal_force)
            if not front:
                return before, prev.truth.alpha_dot, min(tail), s.truth.position[0] - x0
        prev = s
    raise AssertionError("the front legs did not collide and leave")


@pytest.mark.parametrize("dimension", ["planar", "3d"])
def test_front_leg_restitution_is_in_the_papers_range(dimension):
    before, after, tail_min, slide = fallback_impact(dimension, alpha0=0.9)
    k_r = -after / before
    print(f"{dimension}: alpha_dot- = {before:.2f} rad/s, alpha_dot+ = {after:.2f} rad/s, k_r = {k_r:.3f}, "
          f"tail slide {slide * 100:.1f} cm")
    assert before < -3.0          # a real fallback, several rad/s
    assert 0.5 <= k_r <= 0.8
    assert tail_min > 0.0         # the impulse does not lift the tail (impulse-averaged force)


def test_faster_impacts_restitute_more():
    """Gravity preloads the legs during the long compliant collision, so slow impacts lose more."""
    slow = fallback_impact("planar", alpha0=0.45)
    fast = fallback_impact("planar", alpha0=0.9)
    assert -slow[1] / slow[0] < -fast[1] / fast[0]
