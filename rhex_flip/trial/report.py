"""flip_report BAG: figures and summary.json of one flip trial, read from its bag.

PNGs in the bag's folder, like the paper's Figs. 9-13:
  pitch.png       pitch alpha and pitch rate: the estimate, and ground truth in simulation
  hip_torque.png  leg-pair torques commanded by the optimizer, the motor limits of
                  eq. (14) at the measured hip speeds, and the measured joint efforts
  duty.png        PWM duty per motor
  tail_force.png  tail normal force F_zc: ground truth in simulation, and the model's prediction
Thrust phases (FlipState THRUST_I, THRUST_II, FALLBACK) are shaded in every figure;
time runs from the flip's start (the first FlipState phase after IDLE).
With --animation also animation.gif (and .mp4 where ffmpeg is installed), the
flip in the sagittal plane as the robot measured it (trial/animation.py); with
--render mujoco also render_mujoco.gif, the ground truth replayed in 3D (trial/render3d.py).

summary.json: success (FLIPPED reached), thrusts, max pitch, flip time, whether
the tail lifted during a thrust (ground truth only, else null), the phases,
and every topic's message count and rate. The ground-truth figures need the
bag to hold the truth of most of the attempt's periods (metrics.MIN_COVERAGE;
a starved real-time recorder keeps fewer): otherwise they are null and
summary["notes"] says why. A bag whose recorder was killed is
first rebuilt beside it, in BAG_recovered (bag_io.recover_bag).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the backend
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from rhex_flip_msgs.msg import FlipState  # noqa: E402

from rhex_flip.model.motor import pair_torque_limits  # noqa: E402
from rhex_flip.model.params import ParameterError, RobotParams, load_robot  # noqa: E402
from rhex_flip.sim.sim_params import load_sim_params  # noqa: E402
from rhex_flip.trial import animation, metrics, render3d  # noqa: E402
from rhex_flip.trial.bag_io import HIPS, PAIRS, Trial, hip_order, is_cut_short, load_trial, recover_bag  # noqa: E402
from rhex_flip.trial.phases import PHASE_NAMES, THRUST_COLORS, flip_start, phase_runs, shade_thrusts  # noqa: E402

FIGURES = ("pitch.png", "hip_torque.png", "duty.png", "tail_force.png")


def tail_lift_max(trial: Trial, runs, robot: RobotParams) -> float | None:
    """The tail corner's largest height during the thrust phases [m] (ground truth; None without it)."""
    truth = trial.get("rhex/ground_truth")
    if truth is None or "position" not in truth or not runs:
        return None
    t = truth["t"]
    phase = np.zeros(len(t), dtype=int)
    for start, end, p in runs:
        phase[(t >= start) & (t < end)] = p
    return metrics.tail_lift_max(robot, phase, truth["pitch"], np.asarray(truth["position"])[:, 2])


def _max(series, field, until: float | None = None) -> float | None:
    """Largest value of a field, over messages logged up to `until` [s] (None: all)."""
    if series is None:
        return None
    values = series[field] if until is None else series[field][series["t"] <= until]
    return None if values.size == 0 or np.all(np.isnan(values)) else float(np.nanmax(values))


def truth_coverage(trial: Trial, runs, period: float) -> float | None:
    """Share of the attempt's periods (its first phase after IDLE to FLIPPED or ABORTED, else to its last
    phase) whose ground truth the bag holds; None without an attempt or ground truth."""
    truth, t0 = trial.get("rhex/ground_truth"), flip_start(runs)
    if truth is None or t0 is None:
        return None
    done = [s for s, _, p in runs if s >= t0 and p in (FlipState.FLIPPED, FlipState.ABORTED)]
    end = done[0] if done else runs[-1][1]
    return metrics.coverage(truth["t"], period, t0, end)


