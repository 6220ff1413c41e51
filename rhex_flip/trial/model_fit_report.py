"""flip_model_fit BAG...: thrust-phase model accuracy against the toe friction mu_t (paper Sec. V-D, Fig. 8).

For each mu_t of a grid (default 15 values over [0.1, 0.6]; mu_b and the rest
of the surface from --surface, linoleum's mu_b is the paper's 0.4), the
model's pitch-rate integral over every thrust phase of every bag is compared
with the measured pitch rate (trial.model_fit). The RMS error per mu_t, mean
and standard deviation across the bags (the paper's repeated runs), is printed
and written as CSV and a Fig. 8-like PNG next to the first bag (or --out),
with the best mu_t.

Options beyond the paper: --phases (e.g. THRUST_I only), --torque measured
(joint_states effort instead of the command), --rotor-inertia (the reflected
rotor inertia times the hip acceleration taken off the torque: the model's
legs are massless and it has no rotors), --join (THRUST_I + THRUST_II as one run).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
from pathlib import Path

from rhex_flip.model.params import ParameterError, SurfaceParams, load_robot, load_surface
from rhex_flip.trial.model_fit import (ACTUATION_DELAY, MU_RANGE, MU_STEPS, STAMP_TOLERANCE, THRUST_PHASES, TORQUES,
                                       FitError, FitResult, fit, load_samples, mu_grid)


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
