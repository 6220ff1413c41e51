"""flip_model_fit BAG...: thrust-phase model accuracy against the toe friction mu_t (paper Sec. V-D, Fig. 8).

For each mu_t of a grid (default 15 values over [0.1, 0.6]; mu_b and the rest
of the surface from --surface, linoleum's mu_b is the paper's 0.4), for each
bag and each thrust phase (runs of FlipState THRUST_I, THRUST_II, FALLBACK),
the model's pitch acceleration (eq. 13) is evaluated at every *logged* state
-- estimated pitch and pitch rate (rhex/attitude), hip angles (joint_states)
turned into toe angles, the detector's contacts and stuck-rear-toe flag
(rhex/toe_contact) -- with the *logged* pair torques (rhex/hip_torque), and
integrated from the phase's measured initial pitch rate. That integral is
compared with the measured pitch rate; it is not a free simulation of the
model (paper footnote 4). The RMS error per mu_t, mean and standard deviation
across the bags (the paper's repeated runs), is printed and written as CSV and
a Fig. 8-like PNG next to the first bag (or --out), with the best mu_t.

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

Options beyond the paper: --phases (e.g. THRUST_I only), --torque measured
(joint_states effort instead of the command), --rotor-inertia (the reflected
rotor inertia times the hip acceleration taken off the torque: the model's
legs are massless and it has no rotors), --join (THRUST_I + THRUST_II as one run).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rhex_flip_msgs.msg import FlipState
from rosbags.highlevel import AnyReader

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import ParameterError, RobotParams, SurfaceParams, load_robot, load_surface
from rhex_flip.trial.bag_io import hip_order, suite_typestore, topic_for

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


def _read(bag: Path, namespace: str | None) -> dict[str, dict[str, list]]:
    """Header stamps [ns] and the wanted fields of each _TOPICS topic present in the bag."""
    out: dict[str, dict[str, list]] = {}
    with AnyReader([bag], default_typestore=suite_typestore()) as reader:
        topics = {topic_for(k, list(reader.topics), namespace): k for k in _TOPICS}
        topics.pop(None, None)
        conns = [c for c in reader.connections if c.topic in topics]
        for key in topics.values():
            out[key] = {"stamp": [], "a": [], "b": [], "c": [], "d": []}
        for conn, _, raw in reader.messages(connections=conns):
            key = topics[conn.topic]
            m = reader.deserialize(raw, conn.msgtype)
            o = out[key]
            if key == "joint_states" and len(m.position) != 6:
                continue  # not a six-hip sample
            o["stamp"].append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            if key == "rhex/attitude":
                o["a"].append(m.pitch)
                o["b"].append(m.pitch_rate)
            elif key == "rhex/hip_torque":
                o["a"].append(np.asarray(m.pair_torque, dtype=float))
                o["b"].append(m.predicted_pitch_acceleration)
                o["c"].append(bool(m.fallback))
            elif key == "rhex/toe_contact":
                o["a"].append(np.asarray(m.in_contact, dtype=bool))
                o["b"].append(bool(m.rear_toe_stuck))
            elif key == "rhex/flip_state":
                o["a"].append(int(m.phase))
            else:  # joint_states
                if not o["d"]:
                    o["d"].append(hip_order(m.name))
                o["a"].append(np.asarray(m.position, dtype=float)[o["d"][0]])
                o["b"].append(np.asarray(m.velocity, dtype=float)[o["d"][0]] if len(m.velocity) == 6
                              else np.full(6, np.nan))
                o["c"].append(np.asarray(m.effort, dtype=float)[o["d"][0]] if len(m.effort) == 6
                              else np.full(6, np.nan))
    return out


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
    raw = _read(bag, namespace)
    missing = [k for k in _TOPICS if not raw.get(k, {}).get("stamp")]
    if missing:
        raise FitError(f"{bag}: no messages on {', '.join(missing)}")
    att = raw["rhex/attitude"]
    ns = np.asarray(att["stamp"], dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    ns = ns[order]
    tol = int(round(stamp_tolerance * 1e9))
    n = len(ns)

    def pick(key, field, fill, dtype=float, width=None):
        idx = _match(ns, raw[key]["stamp"], tol)
        values = raw[key][field]
        shape = (n,) if width is None else (n, width)
        out = np.full(shape, fill, dtype=dtype)
        good = idx >= 0
        if good.any():
            out[good] = np.asarray(values, dtype=dtype)[idx[good]]
        return out

    tq = raw["rhex/hip_torque"]
    return Samples(
        bag=bag,
        t=(ns - ns[0]) * 1e-9,
        pitch=np.asarray(att["a"], dtype=float)[order],
        pitch_rate=np.asarray(att["b"], dtype=float)[order],
        hip_angle=pick("joint_states", "a", np.nan, float, 6),
        hip_speed=pick("joint_states", "b", np.nan, float, 6),
        hip_effort=pick("joint_states", "c", np.nan, float, 6),
        pair_torque=pick("rhex/hip_torque", "a", np.nan, float, 3),
        in_contact=pick("rhex/toe_contact", "a", False, bool, 3),
        stuck=pick("rhex/toe_contact", "b", False, bool),
        phase=pick("rhex/flip_state", "a", -1, int),
        logged_alpha_dd=pick("rhex/hip_torque", "b", np.nan, float) if tq["b"] else np.full(n, np.nan),
        fallback=pick("rhex/hip_torque", "c", False, bool),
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


# -- output ---------------------------------------------------------------------------------------
def table(result: FitResult) -> str:
    best = result.best
    lines = [f"{'mu_t':>6s}  {'RMS mean':>9s}  {'std':>7s}  {'pooled':>7s}  {'per phase':>15s}  "
             f"{'samples':>7s}  {'skipped':>7s}"]
    for f in result.fits:
        mark = "  <- best" if f is best else ""
        lines.append(f"{f.mu_t:6.3f}  {f.mean:9.4f}  {f.std:7.4f}  {f.pooled:7.4f}  "
                     f"{f.phase_mean:7.4f}+-{f.phase_std:6.4f}  {f.samples:7d}  {f.skipped:7d}{mark}")
    return "\n".join(lines)


def write_csv(result: FitResult, out_dir: Path) -> tuple[Path, Path]:
    summary, runs = out_dir / "model_fit.csv", out_dir / "model_fit_runs.csv"
    with summary.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mu_t", "mu_b", "rms_mean", "rms_std", "rms_pooled", "phase_rms_mean", "phase_rms_std",
                    "bags", "phases", "samples", "skipped"])
        for m in result.fits:
            w.writerow([f"{m.mu_t:.6g}", result.surface.mu_b, f"{m.mean:.6f}", f"{m.std:.6f}", f"{m.pooled:.6f}",
                        f"{m.phase_mean:.6f}", f"{m.phase_std:.6f}", len(m.bag_rms), len(m.runs), m.samples,
                        m.skipped])
    with runs.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mu_t", "bag", "phase", "start", "duration", "samples", "skipped", "rms", "peak_rate"])
        for m in result.fits:
            for r in m.runs:
                w.writerow([f"{m.mu_t:.6g}", r.bag, THRUST_PHASES[r.phase], f"{r.start:.4f}", f"{r.duration:.4f}",
                            r.samples, r.skipped, f"{r.rms:.6f}", f"{r.peak_rate:.4f}"])
    return summary, runs


def plot(result: FitResult, path: Path) -> Path:
    import matplotlib.pyplot as plt  # report (imported above) chose the Agg backend

    best = result.best
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 7.5))
    mu = [f.mu_t for f in result.fits]
    ax.errorbar(mu, [f.mean for f in result.fits], yerr=[f.std for f in result.fits], fmt="o-", capsize=3,
                label=f"mean +- std over {len(result.bags)} bag(s)")
    ax.axvline(best.mu_t, color="gray", ls="--", lw=1, label=f"best mu_t = {best.mu_t:.3f}")
    ax.set_xlabel("toe friction coefficient mu_t")
    ax.set_ylabel("RMS pitch-rate error [rad/s]")
    ax.set_title(f"Thrust-phase model accuracy (mu_b = {result.surface.mu_b:g}), like the paper's Fig. 8")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    for i, r in enumerate(best.runs):
        color = f"C{i % 10}"
        ax2.plot(r.t, r.measured, "-", color=color, lw=1.2, label="measured" if i == 0 else None)
        ax2.plot(r.t, r.predicted, "--", color=color, lw=1.2, label="model integral" if i == 0 else None)
    ax2.set_xlabel("time since the bag's first sample [s]")
    ax2.set_ylabel("pitch rate [rad/s]")
    ax2.set_title(f"Thrust phases at mu_t = {best.mu_t:.3f} (like Fig. 9)", fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def parse_args(argv):
    p = argparse.ArgumentParser(prog="flip_model_fit", description=__doc__.split("\n")[0])
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 folders of flip trials (sim or robot)")
    p.add_argument("--surface", default="linoleum",
                   help="surface name or file for mu_b and the rest (default linoleum: mu_b 0.4)")
    p.add_argument("--mu-b", type=float, help="body friction mu_b (default: the surface's)")
    p.add_argument("--mu-min", type=float, default=MU_RANGE[0])
    p.add_argument("--mu-max", type=float, default=MU_RANGE[1])
    p.add_argument("--steps", type=int, default=MU_STEPS, help="number of mu_t values (default 15)")
    p.add_argument("--phases", default="THRUST_I,THRUST_II,FALLBACK",
                   help="thrust phases to compare, comma separated (default THRUST_I,THRUST_II,FALLBACK)")
    p.add_argument("--torque", choices=TORQUES, default="commanded",
                   help="commanded: rhex/hip_torque, the paper's (default); measured: the hip effort "
                        "(joint_states) at each control interval's end")
    p.add_argument("--delay", type=int, default=ACTUATION_DELAY,
                   help="control periods from a sample to the interval its command acts on (default 1)")
    p.add_argument("--rotor-inertia", action="store_true",
                   help="subtract the reflected rotor inertia times the measured hip acceleration from the torque")
    p.add_argument("--join", action="store_true",
                   help="integrate contiguous thrust phases (THRUST_I + THRUST_II) as one run")
    p.add_argument("--namespace", help="robot namespace, when a bag holds several robots")
    p.add_argument("--stamp-tolerance", type=float, default=STAMP_TOLERANCE,
                   help="[s] oldest torque/joint/contact sample matched to an attitude sample (default 0.02)")
    p.add_argument("--out", help="folder for model_fit.csv, model_fit_runs.csv, model_fit.png "
                                 "(default: the first bag's folder)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.steps < 1 or not 0 < args.mu_min <= args.mu_max:
        print("flip_model_fit: need 0 < --mu-min <= --mu-max and --steps >= 1", file=sys.stderr)
        return 2
    names = {v: k for k, v in THRUST_PHASES.items()}
    phases = [x.strip().upper() for x in args.phases.split(",") if x.strip()]
    if not phases or any(x not in names for x in phases):
        print(f"flip_model_fit: --phases takes {', '.join(names)}", file=sys.stderr)
        return 2
    try:
        robot = load_robot()
        surface = load_surface(args.surface)
        if args.mu_b is not None:
            surface = SurfaceParams.from_dict({**dataclasses.asdict(surface), "mu_b": args.mu_b})
        samples = []
        for bag in args.bags:
            if not Path(bag).is_dir():
                raise FitError(f"{bag} is not a bag folder")
            samples.append(load_samples(bag, args.namespace, args.stamp_tolerance))
        result = fit(samples, robot, surface, mu_grid(args.mu_min, args.mu_max, args.steps), args.join,
                     tuple(names[x] for x in phases), args.torque, args.delay, args.rotor_inertia)
    except (FitError, ParameterError) as exc:
        print(f"flip_model_fit: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(args.bags[0])
    out.mkdir(parents=True, exist_ok=True)
    summary, runs = write_csv(result, out)
    png = plot(result, out / "model_fit.png")
    best = result.best
    n_runs = len(best.runs)
    peak = max(r.peak_rate for r in best.runs)
    print(f"flip_model_fit: {len(samples)} bag(s), {n_runs} phase run(s) of {', '.join(phases)}, "
          f"mu_b = {surface.mu_b:g}, mu_t over [{args.mu_min:g}, {args.mu_max:g}] in {args.steps}, "
          f"{args.torque} torque{' less rotor inertia' if args.rotor_inertia else ''}")
    print(table(result))
    print(f"best mu_t = {best.mu_t:.3f} (parabola through its neighbours: {result.refined_mu_t():.3f}); "
          f"RMS pitch-rate error {best.mean:.3f} +- {best.std:.3f} rad/s "
          f"({100 * best.mean / peak:.1f} % of the peak measured pitch rate {peak:.2f} rad/s); "
          f"{best.skipped} of {best.samples} states skipped (model not ok)")
    print(f"wrote {summary}, {runs}, {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
