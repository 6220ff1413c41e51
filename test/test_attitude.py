"""Attitude estimator core: integration, bias at rest, kinematic resets, bad input."""
import math

import numpy as np
import pytest

from rhex_flip.control import quaternion as quat
from rhex_flip.control.attitude import GRAVITY, AttitudeConfig, AttitudeEstimator

DT = 0.002
UPSIDE_DOWN = quat.from_axis_angle((1.0, 0.0, 0.0), math.pi)


def imu_samples(q, omega_world, accel_world=(0.0, 0.0, 0.0)):
    """Gyro and accelerometer readings (body frame) for world rate and acceleration."""
    qc = np.array([q[0], -q[1], -q[2], -q[3]])
    gyro = quat.rotate(qc, omega_world)
    accel = quat.rotate(qc, np.asarray(accel_world) + (0.0, 0.0, GRAVITY))
    return gyro, accel


def flip_profile(t):
    """A pitch-up, fall-back, pitch-up-again rate about world -y [rad/s]."""
    return 3.0 * math.sin(2 * math.pi * t / 1.2) * math.exp(-0.2 * t)


def test_pitch_follows_planar_rotation_through_vertical():
    est = AttitudeEstimator(q0=UPSIDE_DOWN)
    q_true = UPSIDE_DOWN.copy()
    err = 0.0
    for k in range(1500):
        w_world = np.array([0.0, -2.0, 0.0])  # counter-clockwise in x-z: nose up
        gyro, accel = imu_samples(q_true, w_world, (0.0, 0.0, 20.0))
        q_true = quat.normalized(quat.multiply(quat.from_axis_angle((0, -1, 0), 2.0 * DT), q_true))
        e = est.update(gyro, accel, DT)
        err = max(err, abs(math.remainder(e.pitch - quat.paper_pitch(q_true), 2 * math.pi)))
        assert e.pitch_rate == pytest.approx(2.0, abs=1e-9)
    assert err < 1e-9  # 3 s at 2 rad/s: through alpha = pi/2 and beyond, no singularity


def test_bias_is_learnt_at_rest_and_removed():
    bias = np.array([0.01, -0.05, 0.02])
    rng = np.random.default_rng(1)
    est = AttitudeEstimator()
    for _ in range(2500):  # 5 s at rest upside down
        gyro, accel = imu_samples(UPSIDE_DOWN, (0, 0, 0))
        est.update(gyro + bias + rng.normal(0, 0.003, 3), accel + rng.normal(0, 0.05, 3), DT)
    np.testing.assert_allclose(est.bias, bias, atol=3e-3)
    assert abs(quat.paper_pitch(est.q)) < 0.01
    # Up-side-down tilt found from the accelerometer: body z points down.
    assert quat.rotate(est.q, (0, 0, 1))[2] < -0.999


def test_pitch_error_stays_small_through_a_noisy_flip_profile():
    bias = np.array([0.0, 0.03, 0.0])
    rng = np.random.default_rng(2)
    est = AttitudeEstimator()
    q_true = UPSIDE_DOWN.copy()
    for _ in range(1000):
        g, a = imu_samples(q_true, (0, 0, 0))
        est.update(g + bias + rng.normal(0, 0.005, 3), a, DT)
    worst = 0.0
    for k in range(1500):
        rate = flip_profile(k * DT)
        g, a = imu_samples(q_true, (0, -rate, 0), (0, 0, 30.0 * math.sin(k)))
        q_true = quat.normalized(quat.multiply(quat.from_axis_angle((0, -1, 0), rate * DT), q_true))
        e = est.update(g + bias + rng.normal(0, 0.005, 3), a, DT)
        worst = max(worst, abs(e.pitch - quat.paper_pitch(q_true)))
    assert worst < 0.02


def test_no_kinematic_reset_from_thrust_vibration():
    est = AttitudeEstimator(AttitudeConfig(reset_window=0.2), q0=UPSIDE_DOWN)
    g, _ = imu_samples(UPSIDE_DOWN, (0, -3.0, 0))  # pitching up fast, IMU shaken hard
    for _ in range(50):
        e = est.update(g, np.array([0.0, 0.0, 60.0]), DT, kinematic_pitch=0.1)
        assert not e.kinematic_reset
    assert est.impacts == 0


