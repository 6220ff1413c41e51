"""Closed-loop outcomes of the paper (Sec. V-VI) on the MuJoCo simulator, via run_flip.

Each row runs the controller cores sample for sample against the simulator
for several seeds (~0.3-0.6 s wall each). Rows the honest controller does not
reach are marked xfail(strict=True) with the measured gap, so the gap stays
visible and a fix shows up as an XPASS failure to be un-marked.

The controller runs with its defaults (max_thrust.DEFAULT_TAIL_FORCE_MARGIN,
the surfaces' stiction thresholds), as the ROS trials do.
"""
import functools

import numpy as np
import pytest

from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.closed_loop import run_flip
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.sim.simulator import Pose

R = load_robot()
SP = load_sim_params()
SEEDS = (1, 2, 3, 4, 5)
THRUST_PHASES = (4, 5, 10)


@functools.lru_cache(maxsize=None)
def trial(surface: str, seed: int, controller: str = "model_based"):
    return run_flip(R, load_surface(surface), SP, controller=controller, seed=seed, t_max=5.0)


def tail_corner_height(log):
    """Ground-truth tail corner height [m]; the sampled contact force chatters, the height does not."""
    p, z = log.array("pitch"), log.array("z")
    return z - R.d * np.sin(p) - R.h * np.cos(p)


def per_trial_max(logs, values, mask):
    """Max of values(log)[mask(log)] for each log."""
    return [values(lg)[mask(lg)].max() for lg in logs]


def in_thrust(lg):
    return np.isin(lg.array("phase"), THRUST_PHASES)


def in_attempt(lg):
    return ~np.isin(lg.array("phase"), (0, 11, 12))


def pitch_error(lg):
    return np.abs(lg.array("pitch") - lg.array("est_pitch"))


def summary(surface, controller="model_based"):
    logs = [trial(surface, s, controller) for s in SEEDS]
    return logs, [lg.success for lg in logs], [lg.thrusts for lg in logs], [lg.max_pitch for lg in logs]


@pytest.mark.parametrize("surface", ["linoleum", "carpet", "asphalt", "packed_dirt", "thin_grass"])
def test_flips_in_one_thrust_and_lands_upright(surface):
    """Paper Sec. V-D and Table IV: 100 % success in a single thrust (thin grass: 90 %). Success as in
    the ROS trial: FLIPPED reported and, 1.5 s later, the robot on its belly (|alpha| > pi - 0.5)."""
    logs, ok, n, maxp = summary(surface)
    assert all(lg.flipped for lg in logs), f"{surface}: FLIPPED {[lg.flipped for lg in logs]}"
    assert all(ok), f"{surface}: upright {ok}, end pitch {np.round([lg.end_pitch for lg in logs], 2)}"
    assert n == [1] * len(SEEDS)


@pytest.mark.xfail(strict=True, reason="measured (10 seeds): the tail corner rises 78-83 mm during the flipping "
                   "thrust, in Thrust II (rear toes alone; the compliant legs' stored energy throws the body); "
                   "a margin that keeps it down (>= 30 N) stalls at ~0.65 rad / ~12 J of the 17 J barrier. "
                   "MaxThrust(tail_force_margin=5, rear_tail_force_margin=45, relax_margin=True) flips "
                   "linoleum 6/6 with 7-10 mm, but carpet and asphalt 0/6")
def test_linoleum_tail_stays_down_during_thrust():
    logs, ok, _, _ = summary("linoleum")
    heights = per_trial_max(logs, tail_corner_height, in_thrust)
    assert all(ok) and max(heights) < 0.005, f"max tail corner height {np.round(np.array(heights) * 1000)} mm"


@pytest.mark.xfail(strict=True, reason="measured (10 seeds): the apex grows from 0.70-0.77 rad to 0.82-0.92 rad "
                   "on the 2nd thrust and then stalls (3-5 thrusts, no flip). The renewed thrusts reach "
                   "15.7-19.6 J, above the 17 J tail-corner barrier, but the stuck rear toes push the body up "
                   "off its tail instead of about it. Each collision leaves ~3 J (pitch 0.15 rad, at rest) "
                   "when the renewed thrust starts, with the vertical front leg passive")