def summarize(trial: Trial, robot: RobotParams | None = None, period: float | None = None) -> dict:
    """The trial's outcome and its topics' counts and rates (times in s from the flip's start).

    max_pitch is taken up to FLIPPED (the whole attempt when it never came), as
    flip_trial reports it: the roll onto the belly afterwards is the landing.
    robot: the constants for the tail corner's geometry (default config/robot.yaml);
    period: the control period [s] the ground truth's coverage counts in (default config/sim.yaml's).
    """
    robot = robot or load_robot()
    period = period or load_sim_params().control_period
    runs = phase_runs(trial)
    flip = trial.get("rhex/flip_state")
    t0 = flip_start(runs)
    origin = 0.0 if t0 is None else t0
    flipped = [s for s, _, p in runs if p == FlipState.FLIPPED]
    until = flipped[0] if flipped else None
    max_pitch = _max(trial.get("rhex/attitude"), "pitch", until)
    if max_pitch is None:
        max_pitch = _max(flip, "max_pitch", until)
    share = truth_coverage(trial, runs, period)
    truth_figures = metrics.covered(share)
    notes = [] if truth_figures else [
        f"the bag holds the ground truth of {100 * share:.0f} % of the attempt's {period * 1e3:g} ms periods "
        f"(at least {100 * metrics.MIN_COVERAGE:.0f} % needed): no figures from it"]
    return {
        "bag": str(trial.path),
        "success": None if flip is None else bool(flipped),
        "thrusts": None if flip is None else int(np.max(flip["thrust_count"])),
        "max_pitch": max_pitch,
        "max_pitch_ground_truth": _max(trial.get("rhex/ground_truth"), "pitch", until) if truth_figures else None,
        "flip_time": flipped[0] - t0 if flipped and t0 is not None else None,
        "tail_lift_max": tail_lift_max(trial, runs, robot) if truth_figures else None,
        "truth_coverage": share,
        "notes": notes,
        "final_phase": PHASE_NAMES.get(runs[-1][2]) if runs else None,
        "controller": str(flip["controller"][-1]) if flip is not None else None,
        "flip_start_in_bag": t0,
        "duration": trial.duration,
        "phases": [{"phase": PHASE_NAMES.get(p, str(p)), "start": s - origin, "end": e - origin}
                   for s, e, p in runs],
        "topics": {name: {"type": st.msgtype, "count": st.count, "rate_hz": round(st.rate, 2)}
                   for name, st in sorted(trial.topics.items())},
    }


def pair_limits(trial: Trial, robot: RobotParams):
    """(t, lower, upper, label): eq. (14) pair-torque limits at the joint_states hip speeds, or None.

    Voltage: the battery topic, else the robot's nominal voltage (said in the label).
    Surface torque scaling, if the optimizer applies one, is not included.
    """
    joints = trial.get("joint_states")
    if joints is None or joints["velocity"].ndim != 2 or joints["velocity"].shape[1] != 6:
        return None
    order = hip_order(joints["name"][0])
    speed = joints["velocity"][:, order].reshape(-1, 3, 2).mean(axis=2)
    battery = trial.get("battery")
    if battery is not None:
        v_s, label = np.interp(joints["t"], battery["t"], battery["voltage"])[:, None], "limits, eq. (14)"
    else:
        v_s, label = robot.v_nominal, f"limits, eq. (14) at {robot.v_nominal:g} V"
    lower, upper = pair_torque_limits(robot, speed, v_s)
    return joints["t"], lower, upper, label


def _figure(rows: int, title: str, runs, origin: float):
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8.5, 1.2 + 2.3 * rows), squeeze=False)
    axes = axes[:, 0]
    for ax in axes:
        shade_thrusts(ax, runs, origin)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time since flip start [s]")
    fig.suptitle(title)
    return fig, axes


