"""The paper's rigid model as a plant (sim.model_plant): its transitions, the collision law, the flip."""
import dataclasses
import math

import numpy as np
import pytest

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.model_plant import ModelPlant
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.sim.simulator import Pose

R = dataclasses.replace(load_robot(), toe_radius=0.0)
LINO = load_surface("linoleum")
QUIET = load_sim_params().replace(override={"robot": dict(
    gyro_noise_density=0.0, gyro_bias_sigma=0.0, gyro_bias_walk=0.0, accel_noise_density=0.0, accel_bias_sigma=0.0,
    accel_bias_walk=0.0, battery_noise=0.0)})


def plant(surface=LINO):
    return ModelPlant(R, QUIET, surface, seed=0)


def legs_up(alpha):
    """Hip angles with every toe pointing up, away from the ground."""
    return np.repeat(kin.hip_angles(alpha, np.full(3, -math.pi / 2)), 2)


def test_lying_flat_at_rest_stays_at_rest_and_the_imu_reads_gravity():
    pl = plant()
    for _ in range(100):
        pl.step(np.zeros(6))
    s = pl.sample()
    assert s.truth.alpha == 0.0 and np.allclose(s.truth.velocity, 0.0) and s.truth.pair_contact.all()
    assert s.accel == pytest.approx([0.0, 0.0, -dyn.GRAVITY], abs=1e-9)   # upside down: -g along base_link z
    assert s.gyro == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_falling_on_the_tail_follows_the_sliding_model():
    """Legs in flight, the tail corner down: alpha_dd and the tail force are eq. (7-8)'s."""
    pl = plant()
    pl.reset(Pose(alpha=0.6, hip_angles=legs_up(0.6)))
    assert not pl.s.contact.any() and pl.s.tail_down
    want = dyn.sliding_toes(R, LINO, 0.6, 0.0, np.full(3, 1.0), np.zeros(3, dtype=bool)).v(np.zeros(3))
    pl.step(np.zeros(6), dt=QUIET.timestep)
    assert pl.s.w / QUIET.timestep == pytest.approx(want[3], rel=1e-9)
    assert pl.s.f_zc == pytest.approx(want[4], rel=1e-9)


def test_the_front_legs_impact_is_the_collision_law():
    """Falling onto the vertical front legs: alpha_dot+ = -k_r alpha_dot- (eq. 16), the tail at rest."""
    pl = plant()
    a = 0.45
    gamma = np.array([-math.pi / 2, -math.pi / 2, math.pi / 2])     # rear and middle up, front vertical
    pl.reset(Pose(alpha=a, hip_angles=np.repeat(kin.hip_angles(a, gamma), 2)))
    pl.s.w = -3.0
    w_before = None
    for _ in range(400):
        w_before = pl.s.w
        pl.step(np.zeros(6), dt=QUIET.timestep)
        if pl.s.w > 0.0:
            break
    assert pl.s.w == pytest.approx(-LINO.k_r * w_before, rel=0.02)
    e_y, e_z = kin.com_from_tail(R, pl.s.a)
    assert pl.s.vy + pl.s.w * e_z == pytest.approx(0.0, abs=1e-9)   # the tail corner at rest


def test_a_toe_that_would_pull_lifts_off():
    """Legs touching, a torque that would make them pull on the ground: they leave it."""
    pl = plant()
    pl.step(np.full(6, 0.8))        # positive torque: toes pulled up off the ground
    assert not pl.s.contact.any()


def test_the_rear_toe_sticks_and_the_model_flips_linoleum_in_one_thrust():
    """Paper Sec. VI-D (Fig. 10): the model, under the same controller cores, flips linoleum in one thrust
    with the tail down; the rear toe sticks on the way (from its true velocity)."""
    from rhex_flip.closed_loop import run_flip
    from rhex_flip.trial import metrics
    lg = run_flip(load_robot(), LINO, load_sim_params(), seed=1, t_max=5.0, plant="model")
    assert lg.flipped and lg.thrusts == 1, lg.message
    assert lg.array("pair_stuck")[:, 0].any()
    assert metrics.tail_lift_max(R, lg.array("phase"), lg.array("pitch"), lg.array("z")) <= 0.010
