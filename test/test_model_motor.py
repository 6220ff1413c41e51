"""Resistive motor and amplifier model: eq. (14) limits and eq. (17) duty."""
import numpy as np
import pytest

from rhex_flip.model import motor
from rhex_flip.model.params import load_robot

P = load_robot()


def test_stall_torque_at_24_volts_is_5_37_newton_metres_per_motor():
    lo, hi = motor.motor_torque_limits(P, 0.0, 24.0)
    stall = P.h_g * P.K_tau * 24.0 / (P.r_total * P.m_g)
    assert hi == pytest.approx(stall) and lo == pytest.approx(-stall)
    assert hi == pytest.approx(5.37, abs=0.01)           # in line with the 6 N m stall rating


def test_no_load_speed_leaves_no_torque():
    no_load = 24.0 * P.m_g * P.K_s                        # hip speed where the back-EMF equals v_s
    assert no_load == pytest.approx(42.63, abs=0.01)
    lo, hi = motor.motor_torque_limits(P, no_load, 24.0)
    assert hi == pytest.approx(0.0, abs=1e-12) and lo == pytest.approx(-2 * 5.3733, abs=1e-3)
    assert motor.back_emf(P, no_load) == pytest.approx(24.0)


def test_duty_and_torque_are_exact_inverses():
    rng = np.random.default_rng(0)
    duty, speed, v_s = rng.uniform(-1, 1, 1000), rng.uniform(-40, 40, 1000), rng.uniform(18, 26, 1000)
    tau = motor.torque_from_duty(P, duty, speed, v_s)
    assert motor.duty_from_torque(P, tau, speed, v_s) == pytest.approx(duty, abs=1e-12)
    tau2 = rng.uniform(-6, 6, 1000)
    assert motor.torque_from_duty(P, motor.duty_from_torque(P, tau2, speed, v_s), speed, v_s) == pytest.approx(
        tau2, abs=1e-12)


def test_pair_limits_are_motors_per_pair_times_scale():
    speed = np.array([-5.0, 0.0, 12.0])
    lo1, hi1 = motor.motor_torque_limits(P, speed, 23.5)
    lo, hi = motor.pair_torque_limits(P, speed, 23.5, (0.2, 0.2, 0.9))
    assert lo == pytest.approx(lo1 * P.motors_per_pair * np.array([0.2, 0.2, 0.9]))
    assert hi == pytest.approx(hi1 * P.motors_per_pair * np.array([0.2, 0.2, 0.9]))
    assert (hi - lo == pytest.approx(2 * P.motors_per_pair * 5.3733 * 23.5 / 24 * np.array([0.2, 0.2, 0.9]), rel=1e-4))
