"""Hip motors and amplifier of the simulated robot (paper Fig. 6, eq. 14) and their options."""
import math

import numpy as np
import pytest

from rhex_flip.model.motor import motor_torque_limits, torque_from_duty
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Pose, Simulator, load_sim_params
from rhex_flip.sim import physical

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()
V_S = PARAMS.battery_voltage


@pytest.mark.parametrize("dim", ["planar", "3d"])
def test_stall_torque_matches_eq14(dim):
    """A rear leg at full negative duty presses its toe into the floor and stalls."""
    sim = Simulator(ROBOT, PARAMS.replace(dimension=dim), SURFACE, seed=0)
    sim.reset()
    duty = np.zeros(6)
    duty[0] = -1.0
    for _ in range(250):
        sim.step(duty)
    s = sim.sample()
    stall = motor_torque_limits(ROBOT, 0.0, V_S)[0]
    assert abs(s.truth.hip_velocity[0]) < 1e-3
    assert s.hip_torque[0] == pytest.approx(stall, rel=1e-4)
    assert stall == pytest.approx(-5.26, abs=0.01)   # ~6 N m rated at 24 V without the amplifier's r_d


@pytest.mark.parametrize("duty", [1.0, 0.5, -0.8])
def test_no_load_speed_matches_eq14(duty):
    """In free fall a leg meets no load: it spins up to where the limit (14) is zero."""
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.reset(Pose(z=1.5, hip_angles=[0.0] * 6), settle=False)
    cmd = np.zeros(6)
    cmd[2] = duty
    for _ in range(100):   # 0.2 s, 13 mechanical time constants
        sim.step(cmd)
    s = sim.sample()
    no_load = duty * V_S * ROBOT.m_g * ROBOT.K_s
    assert s.truth.hip_velocity[2] == pytest.approx(no_load, rel=2e-3)
    assert float(torque_from_duty(ROBOT, duty, no_load, V_S)) == pytest.approx(0.0, abs=1e-12)
    assert abs(s.hip_torque[2]) < 0.02


def test_delivered_torque_is_eq14s_motor_model_at_the_actual_hip_speed():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.reset()
    rng = np.random.default_rng(3)
    for _ in range(200):
        duty = rng.uniform(-1.0, 1.0, 6)
        sim.step(duty)
        s = sim.sample()
        np.testing.assert_allclose(s.hip_torque, torque_from_duty(ROBOT, duty, s.truth.hip_velocity, V_S),
                                   rtol=1e-9, atol=1e-9)


def test_battery_sag_follows_the_ideal_transformer_amplifier():
    sim = Simulator(ROBOT, PARAMS.replace(battery_resistance=0.2), SURFACE, seed=0)
    sim.reset()
    rng = np.random.default_rng(5)
    for _ in range(100):
        duty = rng.uniform(-1.0, 1.0, 6)
        speed = sim.data.qvel[sim._hip_v].copy()   # the speeds the sag is computed from
        sim.step(duty)
        v_s = sim.sample().truth.supply_voltage
        current = (duty * v_s - speed / (ROBOT.m_g * ROBOT.K_s)) / ROBOT.r_total   # armature currents
        assert v_s == pytest.approx(V_S - 0.2 * float(np.dot(duty, current)), rel=1e-12)
    # all motors stalled at full duty: v_s = E / (1 + r 6 / R)
    sim.reset(Pose(z=1.0), settle=False)
    sim.step(np.ones(6))
    assert sim.sample().truth.supply_voltage == pytest.approx(V_S / (1 + 0.2 * 6 / ROBOT.r_total))


def test_stiff_battery_is_the_default():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.step(np.ones(6))
    assert sim.sample().truth.supply_voltage == V_S


def test_armature_inductance_lags_the_torque_by_l_over_r():
    inductance = 0.01   # 10 mH, exaggerated so the lag spans the 2 ms period (RE25: ~0.24 mH)
    tau_e = inductance / ROBOT.r_total
    lagged = Simulator(ROBOT, PARAMS.replace(motor_inductance=inductance), SURFACE, seed=0)
    plain = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    out = []
    for sim in (lagged, plain):
        sim.reset(Pose(z=1.0, hip_angles=[0.0] * 6), settle=False)
        sim.step(np.ones(6))
        s = sim.sample()
        out.append(s.hip_torque[0] + physical.motor_coefficients(ROBOT, V_S)[1] * s.truth.hip_velocity[0])
    gain = physical.motor_coefficients(ROBOT, V_S)[0]
    assert out[1] == pytest.approx(gain, rel=1e-9)
    assert out[0] == pytest.approx(gain * (1 - math.exp(-PARAMS.control_period / tau_e)), rel=1e-6)
    assert physical.electrical_time_constant(ROBOT, 0.24e-3) == pytest.approx(1.14e-4, rel=1e-2)


def test_torque_error_is_a_per_motor_gain_drawn_at_reset():
    sim = Simulator(ROBOT, PARAMS.replace(torque_error_rms=0.06), SURFACE, seed=11)
    errors = []
    for _ in range(40):
        sim.reset(Pose(z=1.0, hip_angles=[0.0] * 6), settle=False)
        for _ in range(3):
            sim.step(np.full(6, 0.7))
            s = sim.sample()
            model = torque_from_duty(ROBOT, 0.7, s.truth.hip_velocity, V_S)
            np.testing.assert_allclose(s.hip_torque / model, 1.0 + sim.torque_error, rtol=1e-9)
        errors.append(sim.torque_error.copy())
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms == pytest.approx(0.06, rel=0.15)
    assert np.ptp(np.array(errors), axis=0).min() > 0.0   # redrawn at every reset


def test_no_torque_error_by_default():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=11)
    assert not sim.torque_error.any()
