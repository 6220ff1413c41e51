"""The generated MJCF is the robot of robot.yaml, in the frames and signs of docs/CONVENTIONS.md."""
import math

import mujoco
import numpy as np
import pytest

from rhex_flip.model import legs
from rhex_flip.model.kinematics import wrap
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Pose, Simulator, load_sim_params
from rhex_flip.sim import physical

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()
G = 9.81


def quiet_params(**changes):
    """Sensor noise and bias off, so that readings are the model's own values."""
    quiet = dict(gyro_noise_density=0.0, gyro_bias_sigma=0.0, gyro_bias_walk=0.0, accel_noise_density=0.0,
                 accel_bias_sigma=0.0, accel_bias_walk=0.0, battery_noise=0.0)
    return PARAMS.replace(override={"robot": quiet}, **changes)


@pytest.fixture(scope="module", params=["planar", "3d"])
def sim(request):
    return Simulator(ROBOT, quiet_params(dimension=request.param), SURFACE, seed=0)


def pitch_inertia_about_com(m, d) -> float:
    """Whole-robot inertia about the world y axis through its COM."""
    bodies = range(1, m.nbody)
    mass = m.body_mass[1:]
    com = (mass[:, None] * d.xipos[1:]).sum(0) / mass.sum()
    total = 0.0
    for b in bodies:
        rot = d.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        r = d.xipos[b] - com
        total += inertia[1, 1] + m.body_mass[b] * (r[0] ** 2 + r[2] ** 2)
    return total


def test_total_mass_and_pitch_inertia_are_the_papers(sim):
    m, d = sim.model, sim.data
    assert m.body_mass.sum() == pytest.approx(ROBOT.m, rel=1e-12)
    # Legs parallel (the start pose): the pose-averaged inertia is exact up to the small COM shift.
    assert pitch_inertia_about_com(m, d) == pytest.approx(ROBOT.I, rel=5e-3)
    base = m.body("base_link").id
    assert m.body_mass[base] == pytest.approx(ROBOT.m - 6 * ROBOT.leg_mass)
    assert m.body_inertia[base][1] == pytest.approx(physical.body_inertia(ROBOT)[1])


def test_leg_mass_split_keeps_the_uniform_rods_hip_inertia():
    m_hip, m_toe = legs.leg_masses(ROBOT)
    assert m_hip + m_toe == pytest.approx(ROBOT.leg_mass)
    assert m_toe * ROBOT.l ** 2 == pytest.approx(ROBOT.leg_mass * ROBOT.l ** 2 / 3)


def test_hip_armature_is_the_reflected_rotor_inertia(sim):
    m = sim.model
    for n in physical.HIP_NAMES:
        assert m.dof_armature[m.joint(f"hip_{n}").dofadr[0]] == pytest.approx(ROBOT.rotor_inertia / ROBOT.m_g ** 2)
        leg = m.joint(f"leg_{n}")
        assert m.jnt_stiffness[leg.id] == ROBOT.leg_stiffness
        assert m.dof_damping[leg.dofadr[0]] == pytest.approx(legs.leg_damping(ROBOT))


def test_leg_damping_ratio_is_the_spring_mass_value_of_the_papers_restitution():
    # robot.yaml's zeta is derived from the paper's k_r = 0.67 (linoleum, eq. 16)
    assert legs.damping_ratio_for_restitution(SURFACE.k_r) == pytest.approx(ROBOT.leg_damping_ratio, abs=1e-3)
    zeta = ROBOT.leg_damping_ratio
    assert math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)) == pytest.approx(SURFACE.k_r, abs=2e-3)


def test_tip_over_barrier_of_the_contact_box_is_17_joules():
    barrier = ROBOT.m * G * (math.hypot(ROBOT.d, ROBOT.h) - ROBOT.h)
    assert barrier == pytest.approx(17.1, abs=0.1)


def test_upside_down_at_rest_lies_on_its_contact_face(sim):
    s = sim.reset()
    g = s.truth
    assert g.position[2] == pytest.approx(ROBOT.h, abs=1e-4)   # COM at h: the body carries the robot
    assert g.alpha == pytest.approx(0.0, abs=1e-4)
    assert np.abs(g.velocity).max() < 1e-3 and abs(g.alpha_dot) < 1e-3
    assert g.tail_normal_force + g.toe_normal_force.sum() == pytest.approx(ROBOT.m * G, rel=5e-3)
    # the passive legs rest on their toes with (about) their own weight only
    assert g.toe_contact.all() and g.toe_normal_force.max() < ROBOT.leg_mass * G
    assert np.abs(g.leg_compression).max() < 1e-4
    np.testing.assert_allclose(g.hip_angle, physical.default_hip_angles(ROBOT), atol=2e-3)
    # base_link upside down: its z points down; REP-145 raw specific force reads -g on z
    rot = g.orientation
    assert abs(rot[1]) == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(s.accel, [0.0, 0.0, -G], atol=2e-2)


