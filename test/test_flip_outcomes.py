"""Closed-loop outcomes of the paper (Sec. V-VI) on the MuJoCo simulator, via run_flip.

Each row runs the controller cores sample for sample against the simulator
for seeds 1-5 (~0.5-1 s wall each) with the controller's defaults, as the ROS
trials do. Rows the honest controller does not reach are strict expected
failures (raises=AssertionError) that measure what their name says, with the
measured gap as the reason, so a fix shows up as an XPASS failure to be
un-marked. Figures over seeds 1-20 are in docs/MEASUREMENTS.md.
"""
import dataclasses
import functools

import numpy as np
import pytest

from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.closed_loop import run_flip
from rhex_flip.control.flip_types import Phase
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.sim.simulator import Pose
from rhex_flip.trial import metrics

R = load_robot()
SP = load_sim_params()
SEEDS = (1, 2, 3, 4, 5)
TAIL_DOWN = metrics.TAIL_DOWN   # [m] the tail corner may rise this much during a thrust and still count as down


@functools.lru_cache(maxsize=None)
def trial(surface: str, seed: int, controller: str = "model_based"):
    return run_flip(R, load_surface(surface), SP, controller=controller, seed=seed, t_max=6.0)


def logs(surface, controller="model_based"):
    return [trial(surface, s, controller) for s in SEEDS]


def tail_lift(lg) -> float:
    return metrics.tail_lift_max(R, lg.array("phase"), lg.array("pitch"), lg.array("z"))


def stick_delay(lg):
    return metrics.stick_delay(lg.array("t"), lg.array("phase"), lg.array("thrusts"), lg.array("pair_contact")[:, 1],
                               lg.array("pair_stuck")[:, 0], lg.array("contact_model") == 3)


def per_thrust(lg):
    return metrics.thrust_summaries(lg.array("phase"), lg.array("thrusts"), lg.array("pitch"), lg.array("energy"))


def in_attempt(lg):
    return ~np.isin(lg.array("phase"), (0, 11, 12))


def pitch_error(lg):
    return np.abs(lg.array("pitch") - lg.array("est_pitch"))


def outcome(lg) -> str:
    return f"{'flip' if lg.success else 'no flip'}/{lg.thrusts} thrust(s)/tail {1000 * tail_lift(lg):.0f} mm"


@pytest.mark.parametrize("surface", ["linoleum", "carpet", "asphalt", "packed_dirt"])
def test_flips_in_one_thrust_with_the_tail_down(surface):
    """Paper Sec. VI and Table IV: 100 % success in a single thrust, the tail on the ground. Success as in
    the ROS trial: FLIPPED reported and, 1.5 s later, the robot on its belly (|alpha| > pi - 0.5)."""
    runs = logs(surface)
    assert all(lg.success and lg.thrusts == 1 for lg in runs), [outcome(lg) for lg in runs]
    assert max(tail_lift(lg) for lg in runs) <= TAIL_DOWN, [outcome(lg) for lg in runs]


def test_the_switch_to_the_stuck_toe_model_follows_the_true_stick():
    """Linoleum: the kinematic detector switches 0-30 ms after the rear toe truly sticks (paper Sec. V-C's
    future work; the paper's acceleration detector switched 74-94 ms early)."""
    delays = [stick_delay(lg) for lg in logs("linoleum")]
    assert all(d is not None and 0.0 <= d <= 0.030 for d in delays), delays


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured (seeds 1-10): on the MuJoCo robot the apex grows from 0.71-0.74 rad (peak body energy "
    "12.6-13.0 J) on the first thrust to 0.77-0.92 rad (13.3-14.9 J) on the second, and the third's is "
    "0.77-0.81 rad (13.4-13.9 J), not higher (3 thrusts, no flip, the tail down): the renewed thrust "
    "injects what the collision takes, below the 17 J tail-corner barrier. The paper's rigid model plant "
    "does worse: 0.72 rad (13.7-14.7 J, sliding KE included), then 0.63-0.64 rad. The tail-free retry after "
    "the pumping (ROS, seeds 1-20) reaches 0.73 rad with 17.0 J, the tail 5-6 cm up, and does not flip either"))
def test_linoleum_scaled_pumps_to_a_flip_with_the_tail_down():
    """Paper Sec. VI-E: with the torque limits cut 20/20/90 % the flip takes 3 thrusts, 10/10."""
    runs = logs("linoleum_scaled")
    assert all(lg.success and lg.thrusts >= 2 and tail_lift(lg) <= TAIL_DOWN for lg in runs), \
        [outcome(lg) for lg in runs]


def test_linoleum_scaled_pumps_energy():
    """What the pumping does reach: the first thrust fails and the next raises the apex."""
    for lg in logs("linoleum_scaled"):
        apexes = [p["apex"] for p in per_thrust(lg)]
        assert len(apexes) >= 2 and apexes[1] > apexes[0] + 0.05, apexes


def test_a_weak_battery_flips_carpet_by_the_tail_free_retry():
    """Carpet on a 21 V battery (the fault sweep's sag, from the start): the tail-down thrusts keep the tail down
    and stall below the flip; the one retry from rest, its tail constraint spent, flips with the tail lifted."""
    sp = dataclasses.replace(SP, battery_voltage=21.0)
    for seed in (1, 2, 3):
        lg = run_flip(R, load_surface("carpet"), sp, seed=seed, t_max=8.0)
        phase, thrusts = lg.array("phase"), lg.array("thrusts")
        tail_down_part = np.where(thrusts < lg.thrusts, phase, 0)
        lift_before = metrics.tail_lift_max(R, tail_down_part, lg.array("pitch"), lg.array("z"))
        assert lg.success and lg.thrusts >= 2 and metrics.log_figures(R, lg)["retried"], outcome(lg)
        assert lift_before <= TAIL_DOWN < tail_lift(lg), (lift_before, outcome(lg))


