"""Measured figures of one flip attempt, from per-sample arrays (a bag's topics or a closed-loop log).

Everything here is ground truth the simulator knows and the robot does not:
the tail corner's height, when the rear toe truly sticks, the energy. The
controller's own view (its phase, its contact model) says when it acted.
Phases are rhex_flip_msgs/FlipState values (control.flip_machine.Phase).
"""
from __future__ import annotations

import math

import numpy as np

from rhex_flip.control.flip_machine import THRUST_PHASES, Phase
from rhex_flip.control.max_thrust import MODEL_CODE
from rhex_flip.model.dynamics import Contact
from rhex_flip.model.params import RobotParams

FLIPPED, IDLE, POSE_II = Phase.FLIPPED, Phase.IDLE, Phase.POSE_II
STUCK_MODEL = MODEL_CODE[Contact.STUCK_REAR]   # HipTorque.contact_model of the stuck-toe model
TAIL_DOWN = 0.010             # [m] a tail corner up no more than this during the thrusts counts as down (the
#   bound the results hold the paper's "the tail remains in contact" to: a tenth of the body height 2h)
STICK_RUN = 3                 # [samples] a true stick must last this long (the sim's stuck flag flickers)
MIN_COVERAGE = 0.9            # share of an attempt's periods the ground truth must cover for figures from it: a
#   starved real-time recorder or client that missed most of a flip would report the pitch after the landing as
#   its maximum, and a tail lift over the samples it happened to keep


def coverage(t, period: float, start: float | None = None, end: float | None = None) -> float | None:
    """Share of the periods of [start, end] (default: the first and the last of the times t [s]) that have a
    sample in t; None without a sample or a span."""
    t = np.asarray(t, dtype=float)
    start = float(t.min()) if start is None and t.size else start
    end = float(t.max()) if end is None and t.size else end
    if start is None or end is None or end < start:
        return None
    inside = np.count_nonzero((t >= start) & (t <= end))
    return min(1.0, inside / (round((end - start) / period) + 1))


def covered(share: float | None) -> bool:
    """Figures from samples of this coverage may be reported (None: nothing measured it, e.g. no attempt)."""
    return share is None or share >= MIN_COVERAGE


def tail_height(robot: RobotParams, pitch, com_z) -> np.ndarray:
    """Height of the tail corner (-d, -h) above the ground [m], per sample."""
    pitch, com_z = np.asarray(pitch, dtype=float), np.asarray(com_z, dtype=float)
    return com_z - robot.d * np.sin(pitch) - robot.h * np.cos(pitch)


def tail_lift_max(robot: RobotParams, phase, pitch, com_z) -> float | None:
    """Largest tail-corner height during the thrust phases [m] (None: no thrust)."""
    thrusting = np.isin(np.asarray(phase), THRUST_PHASES)
    if not thrusting.any():
        return None
    return float(tail_height(robot, pitch, com_z)[thrusting].max())


def max_pitch_until_flip(phase, pitch) -> float | None:
    """The largest true pitch from the attempt's start up to FLIPPED (the whole attempt if never) [rad]."""
    phase, pitch = np.asarray(phase), np.asarray(pitch, dtype=float)
    started = np.flatnonzero(phase != IDLE)
    if started.size == 0:
        return None
    flipped = np.flatnonzero(phase == FLIPPED)
    end = flipped[0] + 1 if flipped.size else len(phase)
    return float(pitch[started[0]:end].max())


def _first_run(mask: np.ndarray, start: int, length: int) -> int | None:
    """Index of the first run of `length` True samples at or after `start`."""
    run = 0
    for i in range(start, len(mask)):
        run = run + 1 if mask[i] else 0
        if run >= length:
            return i - length + 1
    return None