def test_start_pose_toes_are_ahead_of_the_hips():
    phi = physical.default_hip_angles(ROBOT)
    gamma = wrap(1.5 * math.pi - phi)  # CONVENTIONS, alpha = 0
    assert np.all((gamma > 0) & (gamma < math.pi / 2))


def test_alpha_and_gyro_follow_the_papers_pitch(sim):
    sim.reset(Pose(alpha=0.3, z=1.0, alpha_dot=1.5, hip_angles=[0.0] * 6), settle=False)
    sim.step(np.zeros(6), dt=PARAMS.timestep)
    s = sim.sample()
    assert s.truth.alpha == pytest.approx(0.3 + 1.5 * PARAMS.timestep, abs=1e-4)
    assert s.truth.alpha_dot == pytest.approx(1.5, abs=1e-3)
    # upside down, nose-up rotation is about base_link +y
    assert s.gyro[1] == pytest.approx(1.5, abs=1e-3)
    assert abs(s.gyro[0]) < 1e-9 and abs(s.gyro[2]) < 1e-9
    # free fall: no specific force
    np.testing.assert_allclose(s.accel, 0.0, atol=0.05)


def test_the_gyro_reads_the_periods_mean_rate_like_the_accelerometer(sim):
    """In the air, legs spun up by full duty turn the body back at a rate that changes within each period:
    the gyro reads the period's pitch change over its length, not the rate at its end."""
    sim.reset(Pose(z=1.0, hip_angles=[math.pi] * 6), settle=False)
    dt = PARAMS.control_period
    before = sim.sample()
    ends, means, readings = [], [], []
    for _ in range(5):
        sim.step(np.ones(6))
        s = sim.sample()
        means.append(math.remainder(s.truth.alpha - before.truth.alpha, 2 * math.pi) / dt)
        ends.append(s.truth.alpha_dot)
        readings.append(s.gyro[1])
        before = s
    np.testing.assert_allclose(readings, means, rtol=1e-6, atol=1e-9)
    assert max(abs(e - m) for e, m in zip(ends, means)) > 0.05      # the rate changed within the periods


def test_positive_duty_turns_the_leg_counter_clockwise_in_the_plane(sim):
    sim.reset(Pose(z=1.0, hip_angles=[math.pi] * 6), settle=False)   # legs straight down, in the air
    m, d = sim.model, sim.data
    duty = np.zeros(6)
    duty[4] = 1.0
    for _ in range(10):
        sim.step(duty)
    s = sim.sample()
    assert s.hip_velocity[4] > 1.0 and s.hip_torque[4] > 0.0
    hip = d.xpos[m.body("leg_front_left").id]
    toe = d.site_xpos[m.site("toe_front_left").id]
    # from straight down, counter-clockwise (x right, z up) moves the toe forward (+x)
    assert toe[0] - hip[0] > 0.0
    assert wrap(s.hip_angle[4] - math.pi) > 0.0   # phi grew past pi (wrapped to -pi..)


def test_straight_leg_reaches_l():
    sim = Simulator(ROBOT, quiet_params(), SURFACE, seed=0)
    sim.reset(Pose(hip_angles=[math.pi] * 6, z=1.0), settle=False)
    m, d = sim.model, sim.data
    g = m.geom("toe_rear_left").id
    hip = d.xpos[m.body("leg_rear_left").id]
    assert hip[2] - (d.geom_xpos[g][2] - m.geom_size[g][0]) == pytest.approx(ROBOT.l, abs=1e-12)


def test_legs_touch_nothing_but_the_ground():
    m = Simulator(ROBOT, PARAMS, SURFACE, seed=0).model
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    ground = m.geom("ground").id
    assert m.npair == 7 and np.all(m.pair_geom1 == ground)
    assert m.pair_friction[0, 0] == SURFACE.mu_b and np.all(m.pair_friction[1:, 0] == SURFACE.mu_t)
    # a leg swept through the body makes no contact
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.reset(Pose(hip_angles=[0.0] * 6), settle=False)   # legs point into the air, through nothing
    sim.step(np.zeros(6))
    d = sim.data
    assert all(ground in (c.geom1, c.geom2) for c in d.contact)


def test_planar_and_3d_models_agree_in_the_sagittal_plane():
    runs = []
    for dim in ("planar", "3d"):
        sim = Simulator(ROBOT, quiet_params(dimension=dim), SURFACE, seed=0)
        sim.reset(Pose(alpha=0.6), settle=False)
        alphas = []
        for _ in range(100):
            sim.step(-0.5 * np.ones(6))
            alphas.append(sim.sample().truth.alpha)
        runs.append(np.array(alphas))
    np.testing.assert_allclose(runs[0], runs[1], atol=2e-3)