def test_linoleum_scaled_flips_after_three_thrusts():
    _, ok, n, maxp = summary("linoleum_scaled")
    assert all(ok) and n == [3] * len(SEEDS), f"success {ok}, thrusts {n}, max pitch {np.round(maxp, 2)}"


def test_linoleum_scaled_pumps_energy():
    """What the pumping does reach: the first thrust fails and renewed thrusts follow it (a third
    thrust comes only after an apex above the one before)."""
    _, _, n, maxp = summary("linoleum_scaled")
    assert all(k >= 3 for k in n), f"thrusts {n}, max pitch {np.round(maxp, 2)}"


def test_open_loop_never_flips_on_linoleum():
    """Paper Sec. V-F: the first-generation controller, tuned for as much thrust as possible with the
    tail on the ground, never flips RHex 1.5 (max pitch ~0.75 rad)."""
    logs, ok, _, maxp = summary("linoleum", "open_loop")
    assert not any(lg.flipped for lg in logs) and 0.6 < min(maxp) and max(maxp) < 0.9, \
        f"flipped {[lg.flipped for lg in logs]}, max pitch {np.round(maxp, 2)}"
    heights = per_trial_max(logs, tail_corner_height, in_thrust)
    assert max(heights) < 0.005, f"max tail corner height {np.round(np.array(heights) * 1000)} mm"


@pytest.mark.xfail(strict=True, reason="measured: no 3-thrust flip exists yet; through the scaled multi-"
                   "thrust attempts the pitch error peaks at 0.039-0.083 rad (kinematic reset at impact "
                   "with compressed front legs)")
def test_estimator_pitch_error_through_three_thrust_flip():
    logs, ok, n, _ = summary("linoleum_scaled")
    errs = per_trial_max(logs, pitch_error, in_attempt)
    assert all(ok) and n == [3] * len(SEEDS) and max(errs) < 0.05, f"errors {np.round(errs, 3)}"


def test_estimator_pitch_error_single_thrust():
    errs = per_trial_max(summary("linoleum")[0], pitch_error, in_attempt)
    assert max(errs) < 0.05, f"errors {np.round(errs, 3)}"


@pytest.mark.xfail(strict=True, reason="measured on linoleum (10 seeds): the detector switches 74-94 ms before "
                   "the true rear-toe stick. In closed loop the stick is caused by the switch: with the sliding "
                   "model's torques the rear toe sticks only near the apex (0.81-0.82 s, pitch ~0.9 rad, no flip); "
                   "the stuck model's torques stick it 8 ms after the switch (one actuation period + toe "
                   "dynamics). The threshold is low (5 rad/s^2, control/stiction.py) because the switch "
                   "decides the flip: 15 rad/s^2 switched 8-84 ms early with a full battery and missed at 21 V")
def test_stiction_switch_within_30ms_after_true_stick():
    for lg in summary("linoleum")[0]:
        t = lg.array("t")
        first = in_thrust(lg) & (lg.array("thrusts") == 1)
        pc, st = lg.array("pair_contact"), lg.array("pair_stuck")
        true = first & st[:, 0] & ~pc[:, 1] & ~pc[:, 2]
        est = first & lg.array("est_stuck")
        assert true.any() and est.any()
        dt = t[np.argmax(est)] - t[np.argmax(true)]
        assert 0.0 <= dt <= 0.030, f"switch {dt * 1000:.0f} ms after the true stick"


@pytest.mark.parametrize("k", range(4))
def test_a_new_goal_flips_from_legs_left_anywhere_by_a_fall(k):
    """A goal after a fall (limp legs, e.g. after an optimizer restart) starts wherever the legs are.

    Pose I swings each leg with its toe overhead (kinematics.swing_through_air): the shorter
    way round, a toe resting on the far side levered the body nose-down past the abort limit.
    """
    hips = np.random.default_rng(100 + k).uniform(-np.pi, np.pi, 6)
    log = run_flip(R, load_surface("linoleum"), SP, seed=1, t_max=5.0, start_pose=Pose(hip_angles=hips))
    posing = np.isin(log.array("phase"), (2, 3))  # POSE_I, POSE_II
    assert log.array("pitch")[posing].min() > -0.1, hips
    assert log.success and log.thrusts == 1, (hips, log.message)
