"""Duty mapping core: eq. (17), clipping, watchdog, rejection of bad input."""
import numpy as np
import pytest

from rhex_flip.control.duty_map import DutyMapper
from rhex_flip.model.motor import duty_from_torque, torque_from_duty
from rhex_flip.model.params import load_robot

ROBOT = load_robot()


def ready_mapper(t=0.0, tau=(0.5, -0.5, 1.0, -1.0, 2.0, -2.0), speed=(1, -1, 2, -2, 3, -3), v=23.5):
    m = DutyMapper(ROBOT)
    assert m.set_torque(tau, t) and m.set_hip_speeds(speed, t) and m.set_battery(v, t)
    return m


def test_duty_is_eq17_and_reproduces_the_torque():
    m = ready_mapper()
    d = m.duty(0.001)
    np.testing.assert_allclose(torque_from_duty(ROBOT, d, np.array([1, -1, 2, -2, 3, -3]), 23.5),
                               [0.5, -0.5, 1.0, -1.0, 2.0, -2.0], rtol=1e-12)


def test_duty_is_clipped_to_unit_limits():
    m = ready_mapper(tau=(50.0, -50.0, 0, 0, 0, 0), speed=(0,) * 6)
    d = m.duty(0.0)
    assert d[0] == 1.0 and d[1] == -1.0 and m.status.clipped == 2


def test_duty_zero_when_command_older_than_timeout():
    m = ready_mapper()
    assert np.any(m.duty(0.019))
    m.set_hip_speeds((0,) * 6, 0.02)
    assert not np.any(m.duty(0.0201))
    assert m.status.stale_zeroed == 1


def test_duty_zero_before_any_battery_measurement():
    m = DutyMapper(ROBOT)
    m.set_torque((1.0,) * 6, 0.0)
    m.set_hip_speeds((0.0,) * 6, 0.0)
    assert not np.any(m.duty(0.0))


@pytest.mark.parametrize("bad", [(np.nan, 0, 0, 0, 0, 0), (np.inf, 0, 0, 0, 0, 0), (1.0,) * 5, (1.0,) * 7])
def test_bad_torque_is_rejected_and_previous_command_kept(bad):
    m = ready_mapper()
    before = m.duty(0.0)
    assert not m.set_torque(bad, 0.001)
    assert m.status.rejected_torque == 1
    np.testing.assert_array_equal(m.duty(0.001), before)
    assert np.all(np.isfinite(before))


@pytest.mark.parametrize("volts", [np.nan, -1.0, 0.0, 1e3])
def test_bad_battery_voltage_is_rejected(volts):
    m = DutyMapper(ROBOT)
    assert not m.set_battery(volts, 0.0)
    assert m.status.rejected_battery == 1


def test_duty_from_torque_inverse_of_torque_from_duty():
    rng = np.random.default_rng(0)
    tau, speed, v = rng.uniform(-5, 5, 100), rng.uniform(-30, 30, 100), rng.uniform(18, 26, 100)
    np.testing.assert_allclose(torque_from_duty(ROBOT, duty_from_torque(ROBOT, tau, speed, v), speed, v),
                               tau, rtol=1e-12, atol=1e-12)