def stick_delay(t, phase, thrusts, middle_contact, rear_stuck, stuck_model) -> float | None:
    """The switch to the stuck-toe model minus the true rear-toe stick, in the first thrust [s].

    After the middle legs leave the ground the rear toes slide forward, then
    stick (paper Sec. V-C). From the middle legs' (true) lift-off on: the true
    stick is the first run of STICK_RUN samples with the rear toe stuck after
    it first slid; the switch, the first sample with the stuck-toe model after
    the controller first used the sliding one. Negative: the switch came early.
    None when either never happened in the first thrust.
    """
    t = np.asarray(t, dtype=float)
    first = np.isin(np.asarray(phase), THRUST_PHASES) & (np.asarray(thrusts) == 1)
    after = np.flatnonzero(first & ~np.asarray(middle_contact, dtype=bool))
    if after.size == 0:
        return None
    lift = int(after[0])
    stuck, model = np.asarray(rear_stuck, dtype=bool), np.asarray(stuck_model, dtype=bool)
    true_slide = np.flatnonzero(first & ~stuck & (np.arange(len(t)) >= lift))
    est_slide = np.flatnonzero(first & ~model & (np.arange(len(t)) >= lift))
    if true_slide.size == 0 or est_slide.size == 0:
        return None
    true = _first_run(first & stuck, int(true_slide[0]), STICK_RUN)
    switch = np.flatnonzero(first & model & (np.arange(len(t)) >= est_slide[0]))
    if true is None or switch.size == 0:
        return None
    return round(float(t[switch[0]] - t[true]), 6)   # to the microsecond: stamps are whole samples apart


def thrust_summaries(phase, thrusts, pitch, energy) -> list[dict]:
    """Per thrust (1, 2, ...): its apex (largest true pitch until the next thrust or the end) [rad] and
    the peak body energy meanwhile [J]."""
    phase, thrusts = np.asarray(phase), np.asarray(thrusts)
    pitch, energy = np.asarray(pitch, dtype=float), np.asarray(energy, dtype=float)
    out = []
    flipped = np.flatnonzero(phase == FLIPPED)
    end = flipped[0] + 1 if flipped.size else len(phase)
    for k in range(1, int(thrusts.max(initial=0)) + 1):
        idx = np.flatnonzero(thrusts[:end] == k)
        if idx.size == 0:
            continue
        sl = slice(idx[0], idx[-1] + 1)
        out.append({"thrust": k, "apex": float(pitch[sl].max()), "peak_energy": float(energy[sl].max())})
    return out


def retried(phase, thrusts) -> bool:
    """Whether the attempt posed again after a thrust: the tail-free retry (FlipConfig.tail_free_retry), the
    one way back to Pose II within an attempt (a new attempt starts with no thrusts)."""
    return bool(np.any((np.asarray(phase) == POSE_II) & (np.asarray(thrusts) >= 1)))


def finite_or_none(x) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def log_figures(robot: RobotParams, log) -> dict:
    """The trial summary's measured figures of a closed-loop run (closed_loop.TrialLog)."""
    a = log.array
    per = thrust_summaries(a("phase"), a("thrusts"), a("pitch"), a("energy"))
    return dict(success=bool(log.success), thrusts=int(log.thrusts), retried=retried(a("phase"), a("thrusts")),
                max_pitch=max_pitch_until_flip(a("phase"), a("pitch")),
                flip_time=finite_or_none(log.flip_time), message=log.message,
                tail_lift_max=tail_lift_max(robot, a("phase"), a("pitch"), a("z")),
                stick_delay=stick_delay(a("t"), a("phase"), a("thrusts"), a("pair_contact")[:, 1],
                                        a("pair_stuck")[:, 0], a("contact_model") == STUCK_MODEL),
                thrust_apex=[p["apex"] for p in per], thrust_peak_energy=[p["peak_energy"] for p in per],
                peak_energy=float(a("energy").max()),
                max_pitch_error=float(np.max(np.abs(a("pitch") - a("est_pitch")))),
                mu_t_estimate=finite_or_none(log.mu_t_estimate), mu_t_sigma=finite_or_none(log.mu_t_sigma))
