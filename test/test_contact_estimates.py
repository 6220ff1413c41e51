"""The contact state the controller estimates, against the simulator's truth, in closed-loop flips.

Body velocity (accelerometer integrated from rest), each touching toe's speed along the ground and each
leg's compression (docs/CONVENTIONS.md, "Contact state from kinematics"), over the thrust phases of
seeded linoleum and carpet flips with the project's sensor noise.
"""
import functools
import math

import numpy as np
import pytest

from rhex_flip.control.flip_machine import THRUST_PHASES
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.closed_loop import run_flip
from rhex_flip.sim.sim_params import load_sim_params

ROBOT = load_robot()
CASES = [(s, k) for s in ("linoleum", "carpet") for k in (1, 2, 3)]


@functools.lru_cache(maxsize=None)
def flip(surface, seed):
    return run_flip(ROBOT, load_surface(surface), load_sim_params(), seed=seed, t_max=3.0)


def thrusting(log):
    return np.isin(log.array("phase"), [int(p) for p in THRUST_PHASES])


@pytest.mark.parametrize("surface,seed", CASES)
def test_body_velocity_from_the_accelerometer_stays_within_a_few_cm_per_s(surface, seed):
    """Over a thrust (~0.5 s) a 5 mg bias drifts ~2.5 cm/s and a 0.01 rad attitude error ~5 cm/s: the
    estimate stays within 10 cm/s of the truth, and within 3 sigma at the thrust's end."""
    log = flip(surface, seed)
    a, on = log.array, thrusting(log)
    err = np.abs(a("est_velocity")[on][:, [0, 2]] - a("velocity")[on][:, [0, 2]])
    assert err.max() <= 0.10, err.max()
    assert err[-1].max() <= 3.0 * a("est_velocity_sigma")[on][-1], (err[-1], a("est_velocity_sigma")[on][-1])


@pytest.mark.parametrize("surface,seed", CASES)
def test_rear_toe_speed_and_compression_follow_the_truth(surface, seed):
    """Where the rear toes touch (truth and estimate agree), the estimated toe speed is typically within
    its sigma of the true one, and within 3 sigma on most samples: the rest sit on the stick-slip
    chatter's transitions, where the true speed changes by more than 0.1 m/s from one sample to the next
    (77-90 % of them, measured on linoleum 1 and carpet 3). The compression is within 2 mm typically."""
    log = flip(surface, seed)
    a = log.array
    est, sigma, true = a("toe_speed")[:, 0], a("toe_speed_sigma")[:, 0], a("true_toe_speed")[:, 0]
    m = thrusting(log) & a("pair_contact")[:, 0] & a("est_contact")[:, 0] & np.isfinite(est)
    assert m.sum() > 100
    z = np.abs(est[m] - true[m]) / sigma[m]
    assert np.median(z) <= 1.5, np.median(z)
    assert np.mean(z <= 3.0) >= 0.7, np.mean(z <= 3.0)
    comp_err = np.abs(a("compression")[m, 0] - a("true_compression")[m, 0])
    assert np.median(comp_err) <= 0.002, np.median(comp_err)


def test_inertial_velocity_integrates_from_rest_and_its_sigma_grows():
    from rhex_flip.control.inertial_velocity import InertialVelocity
    iv = InertialVelocity(ROBOT)
    level, g, dt = np.array([1.0, 0.0, 0.0, 0.0]), 9.81, 0.002
    for _ in range(200):   # at rest: the specific force seen is the rest reference, the velocity zero
        v, sigma = iv.update(level, np.array([0.0, 0.0, g]), dt, at_rest=True)
    assert np.allclose(v, 0.0) and sigma == 0.0
    sigmas = []
    for _ in range(250):   # 0.5 s at 2 m/s^2 forward
        v, sigma = iv.update(level, np.array([2.0, 0.0, g]), dt, at_rest=False)
        sigmas.append(sigma)
    assert v == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)
    assert np.all(np.diff(sigmas) > 0.0)
    _, with_attitude = iv.update(level, np.array([2.0, 0.0, g]), dt, at_rest=False, attitude_sigma=0.01)
    assert with_attitude > sigmas[-1]    # a larger attitude error tilts gravity into the velocity


def _rested_inertial_velocity(dt=0.002):
    from rhex_flip.control.inertial_velocity import InertialVelocity
    iv, level = InertialVelocity(ROBOT), np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(200):
        iv.update(level, np.array([0.0, 0.0, 9.81]), dt, at_rest=True)
    return iv, level


def test_a_lost_sample_on_a_ramp_is_bridged_by_its_neighbours_mean():
    """On a ramping acceleration (a thrust's onset), integrating the sample after a gap over the whole gap
    is off by the ramp's change per period; the bridge is exact for a ramp. 1 sample in 10 lost here."""
    iv, level = _rested_inertial_velocity()
    dt, ramp, t, last = 0.002, 100.0, 0.0, 0.0   # [s], [m/s^3]
    for k in range(1, 251):
        t = k * dt
        if k % 10 == 5:
            continue                           # lost: never delivered
        mean = ramp * (t - dt / 2)             # the sensor's mean over its period of a linear ramp
        v, _ = iv.update(level, np.array([mean, 0.0, 9.81]), t - last, at_rest=False)
        last = t
    assert iv.stream.lost == 25
    assert v[0] == pytest.approx(ramp * t ** 2 / 2, abs=1e-9)   # whereas a_next * gap is off by 25 * ramp * dt^2


def test_a_lost_sample_across_a_step_widens_the_sigma_by_the_step():
    """A step between the samples either side of a gap happened at an unknown time within it: the bridge
    takes the middle, off by up to half the step times the gap, and the sigma grows by step * gap / sqrt(12)."""
    iv, level = _rested_inertial_velocity()
    dt, step = 0.002, 30.0
    _, before = iv.update(level, np.array([0.0, 0.0, 9.81]), dt, at_rest=False)
    v, after = iv.update(level, np.array([step, 0.0, 9.81]), 2 * dt, at_rest=False)   # one sample lost
    assert v[0] == pytest.approx(step * dt / 2 + step * dt)
    assert math.sqrt(after ** 2 - before ** 2) == pytest.approx(step * dt / math.sqrt(12.0), rel=0.05)
    for true_lost in (0.0, step):                  # whatever the lost sample's value, within 3 sigma
        assert abs(v[0] - (true_lost * dt + step * dt)) <= 3.0 * after