def test_kinematic_reset_only_after_impact_and_within_window():
    est = AttitudeEstimator(AttitudeConfig(reset_window=0.2), q0=UPSIDE_DOWN)
    g, a = imu_samples(UPSIDE_DOWN, (0, 1.0, 0))  # falling back: nose down at 1 rad/s
    e = est.update(g, a * 1.0 + (0, 0, 0), DT, kinematic_pitch=0.1)
    assert not e.kinematic_reset  # moving, no impact: the gyro is trusted
    e = est.update(g, np.array([0.0, 0.0, 60.0]), DT, kinematic_pitch=0.1)
    assert e.kinematic_reset and e.pitch == pytest.approx(0.1, abs=1e-12)
    e = est.update(g, np.array([0.0, 0.0, 60.0]), DT, kinematic_pitch=0.9)
    assert not e.kinematic_reset  # too far from the estimate: refused
    assert quat.rotate(est.q, (0, 0, 1))[2] < 0  # still upside down, roll kept


def test_reset_keeps_roll_and_yaw():
    q = quat.multiply(quat.from_axis_angle((0, 0, 1), 0.3), UPSIDE_DOWN)
    est = AttitudeEstimator(AttitudeConfig(reset_window=1.0), q0=q)
    before = quat.rotate(est.q, (0, 1, 0))
    assert est.reset_pitch(0.4)
    assert quat.paper_pitch(est.q) == pytest.approx(0.4, abs=1e-12)
    np.testing.assert_allclose(quat.rotate(est.q, (0, 1, 0))[1], before[1], atol=1e-12)


@pytest.mark.parametrize("gyro,accel,dt", [((np.nan, 0, 0), (0, 0, 9.8), DT), ((0, 0), (0, 0, 9.8), DT),
                                           ((0, 0, 0), (0, np.inf, 9.8), DT), ((0, 0, 0), (0, 0, 9.8), -DT),
                                           ((0, 0, 0), (0, 0, 9.8), np.nan)])
def test_bad_samples_are_refused_and_state_unchanged(gyro, accel, dt):
    est = AttitudeEstimator(q0=UPSIDE_DOWN)
    q = est.q.copy()
    with pytest.raises(ValueError):
        est.update(gyro, accel, dt)
    np.testing.assert_array_equal(est.q, q)


def test_a_robot_moved_while_at_rest_is_relevelled_and_drift_is_corrected_gently():
    """Estimated on its belly (after a flip) but lying on its back (put there by hand): re-level at rest."""
    on_belly = quat.multiply(quat.from_axis_angle((0, -1, 0), math.pi), UPSIDE_DOWN)
    est = AttitudeEstimator(q0=on_belly)
    assert abs(abs(quat.paper_pitch(est.q)) - math.pi) < 1e-9
    for _ in range(600):                                   # 1.2 s at rest on its back
        est.update(*imu_samples(UPSIDE_DOWN, (0, 0, 0)), DT)
    assert est.relevels == 1 and abs(quat.paper_pitch(est.q)) < 1e-6
    # a drift well inside relevel_angle: corrected a share per sample, no jump
    tilted = quat.multiply(quat.from_axis_angle((0, -1, 0), 0.2), UPSIDE_DOWN)
    est = AttitudeEstimator(q0=tilted)
    pitches = [est.update(*imu_samples(UPSIDE_DOWN, (0, 0, 0)), DT).pitch for _ in range(600)]
    assert est.relevels == 0 and abs(pitches[-1]) < 1e-3
    assert max(abs(a - b) for a, b in zip(pitches, pitches[1:])) < 0.2 * 0.06


def test_the_level_pitch_is_the_level_attitudes_pitch():
    """quat.level_pitch, the closed form the estimator's rest check uses, equals the pitch of
    level_with_heading's attitude, also with the nose near vertical and upside down."""
    rng = np.random.default_rng(7)
    ups = list(rng.normal(size=(500, 3))) + [np.array(v) for v in
                                             ((1.0, 0.0, 1e-9), (-1.0, 1e-3, 0.0), (0.0, 0.0, -1.0), (0.3, 0.0, -9.8))]
    for up in ups:
        assert quat.level_pitch(up) == pytest.approx(quat.paper_pitch(quat.level_with_heading(up)), abs=1e-8)
