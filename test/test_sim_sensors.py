"""Sensor models (500 Hz gyro, accelerometer, encoders, battery) and reproducibility."""
import dataclasses
import math

import numpy as np
import pytest

from rhex_flip.model.kinematics import wrap
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Pose, Simulator, load_sim_params

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()
DT = PARAMS.control_period


def run(seed, steps=250, params=PARAMS):
    sim = Simulator(ROBOT, params, SURFACE, seed=seed)
    out = [sim.sample()]
    for k in range(steps):
        sim.step(-np.ones(6) if k < 100 else np.zeros(6))   # a violent thrust, then passive
        out.append(sim.sample())
    return out


def flat(sample):
    truth = dataclasses.asdict(sample.truth)
    sensors = {f.name: getattr(sample, f.name) for f in dataclasses.fields(sample) if f.name != "truth"}
    return sensors, truth


def assert_bitwise_equal(a, b):
    for key in a:
        assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key


def test_same_seed_gives_a_bitwise_identical_run():
    for sa, sb in zip(run(7), run(7)):
        for part_a, part_b in zip(flat(sa), flat(sb)):
            assert_bitwise_equal(part_a, part_b)


def test_other_seed_changes_the_noise_not_the_physics():
    a, b = run(7, steps=60), run(8, steps=60)
    assert not np.array_equal(a[-1].gyro, b[-1].gyro)
    assert not np.array_equal(a[-1].accel, b[-1].accel)
    assert a[-1].battery_voltage != b[-1].battery_voltage
    for sa, sb in zip(a, b):
        assert_bitwise_equal(flat(sa)[1], flat(sb)[1])


def test_sample_is_taken_once_per_period_and_repeatable():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=1)
    s0 = sim.sample()
    assert s0.t == 0.0 and sim.sample() is s0
    sim.step(np.zeros(6))
    assert sim.sample().t == pytest.approx(DT)
    sim.step(np.zeros(6), dt=4 * DT)
    assert sim.sample().t == pytest.approx(5 * DT)
    with pytest.raises(ValueError, match="multiple"):
        sim.step(np.zeros(6), dt=0.3 * PARAMS.timestep)


def rest_samples(params, seed, n=2000):
    sim = Simulator(ROBOT, params, SURFACE, seed=seed)
    out = []
    for _ in range(n):
        sim.step(np.zeros(6))
        out.append(sim.sample())
    return sim, out


def sensors(**changes):
    """Sim settings whose simulated sensors have these data-sheet figures (robot.yaml overridden)."""
    return PARAMS.replace(override={"robot": changes})


def test_imu_white_noise_and_bias_have_the_configured_size():
    params = sensors(gyro_bias_walk=0.0, accel_bias_walk=0.0)
    sim, out = rest_samples(params, seed=3)
    gyro = np.array([s.gyro - s.truth.angular_velocity for s in out])
    accel = np.array([s.accel for s in out])
    np.testing.assert_allclose(gyro.std(0), ROBOT.gyro_noise_density / math.sqrt(2 * DT), rtol=0.1)
    np.testing.assert_allclose(accel.std(0), ROBOT.accel_noise_density / math.sqrt(2 * DT), rtol=0.1)
    # constant bias: the mean offset is the drawn bias (rest: true rate ~0, specific force (0, 0, -g))
    np.testing.assert_allclose(gyro.mean(0), sim._gyro.bias, atol=3 * gyro.std(0).max() / math.sqrt(len(out)))
    np.testing.assert_allclose(accel.mean(0) - [0.0, 0.0, -9.81], sim._accel.bias, atol=0.01)
    assert np.abs(sim._gyro.bias).max() < 5 * ROBOT.gyro_bias_sigma


def test_gyro_bias_random_walk_grows_with_the_square_root_of_time():
    params = sensors(gyro_noise_density=0.0, gyro_bias_sigma=0.0)
    drift = []
    for seed in range(12):
        sim, out = rest_samples(params, seed=seed, n=500)   # 1 s
        drift.extend(out[-1].gyro - out[-1].truth.angular_velocity)
    assert np.std(drift) == pytest.approx(ROBOT.gyro_bias_walk * math.sqrt(500 * DT), rel=0.3)


def test_encoders_quantize_the_hip_angle_to_counts_of_the_motor_shaft():
    res = ROBOT.encoder_resolution
    assert 2 * math.pi / res == pytest.approx(2000 / ROBOT.m_g)   # 500 lines x4, through the gear
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.reset(Pose(z=1.0, hip_angles=[0.0] * 6), settle=False)
    prev = None
    for _ in range(60):
        sim.step(np.full(6, 0.4))
        s = sim.sample()
        err = wrap(s.truth.hip_angle - s.hip_angle)
        assert np.all((err >= -1e-9) & (err < res + 1e-9))       # floor of the count
        counts = np.round(s.hip_angle / res)
        np.testing.assert_allclose(s.hip_angle, counts * res, atol=1e-9)
        if prev is not None:
            step = wrap(s.hip_angle - prev)
            np.testing.assert_allclose(s.hip_velocity, step / DT, atol=1e-6)
        prev = s.hip_angle
    assert np.all(np.abs(s.hip_velocity - s.truth.hip_velocity) < 2 * res / DT + 0.5)


def test_battery_measurement_is_the_supply_with_noise():
    _, out = rest_samples(PARAMS, seed=2, n=400)
    v = np.array([s.battery_voltage for s in out])
    assert v.mean() == pytest.approx(PARAMS.battery_voltage, abs=0.02)
    assert v.std() == pytest.approx(ROBOT.battery_noise, rel=0.15)


def test_ground_truth_toe_flags_separate_sliding_from_sticking():
    """Full thrust from the start pose: the front toes drive backward and slide, then lift off."""
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    s = sim.sample()
    assert s.truth.pair_contact.all() and s.truth.pair_stuck.all()   # at rest: every toe stuck
    front_back = False
    for _ in range(40):
        sim.step(-np.ones(6))
        g = sim.sample().truth
        assert np.all(g.toe_stuck <= g.toe_contact)
        assert np.all(g.pair_stuck <= g.pair_contact)
        assert np.all(g.toe_slip_speed[~g.toe_contact] == 0.0)
        assert np.all(np.abs(g.toe_slip_velocity) <= g.toe_slip_speed + 1e-12)
        front_back |= bool(np.any(g.toe_contact[4:] & (g.toe_slip_velocity[4:] < -PARAMS.stuck_speed)))
    assert front_back   # the front toes slide backward under thrust (Sec. VI-D)