def _finish(fig, axes, runs, path: Path):
    shown = {p for _, _, p in runs}
    patches = [Patch(color=c, alpha=0.3, label=PHASE_NAMES[p]) for p, c in THRUST_COLORS.items() if p in shown]
    for i, ax in enumerate(axes):
        handles = ax.get_legend_handles_labels()[0]
        if not handles:
            ax.text(0.5, 0.5, "no data in this bag", transform=ax.transAxes, ha="center", va="center", color="gray")
        handles += patches if i == 0 else []
        if handles:
            ax.legend(handles=handles, fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pitch(trial: Trial, runs, origin: float, path: Path):
    fig, (ax_p, ax_r) = _figure(2, "Pitch and pitch rate (paper's alpha, nose-up positive)", runs, origin)
    for key, label, style in (("rhex/attitude", "estimate (rhex/attitude)", "-"),
                              ("rhex/ground_truth", "ground truth", "--")):
        s = trial.get(key)
        if s is not None:
            # unwrapped: a flip carries the pitch continuously past pi, not back to -pi
            ax_p.plot(s["t"] - origin, np.unwrap(s["pitch"]), style, lw=1.2, label=label)
            ax_r.plot(s["t"] - origin, s["pitch_rate"], style, lw=1.2, label=label)
    for end_phase, color in ((FlipState.FLIPPED, "green"), (FlipState.ABORTED, "red")):
        start = next((s for s, _, p in runs if p == end_phase), None)
        if start is not None:
            for ax in (ax_p, ax_r):
                ax.axvline(start - origin, color=color, lw=1, label=PHASE_NAMES[end_phase] if ax is ax_p else None)
    ax_p.set_ylabel("pitch alpha [rad]")
    ax_r.set_ylabel("pitch rate [rad/s]")
    _finish(fig, (ax_p, ax_r), runs, path)


def plot_hip_torque(trial: Trial, runs, origin: float, path: Path, robot: RobotParams | None):
    fig, axes = _figure(3, "Leg-pair hip torque (on the leg; negative thrusts the nose up)", runs, origin)
    torque = trial.get("rhex/hip_torque")
    limits = pair_limits(trial, robot) if robot is not None else None
    joints = trial.get("joint_states")
    for i, ax in enumerate(axes):
        if torque is not None:
            ax.plot(torque["t"] - origin, torque["pair_torque"][:, i], lw=1.2, label="commanded (rhex/hip_torque)")
        if joints is not None and joints["effort"].ndim == 2 and joints["effort"].shape[1] == 6:
            effort = joints["effort"][:, hip_order(joints["name"][0])].reshape(-1, 3, 2).sum(axis=2)
            ax.plot(joints["t"] - origin, effort[:, i], lw=0.8, alpha=0.8, label="measured (joint_states effort)")
        if limits is not None:
            t, lower, upper, label = limits
            ax.plot(t - origin, lower[:, i], "k--", lw=0.8, label=label)
            ax.plot(t - origin, upper[:, i], "k--", lw=0.8)
        ax.set_ylabel(f"{PAIRS[i]} tau [N m]")
    _finish(fig, axes, runs, path)


def plot_duty(trial: Trial, runs, origin: float, path: Path):
    fig, axes = _figure(3, "Motor duty (motor/duty)", runs, origin)
    duty = trial.get("motor/duty")
    for i, ax in enumerate(axes):
        if duty is not None:
            for k, style in ((2 * i, "-"), (2 * i + 1, "--")):
                ax.plot(duty["t"] - origin, duty["duty"][:, k], style, lw=1.0, label=HIPS[k])
        ax.set_ylim(-1.08, 1.08)
        ax.set_ylabel(f"{PAIRS[i]} duty [-]")
    _finish(fig, axes, runs, path)


def plot_tail_force(trial: Trial, runs, origin: float, path: Path):
    fig, (ax,) = _figure(1, "Tail normal force F_zc (>= 0 while the tail is down)", runs, origin)
    truth, torque = trial.get("rhex/ground_truth"), trial.get("rhex/hip_torque")
    if truth is not None:
        ax.plot(truth["t"] - origin, truth["tail_normal_force"], lw=1.2, label="ground truth (rhex/ground_truth)")
        lifted = ~truth["tail_contact"].astype(bool)
        if lifted.any():
            ax.plot(truth["t"][lifted] - origin, np.zeros(lifted.sum()), "r|", ms=8, label="tail off the ground")
    if torque is not None:
        ax.plot(torque["t"] - origin, torque["predicted_tail_normal_force"], "--", lw=1.0,
                label="model prediction (rhex/hip_torque)")
    ax.set_ylabel("F_zc [N]")
    _finish(fig, (ax,), runs, path)


def write_report(bag: str | Path, out_dir: str | Path | None = None, namespace: str | None = None,
                 animate: bool = False, slow: float = 1.0, render: str | None = None) -> dict:
    """Write FIGURES and summary.json for a bag (into its folder by default); returns the summary.

    animate: also the animation (animation.GIF, and MP4 where ffmpeg is), `slow` times slower
    than real time; render="mujoco": also the 3D replay of the ground truth (render3d.GIF). What
    each wrote, or why it did not, is in summary["animation"] and summary["render"].
    """
    bag = Path(bag)
    if is_cut_short(bag):
        fixed = bag.with_name(bag.name + "_recovered")
        if not fixed.exists():
            kept = recover_bag(bag, fixed)
            print(f"[flip_report] {bag} was cut short: {kept} messages recovered into {fixed}", file=sys.stderr)
        bag = fixed
    trial = load_trial(bag, namespace)
    out = Path(out_dir) if out_dir is not None else bag
    out.mkdir(parents=True, exist_ok=True)
    try:
        robot = load_robot()
    except ParameterError:
        robot = None
    summary = summarize(trial)
    runs = phase_runs(trial)
    origin = summary["flip_start_in_bag"] or 0.0
    plot_pitch(trial, runs, origin, out / FIGURES[0])
    plot_hip_torque(trial, runs, origin, out / FIGURES[1], robot)
    plot_duty(trial, runs, origin, out / FIGURES[2])
    plot_tail_force(trial, runs, origin, out / FIGURES[3])
    summary["figures"] = [str(out / f) for f in FIGURES]
    if animate or render:
        try:
            if robot is None:
                raise animation.AnimationError("config/robot.yaml did not load: no geometry to draw")
            summary["animation"] = animation.write_animation(trial, robot, out, slow=slow)
        except animation.AnimationError as exc:
            summary["animation"] = {"skipped": str(exc)}
    if render == "mujoco":
        summary["render"] = render3d.render_bag(trial, out, animation.FPS, slow, namespace)
    for key in ("animation", "render"):
        if "skipped" in summary.get(key, {}):
            print(f"[flip_report] {summary[key]['skipped']}", file=sys.stderr)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="flip_report", description=__doc__.split("\n")[0])
    parser.add_argument("bag", help="rosbag2 folder (MCAP or sqlite3)")
    parser.add_argument("--out", help="folder for the figures and summary.json (default: the bag's)")
    parser.add_argument("--namespace", help="robot namespace, when the bag holds several robots")
    parser.add_argument("--animation", action="store_true",
                        help=f"also {animation.GIF} (and {animation.MP4} where ffmpeg is installed): the sagittal view")
    parser.add_argument("--slow", type=_positive, default=1.0, metavar="N",
                        help="play the animation N times slower than real time (default 1)")
    parser.add_argument("--render", choices=("mujoco",),
                        help=f"also {render3d.GIF}: the ground truth replayed in MuJoCo (needs EGL or OSMesa); "
                             "implies --animation")
    args = parser.parse_args(argv)
    if not Path(args.bag).is_dir():
        print(f"flip_report: {args.bag} is not a bag folder", file=sys.stderr)
        return 2
    s = write_report(args.bag, args.out, args.namespace, animate=args.animation, slow=args.slow, render=args.render)
    print(f"success={s['success']} thrusts={s['thrusts']} max_pitch={s['max_pitch']} "
          f"flip_time={s['flip_time']} tail_lift_max={s['tail_lift_max']} -> {Path(s['figures'][0]).parent}")
    for note in s["notes"]:
        print(f"[flip_report] {note}", file=sys.stderr)
    for key in ("animation", "render"):
        made = s.get(key, {})
        if "gif" in made:
            print(f"{key}: {made['gif']} ({made['frames']} frames, {made['gif_bytes'] / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
