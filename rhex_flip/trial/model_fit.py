"""The thrust-phase model check behind flip_model_fit (its command line and report: trial.model_fit_report).

For each bag and each thrust phase (runs of FlipState THRUST_I, THRUST_II,
FALLBACK), the model's pitch acceleration (eq. 13) is evaluated at every
*logged* state -- estimated pitch and pitch rate (rhex/attitude), hip angles
(joint_states) turned into toe angles, the detector's contacts and
stuck-rear-toe flag (rhex/toe_contact) -- with the *logged* pair torques
(rhex/hip_torque), and integrated from the phase's measured initial pitch
rate. That integral is compared with the measured pitch rate (not a free
simulation of the model: paper footnote 4), by its RMS error over a grid of
toe friction mu_t.

Every message of the suite carries the stamp of the sensor sample it answers,
so states, torques and contacts are joined on header stamps (the latest at or
before a sample, within --stamp-tolerance, on bags that do not share stamps
exactly). The duty computed from sample k acts from about t_k+1 (robot; the
sim's duty latch likewise), so interval [t_k, t_k+1] carries the command of
sample k - delay (--delay, default 1), and the prediction is the left-point
(zero-order-hold) integral
    rate_pred(t_k+1) = rate_pred(t_k) + alpha_dd(state_k, tau on [t_k, t_k+1]) (t_k+1 - t_k),
each phase run extended to the first sample after it.
States where the model is not ok (singular A, eq. 12 jamming, inconsistent
contact, inputs out of range), where the optimizer logged that its own model
had no consistent torque (HipTorque.fallback) or where a torque is missing are
skipped: the last prediction of alpha_dd is held, and they are counted.
Ground truth is not read: this works on robot bags.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rhex_flip_msgs.msg import FlipState

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.spec import ParameterError
from rhex_flip.trial.bag_io import hip_order, load_trial

# FlipState phases whose torques come from a thrust policy.
THRUST_PHASES = {FlipState.THRUST_I: "THRUST_I", FlipState.THRUST_II: "THRUST_II", FlipState.FALLBACK: "FALLBACK"}
MU_RANGE = (0.1, 0.6)
MU_STEPS = 15
STAMP_TOLERANCE = 0.02  # [s] how far back a torque/joint/contact sample may be from its attitude sample
_TOPICS = ("rhex/attitude", "rhex/hip_torque", "rhex/toe_contact", "rhex/flip_state", "joint_states")


class FitError(RuntimeError):
    """A bag cannot be used for the fit (a topic is missing, or no thrust phase)."""


@dataclass
class Samples:
    """One bag's control samples, on the attitude estimator's stamps t [s since the first]."""

    bag: Path
    t: np.ndarray            # (n,)
    pitch: np.ndarray        # (n,) alpha [rad]
    pitch_rate: np.ndarray   # (n,) alpha_dot [rad/s], the measurement the prediction is compared with
    hip_angle: np.ndarray    # (n, 6) phi in bag_io.HIPS order [rad]
    hip_speed: np.ndarray    # (n, 6) phi_dot [rad/s] (encoders: mean over the sample period before t)
    hip_effort: np.ndarray   # (n, 6) measured hip torque on the leg [N m] (nan where not logged)
    pair_torque: np.ndarray  # (n, 3) [N m], nan where no command matched
    in_contact: np.ndarray   # (n, 3) bool
    stuck: np.ndarray        # (n,) bool: rear toe stuck
    phase: np.ndarray        # (n,) FlipState phase of the command at this sample (-1: none)
    logged_alpha_dd: np.ndarray  # (n,) the optimizer's predicted_pitch_acceleration (its own mu_t)
    fallback: np.ndarray     # (n,) bool: the optimizer sent a safe command, not the LP's


def _six_hips(joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The joint_states samples of all six hips: header stamps, and position, velocity and effort in HIPS
    order (nan where a sample has no velocity or effort)."""
    rows = np.asarray([i for i, p in enumerate(joints["position"]) if len(p) == 6], dtype=int)
    order = hip_order(joints["name"][rows[0]]) if len(rows) else list(range(6))

    def hips(field):
        values = [np.asarray(joints[field][i], dtype=float) for i in rows]
        return np.array([v[order] if len(v) == 6 else np.full(6, np.nan) for v in values]).reshape(len(rows), 6)
    return {"stamp": joints["stamp"][rows], "position": hips("position"), "velocity": hips("velocity"),
            "effort": hips("effort")}


