"""Bad duty commands are rejected per motor (zero torque), counted, and never integrated."""
import numpy as np
import pytest

from rhex_flip.model.motor import torque_from_duty
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Pose, Simulator, load_sim_params

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()


@pytest.fixture
def spinning():
    """Robot in free fall with every leg spinning, so zero torque differs from zero duty (braking)."""
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.reset(Pose(z=2.0, hip_angles=[0.0] * 6), settle=False)
    for _ in range(20):
        sim.step(np.full(6, 0.5))
    return sim


@pytest.mark.parametrize("bad, counter", [(np.nan, "nonfinite"), (np.inf, "nonfinite"), (-np.inf, "nonfinite"),
                                          (1.5, "out_of_range"), (-1.0001, "out_of_range")])
def test_bad_entry_switches_off_only_that_motor(spinning, bad, counter):
    duty = np.full(6, 0.5)
    duty[3] = bad
    spinning.step(duty)
    s = spinning.sample()
    assert s.hip_torque[3] == 0.0 and abs(s.truth.hip_velocity[3]) > 1.0   # off, not braking
    others = [0, 1, 2, 4, 5]
    np.testing.assert_allclose(s.hip_torque[others],
                               torque_from_duty(ROBOT, 0.5, s.truth.hip_velocity[others], PARAMS.battery_voltage))
    expected = np.zeros(6, dtype=int)
    expected[3] = 1
    np.testing.assert_array_equal(getattr(spinning.rejections, counter), expected)
    assert spinning.rejections.total == 1
    assert np.all(np.isfinite(spinning.data.qpos)) and np.all(np.isfinite(spinning.data.qvel))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), np.zeros((2, 3)), None, "fast", [0.1, "x", 0, 0, 0, 0]])
def test_malformed_command_switches_off_every_motor(spinning, bad):
    spinning.step(bad)
    s = spinning.sample()
    assert np.all(s.hip_torque == 0.0)
    assert spinning.rejections.wrong_size == 1 and spinning.rejections.total == 6


def test_next_valid_command_is_applied_again(spinning):
    duty = np.full(6, 0.5)
    duty[0] = np.nan
    spinning.step(duty)
    spinning.step(np.full(6, -0.3))
    s = spinning.sample()
    np.testing.assert_allclose(s.hip_torque, torque_from_duty(ROBOT, -0.3, s.truth.hip_velocity, PARAMS.battery_voltage))
    assert spinning.rejections.nonfinite[0] == 1 and spinning.rejections.total == 1


def test_limits_are_inclusive():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    sim.step(np.array([1.0, -1.0, 0.0, 1.0, -1.0, 0.0]))
    assert sim.rejections.total == 0


def test_counters_accumulate_over_steps():
    sim = Simulator(ROBOT, PARAMS, SURFACE, seed=0)
    for k in range(5):
        sim.step(np.array([np.nan, 2.0, 0.0, 0.0, 0.0, 0.0]))
    sim.step([0.0] * 3)
    assert sim.rejections.nonfinite[0] == 5 and sim.rejections.out_of_range[1] == 5
    assert sim.rejections.wrong_size == 1 and sim.rejections.total == 16