def test_open_loop_never_flips_on_linoleum():
    """Paper Sec. V-F: the first-generation controller, tuned for as much thrust as possible with the
    tail on the ground (bench.open_loop_tuning), never flips RHex 1.5 (paper: max pitch ~0.75 rad)."""
    runs = logs("linoleum", "open_loop")
    assert not any(lg.flipped for lg in runs), [outcome(lg) for lg in runs]
    assert max(tail_lift(lg) for lg in runs) <= TAIL_DOWN, [outcome(lg) for lg in runs]


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "the ground is not modelled: thick grass is linoleum-like friction (mu_t 0.35 guessed) on a rigid floor, "
    "without the yielding, entangling ground that defeats the paper's robot; the simulated robot flips"))
def test_thick_grass_defeats_the_flip():
    """Table IV: 0 % on thick grass."""
    assert not any(lg.flipped for lg in logs("thick_grass"))


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "the ground is not modelled: thin grass is a guessed mu_t 0.5 on a rigid floor; every seed flips"))
def test_thin_grass_fails_one_flip_in_ten():
    """Table IV: 90 % on thin grass."""
    runs = [trial("thin_grass", s) for s in range(1, 11)]
    assert sum(lg.success for lg in runs) == 9


def test_estimator_pitch_error_through_multi_thrust_attempts():
    """Through several thrusts and impacts the estimate stays within 0.05 rad: each collision's kinematic
    pitch, which reads the compressed front legs as rigid, is weighted against the gyro's own uncertainty."""
    errs = [pitch_error(lg)[in_attempt(lg)].max() for lg in logs("linoleum_scaled")]
    assert all(lg.thrusts >= 2 for lg in logs("linoleum_scaled"))
    assert max(errs) < 0.05, np.round(errs, 3)


def test_estimator_pitch_error_single_thrust():
    errs = [pitch_error(lg)[in_attempt(lg)].max() for lg in logs("linoleum")]
    assert max(errs) < 0.05, np.round(errs, 3)


def test_max_pitch_is_a_measurement_not_the_flip_threshold():
    """The reported max pitch is the ground truth's largest up to FLIPPED, not the FLIPPED threshold that the
    estimate crossed (the two differ by the estimate's error there, which can be under 0.1 mrad)."""
    for lg in logs("linoleum"):
        phase, truth = lg.array("phase"), lg.array("pitch")
        start, flipped = np.flatnonzero(phase != Phase.IDLE)[0], np.flatnonzero(phase == Phase.FLIPPED)[0]
        reported = metrics.log_figures(R, lg)["max_pitch"]
        assert reported == truth[start:flipped + 1].max() != lg.array("est_pitch")[start:flipped + 1].max()


@pytest.mark.parametrize("k", range(4))
def test_a_new_goal_flips_from_legs_left_anywhere_by_a_fall(k):
    """A goal after a fall (limp legs, e.g. after an optimizer restart) starts wherever the legs are.

    Pose I swings each leg with its toe overhead (kinematics.swing_through_air): the shorter
    way round, a toe resting on the far side levered the body nose-down past the abort limit.
    The swing may drop the body onto its tail; Pose II waits for the estimator's rest, which re-levels the
    pitch, so that Thrust I starts from rest as a nominal start does and flips in one thrust.
    """
    hips = np.random.default_rng(100 + k).uniform(-np.pi, np.pi, 6)
    log = run_flip(R, load_surface("linoleum"), SP, seed=1, t_max=5.0, start_pose=Pose(hip_angles=hips))
    phase = log.array("phase")
    posing = np.isin(phase, (Phase.POSE_I, Phase.POSE_II))
    assert log.array("pitch")[posing].min() > -0.1, hips
    first = np.flatnonzero(phase == Phase.THRUST_I)[0]
    # at rest, within the accelerometer's bias-limited tilt (accel_bias_sigma / g, 5 mrad) of the truth
    assert abs(log.array("est_pitch")[first] - log.array("pitch")[first]) < R.accel_bias_sigma / GRAVITY, hips
    assert log.success and log.thrusts == 1, (hips, log.message)


def test_the_controller_says_flipped_only_of_a_robot_that_lands_upright():
    """Carpet's random plant 189 (a weak motor, the closed-loop sweep of docs/MEASUREMENTS.md): its tail-free
    retry's apex is at the tip-over and the body rocks back over the tail corner. The machine's verdict is
    the truth's (before: FLIPPED, the robot on its back)."""
    from rhex_flip.control.max_thrust import MaxThrustConfig
    from rhex_flip.trial import random_plants
    surface = load_surface("carpet")
    plant = random_plants.sim_params(SP, random_plants.draw(189, R, surface))
    lg = run_flip(R, surface, plant, seed=189, t_max=13.0, thrust_config=MaxThrustConfig(estimate_friction=True))
    tip_over = np.pi / 2 - np.arctan2(R.h, R.d)
    assert lg.max_pitch >= tip_over                      # the body reached the tip-over about the tail corner
    assert lg.flipped == lg.upright, lg.message