def _topic_series(bag: Path, namespace: str | None) -> dict[str, dict[str, np.ndarray]]:
    """The _TOPICS series of a bag (bag_io.load_trial); joint_states: six-hip samples only."""
    series = load_trial(bag, namespace, keys=_TOPICS).series
    if "joint_states" in series:
        series["joint_states"] = _six_hips(series["joint_states"])
    return series


def _match(sample_ns: np.ndarray, stamps_ns, tolerance_ns: int) -> np.ndarray:
    """Index of the latest stamp at or before each sample, within tolerance; -1 where none."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if stamps.size == 0:
        return np.full(sample_ns.shape, -1)
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    pos = np.searchsorted(s, sample_ns, side="right") - 1
    ok = (pos >= 0) & (sample_ns - s[np.clip(pos, 0, None)] <= tolerance_ns)
    return np.where(ok, order[np.clip(pos, 0, None)], -1)


def load_samples(bag: str | Path, namespace: str | None = None,
                 stamp_tolerance: float = STAMP_TOLERANCE) -> Samples:
    """A bag's attitude samples joined with the torque, contacts, phase and hip angles of the same stamp."""
    bag = Path(bag)
    series = _topic_series(bag, namespace)
    missing = [k for k in _TOPICS if not len(series.get(k, {}).get("stamp", ()))]
    if missing:
        raise FitError(f"{bag}: no messages on {', '.join(missing)}")
    att = series["rhex/attitude"]
    ns = np.asarray(att["stamp"], dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    ns = ns[order]
    tol = int(round(stamp_tolerance * 1e9))
    n = len(ns)

    def pick(key, field, fill, dtype=float, width=None):
        """Each attitude sample's value of key's field (fill where none matched or the field is not logged)."""
        shape = (n,) if width is None else (n, width)
        out = np.full(shape, fill, dtype=dtype)
        if field not in series[key]:
            return out
        idx = _match(ns, series[key]["stamp"], tol)
        good = idx >= 0
        if good.any():
            out[good] = np.asarray(series[key][field], dtype=dtype)[idx[good]]
        return out

    return Samples(
        bag=bag,
        t=(ns - ns[0]) * 1e-9,
        pitch=np.asarray(att["pitch"], dtype=float)[order],
        pitch_rate=np.asarray(att["pitch_rate"], dtype=float)[order],
        hip_angle=pick("joint_states", "position", np.nan, float, 6),
        hip_speed=pick("joint_states", "velocity", np.nan, float, 6),
        hip_effort=pick("joint_states", "effort", np.nan, float, 6),
        pair_torque=pick("rhex/hip_torque", "pair_torque", np.nan, float, 3),
        in_contact=pick("rhex/toe_contact", "in_contact", False, bool, 3),
        stuck=pick("rhex/toe_contact", "rear_toe_stuck", False, bool),
        phase=pick("rhex/flip_state", "phase", -1, int),
        logged_alpha_dd=pick("rhex/hip_torque", "predicted_pitch_acceleration", np.nan, float),
        fallback=pick("rhex/hip_torque", "fallback", False, bool),
    )


def thrust_runs(s: Samples, join: bool = False) -> list[tuple[int, int, int]]:
    """(first, end, phase): sample index ranges [first, end) of each run of one thrust phase.

    join: contiguous thrust phases (THRUST_I then THRUST_II) form one run (phase of its first).
    """
    thrust = np.isin(s.phase, list(THRUST_PHASES))
    key = np.where(thrust, 1 if join else s.phase, -1)
    runs = []
    i, n = 0, len(key)
    while i < n:
        j = i
        while j < n and key[j] == key[i]:
            j += 1
        if thrust[i]:
            runs.append((i, j, int(s.phase[i])))
        i = j
    return runs


TORQUES = ("commanded", "measured")
ACTUATION_DELAY = 1  # [control periods] from a sample to the interval its command acts on


def interval_torques(robot: RobotParams, s: Samples, source: str = "commanded", delay: int = ACTUATION_DELAY,
                     rotor_inertia: bool = False) -> np.ndarray:
    """(n, 3) pair torque on the legs over each control interval [t_k, t_k+1] (nan where unknown).

    commanded: rhex/hip_torque pair_torque of the sample `delay` periods
        earlier (the duty computed from sample k acts from about t_k+1: on the
        robot, and in rhex_sim's duty latch).
    measured: the hip effort measured at t_k+1 (joint_states), the torque the
        motors delivered at the end of the interval under its duty.
    rotor_inertia: subtract the hip motors' reflected rotor inertia
        (robot.rotor_inertia / m_g^2 per motor) times the measured hip
        acceleration: the torque that spins the rotors does not reach the
        massless legs of the model.
    """
    if source not in TORQUES:
        raise ValueError(f"torque source {source!r} must be one of {', '.join(TORQUES)}")
    if delay < 0:
        raise ValueError(f"actuation delay {delay} must be >= 0 control periods")
    n = len(s.t)
    tau = np.full((n, 3), np.nan)
    if source == "commanded":
        if delay < n:
            tau[delay:] = s.pair_torque[:n - delay]
    else:
        effort = s.hip_effort.reshape(n, 3, 2).sum(axis=2)
        if not np.isfinite(effort).any():
            raise FitError(f"{s.bag}: joint_states carries no effort for --torque measured")
        tau[:-1] = effort[1:]
    if rotor_inertia:
        speed = s.hip_speed.reshape(n, 3, 2).mean(axis=2)
        acc = np.full((n, 3), np.nan)
        # Encoder speed k is the mean over [t_k-1, t_k]: (v_k+2 - v_k) / (t_k+2 - t_k) is centred on interval k.
        if n > 2:
            acc[:-2] = (speed[2:] - speed[:-2]) / (s.t[2:] - s.t[:-2])[:, None]
        if n > 1:
            acc[-2] = (speed[-1] - speed[-2]) / (s.t[-1] - s.t[-2])
        tau = tau - robot.motors_per_pair * robot.rotor_inertia / robot.m_g ** 2 * acc
    return tau


def model_alpha_dd(robot: RobotParams, surface: SurfaceParams, s: Samples, k: int,
                   tau: np.ndarray | None = None) -> float | None:
    """The model's alpha_dd (eq. 13) at sample k's logged state with pair torque tau (default: logged).

    None where it is not ok: missing inputs, inputs out of the model's range,
    a singular, jamming or inconsistent model (ModelStatus), or a sample where
    the optimizer itself found its model unusable (HipTorque.fallback: no
    consistent torque, e.g. the stuck rear leg's chain locking near vertical).
    """
    tau = s.pair_torque[k] if tau is None else tau
    phi = s.hip_angle[k]
    if s.fallback[k] or not (np.all(np.isfinite(tau)) and np.all(np.isfinite(phi)) and math.isfinite(s.pitch[k])
                             and math.isfinite(s.pitch_rate[k])):
        return None
    contact = s.in_contact[k]
    mode = dyn.Contact.STUCK_REAR if (s.stuck[k] and contact[0]) else dyn.Contact.SLIDING
    pair_phi = kin.pair_angles(phi)
    try:
        gamma = kin.toe_angles(s.pitch[k], pair_phi)
        model = dyn.build(robot, surface, mode, s.pitch[k], s.pitch_rate[k], gamma, np.asarray(contact, dtype=bool))
    except ParameterError:
        return None
    if not model.ok:
        return None
    a = float(model.v(tau)[dyn.V_NAMES[mode].index("alpha_dd")])
    return a if math.isfinite(a) else None


@dataclass
class RunFit:
    """One phase run of one bag at one mu_t."""

    bag: str
    phase: int
    start: float      # [s] since the bag's first attitude sample
    duration: float   # [s]
    samples: int      # compared samples (including the initial one)
    skipped: int      # states where the model was not ok (alpha_dd held)
    rms: float        # [rad/s] RMS of predicted - measured pitch rate
    peak_rate: float  # [rad/s] largest measured |pitch rate| in the run
    t: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    predicted: np.ndarray = field(repr=False)


def predict_run(robot: RobotParams, surface: SurfaceParams, s: Samples, first: int, end: int, phase: int,
                tau: np.ndarray | None = None) -> RunFit:
    """Integrate the model's alpha_dd over samples [first, end) from the measured rate at first.

    tau: (n, 3) interval torques; default interval_torques(robot, s), the logged commands one period late.
    The prediction also covers sample `end` (if logged): the last interval's torque acts until then.
    """
    tau = interval_torques(robot, s) if tau is None else tau
    last = min(end, len(s.t) - 1)
    idx = np.arange(first, last + 1)
    pred = np.empty(len(idx))
    pred[0] = s.pitch_rate[first]
    held, skipped = 0.0, 0
    for j, k in enumerate(idx[:-1]):
        a = model_alpha_dd(robot, surface, s, k, tau[k])
        if a is None:
            skipped += 1
        else:
            held = a
        pred[j + 1] = pred[j] + held * (s.t[k + 1] - s.t[k])
    meas = s.pitch_rate[idx]
    rms = float(np.sqrt(np.mean((pred - meas) ** 2)))
    return RunFit(str(s.bag), phase, float(s.t[first]), float(s.t[last] - s.t[first]), len(idx), skipped, rms,
                  float(np.max(np.abs(meas))), s.t[idx], meas, pred)


@dataclass
class MuFit:
    """All runs at one mu_t, and their error statistics."""

    mu_t: float
    runs: list[RunFit]
    bag_rms: dict[str, float]  # per bag: RMS over all its compared samples

    @property
    def mean(self) -> float:
        return float(np.mean(list(self.bag_rms.values())))

    @property
    def std(self) -> float:
        return float(np.std(list(self.bag_rms.values())))

    @property
    def phase_mean(self) -> float:
        return float(np.mean([r.rms for r in self.runs]))

    @property
    def phase_std(self) -> float:
        return float(np.std([r.rms for r in self.runs]))

    @property
    def pooled(self) -> float:
        n = sum(r.samples for r in self.runs)
        return float(math.sqrt(sum(r.rms ** 2 * r.samples for r in self.runs) / n))

    @property
    def samples(self) -> int:
        return sum(r.samples for r in self.runs)

    @property
    def skipped(self) -> int:
        return sum(r.skipped for r in self.runs)


@dataclass
class FitResult:
    surface: SurfaceParams
    fits: list[MuFit]
    bags: list[str]

    @property
    def best(self) -> MuFit:
        return min(self.fits, key=lambda f: f.mean)

    def refined_mu_t(self) -> float:
        """Vertex of the parabola through the best grid point and its neighbours (the grid point at an edge)."""
        i = self.fits.index(self.best)
        if i == 0 or i == len(self.fits) - 1:
            return self.best.mu_t
        x = np.array([self.fits[j].mu_t for j in (i - 1, i, i + 1)])
        y = np.array([self.fits[j].mean for j in (i - 1, i, i + 1)])
        a, b, _ = np.polyfit(x, y, 2)
        return float(-b / (2 * a)) if a > 0 else self.best.mu_t


def mu_grid(lo: float = MU_RANGE[0], hi: float = MU_RANGE[1], steps: int = MU_STEPS) -> np.ndarray:
    return np.linspace(lo, hi, steps)


def fit(samples: list[Samples], robot: RobotParams, surface: SurfaceParams, grid=None, join: bool = False,
        phases=tuple(THRUST_PHASES), torque: str = "commanded", delay: int = ACTUATION_DELAY,
        rotor_inertia: bool = False) -> FitResult:
    """Run the model prediction of every thrust phase (of `phases`) of every bag at each mu_t of grid."""
    grid = mu_grid() if grid is None else np.asarray(grid, dtype=float)
    runs = {id(s): [r for r in thrust_runs(s, join) if r[2] in phases] for s in samples}
    taus = {id(s): interval_torques(robot, s, torque, delay, rotor_inertia) for s in samples}
    empty = [str(s.bag) for s in samples if not runs[id(s)]]
    if empty:
        names = ", ".join(THRUST_PHASES[p] for p in phases)
        raise FitError(f"no thrust phase ({names}) in {', '.join(empty)}")
    fits = []
    for mu in grid:
        surf = dataclasses.replace(surface, mu_t=float(mu))
        out, bag_rms = [], {}
        for s in samples:
            these = [predict_run(robot, surf, s, a, b, p, taus[id(s)]) for a, b, p in runs[id(s)]]
            out += these
            n = sum(r.samples for r in these)
            bag_rms[str(s.bag)] = math.sqrt(sum(r.rms ** 2 * r.samples for r in these) / n)
        fits.append(MuFit(float(mu), out, bag_rms))
    return FitResult(surface, fits, [str(s.bag) for s in samples])
