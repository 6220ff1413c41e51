"""The sweep's table: per-scenario rows from the per-trial records, as sweep.csv and as sweep.md (Markdown,
with the paper's Table IV values beside and notes on what each column means).
"""
from __future__ import annotations

import csv
import statistics
from collections import Counter
from pathlib import Path

from rhex_flip.model.params import ParameterError, load_surface
from rhex_flip.trial import metrics, random_plants
from rhex_flip.trial.sweep_scenarios import FAULTS, Scenario

TAIL_DOWN = metrics.TAIL_DOWN
STICK_WINDOW = (0.0, 0.030)       # [s] a switch this long after the true stick counts as on time
SHOWN_THRUSTS = 4                 # apex and energy columns for thrusts 1..this

# The paper's results (Table IV; Sec. VI for linoleum, the cut torque limits and the open-loop controller).
PAPER = {
    "packed_dirt": {"mu_t": "0.55", "success": "100 %", "thrusts": "1", "note": ""},
    "asphalt": {"mu_t": "0.6", "success": "100 %", "thrusts": "1", "note": ""},
    "carpet": {"mu_t": "0.7", "success": "100 %", "thrusts": "1", "note": ""},
    "thin_grass": {"mu_t": "-", "success": "90 %", "thrusts": "1", "note": "ground not modelled"},
    "thick_grass": {"mu_t": "-", "success": "0 %", "thrusts": "-", "note": "ground not modelled"},
    "linoleum": {"mu_t": "0.39", "success": "100 %", "thrusts": "1", "note": "tail stays down"},
    "linoleum_scaled": {"mu_t": "0.39", "success": "100 % (10/10)", "thrusts": "3", "note": "limits cut 20/20/90 %"},
    "linoleum:open_loop": {"mu_t": "0.39", "success": "0 %", "thrusts": "-", "note": "max pitch ~0.75 rad"},
}


def _mean_std(values) -> tuple[float | None, float | None]:
    values = [v for v in values if v is not None]
    if not values:
        return None, None
    return statistics.fmean(values), (statistics.pstdev(values) if len(values) > 1 else 0.0)


def _stat(values, fn):
    values = [v for v in values if v is not None]
    return fn(values) if values else None


def summarise(records: list[dict], scenarios: list[Scenario]) -> list[dict]:
    """One row per scenario (in the given order) from the per-trial records."""
    rows = []
    for sc in scenarios:
        mine = [r for r in records if r["scenario"] == sc.name]
        ran = [r for r in mine if not r.get("error")]
        flipped = [r for r in ran if r["success"]]
        # The controller reached FLIPPED (flip_time is set): thrusts and flip time count these.
        # success also needs the ground truth upright at the end (run_trial).
        reported = [r for r in ran if r.get("flip_time") is not None]
        thrusts = Counter(r["thrusts"] for r in reported)
        mode = max(sorted(thrusts), key=lambda k: thrusts[k]) if thrusts else None
        pitch_mean, pitch_std = _mean_std([r["max_pitch"] for r in ran])
        time_mean, time_std = _mean_std([r["flip_time"] for r in reported])
        tails = [r.get("tail_lift_max") for r in ran]
        sticks = [r.get("stick_delay") for r in ran if r.get("stick_delay") is not None]
        mus = [r.get("mu_t_estimate") for r in ran if r.get("mu_t_estimate") is not None]
        try:
            mu_t = load_surface(sc.surface).mu_t
        except ParameterError:
            mu_t = None
        paper = PAPER.get(sc.name if sc.plant == "mujoco" else Scenario(sc.surface, sc.controller).name, {})
        row = {
            "scenario": sc.name, "surface": sc.surface, "controller": sc.controller, "plant": sc.plant,
            "fault": sc.fault, "mu_t": mu_t,
            "trials": len(ran), "errors": len(mine) - len(ran), "successes": len(flipped),
            "success_rate": len(flipped) / len(ran) if ran else None, "flipped_reported": len(reported),
            "one_thrust_tail_down": sum(1 for r in flipped if r["thrusts"] == 1
                                        and r.get("tail_lift_max") is not None and r["tail_lift_max"] <= TAIL_DOWN),
            "flipped_by_retry": sum(1 for r in flipped if r.get("retried")),
            "retry_known": sum(1 for r in flipped if r.get("retried") is not None),
            "thrusts_mode": mode, "thrusts_min": min(thrusts) if thrusts else None,
            "thrusts_max": max(thrusts) if thrusts else None,
            "thrusts_all_min": min((r["thrusts"] for r in ran), default=None),
            "thrusts_all_max": max((r["thrusts"] for r in ran), default=None),
            "max_pitch_mean": pitch_mean, "max_pitch_std": pitch_std,
            "flip_time_mean": time_mean, "flip_time_std": time_std,
            "tail_lift_median": _stat(tails, statistics.median), "tail_lift_max": _stat(tails, max),
            "tail_down": sum(1 for x in tails if x is not None and x <= TAIL_DOWN),
            "tail_known": sum(1 for x in tails if x is not None),
            "stick_delay_median": _stat(sticks, statistics.median), "stick_delay_min": _stat(sticks, min),
            "stick_delay_max": _stat(sticks, max), "stick_known": len(sticks),
            "stick_on_time": sum(1 for x in sticks if STICK_WINDOW[0] <= x <= STICK_WINDOW[1]),
            "mu_t_estimate_mean": _stat(mus, statistics.fmean), "mu_t_estimate_min": _stat(mus, min),
            "mu_t_estimate_max": _stat(mus, max), "mu_t_estimated": len(mus),
            "wall_time_mean": _mean_std([r.get("wall_time") for r in mine])[0],
            "paper_mu_t": paper.get("mu_t", ""), "paper_success": paper.get("success", ""),
            "paper_thrusts": paper.get("thrusts", ""), "paper_note": paper.get("note", ""),
        }
        for k in range(SHOWN_THRUSTS):
            apex = [r["thrust_apex"][k] for r in ran if len(r.get("thrust_apex") or ()) > k]
            energy = [r["thrust_peak_energy"][k] for r in ran if len(r.get("thrust_peak_energy") or ()) > k]
            row[f"apex_{k + 1}"] = _stat(apex, statistics.fmean)
            row[f"energy_{k + 1}"] = _stat(energy, statistics.fmean)
        rows.append(row)
    return rows


CSV_FIELDS = ("scenario", "surface", "controller", "plant", "fault", "mu_t", "trials", "errors", "successes",
              "success_rate", "flipped_reported", "one_thrust_tail_down", "flipped_by_retry", "retry_known",
              "thrusts_mode", "thrusts_min", "thrusts_max", "thrusts_all_min", "thrusts_all_max",
              "max_pitch_mean", "max_pitch_std", "flip_time_mean", "flip_time_std",
              "tail_lift_median", "tail_lift_max", "tail_down", "tail_known",
              "stick_delay_median", "stick_delay_min", "stick_delay_max", "stick_known", "stick_on_time",
              *(f"{q}_{k + 1}" for k in range(SHOWN_THRUSTS) for q in ("apex", "energy")),
              "mu_t_estimate_mean", "mu_t_estimate_min", "mu_t_estimate_max", "mu_t_estimated",
              "wall_time_mean", "paper_mu_t", "paper_success", "paper_thrusts", "paper_note")


def write_csv(rows: list[dict], path: Path) -> Path:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                        for k in CSV_FIELDS})
    return path


def _pm(mean, std, digits=2) -> str:
    return "-" if mean is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def _thrusts(r) -> str:
    if r["thrusts_mode"] is None:
        if r["thrusts_all_min"] is None:
            return "-"
        lo, hi = r["thrusts_all_min"], r["thrusts_all_max"]
        return f"- (no flip; {lo if lo == hi else f'{lo}-{hi}'} tried)"
    span = "" if r["thrusts_min"] == r["thrusts_max"] else f" ({r['thrusts_min']}-{r['thrusts_max']})"
    return f"{r['thrusts_mode']}{span}"


def _retry(r) -> str:
    """Successes that took the tail-free retry, of those whose trial says (older trials.jsonl do not)."""
    if not r.get("retry_known"):
        return "-"
    return f"{r['flipped_by_retry']}/{r['retry_known']}"


def _tail(r) -> str:
    if r["tail_lift_median"] is None:
        return "-"
    return (f"{1000 * r['tail_lift_median']:.0f} ({1000 * r['tail_lift_max']:.0f}), "
            f"{r['tail_down']}/{r['tail_known']} <= {1000 * TAIL_DOWN:.0f}")


def _stick(r) -> str:
    if r["stick_delay_median"] is None:
        return "-"
    return (f"{1000 * r['stick_delay_median']:+.0f} ({1000 * r['stick_delay_min']:+.0f}..{1000 * r['stick_delay_max']:+.0f}),"
            f" {r['stick_on_time']}/{r['stick_known']} in 0-{1000 * STICK_WINDOW[1]:.0f}")


def _per_thrust(r, q, digits) -> str:
    values = [r[f"{q}_{k + 1}"] for k in range(SHOWN_THRUSTS)]
    shown = [f"{v:.{digits}f}" for v in values if v is not None]
    return " / ".join(shown) if shown else "-"


def markdown(rows: list[dict], seeds: list[int], wall: float | None = None, jobs: int | None = None,
             sim_params: str | None = None, params=()) -> str:
    head = ("| scenario | mu_t | trials | success | 1 thrust, tail down | by the retry | thrusts (mode, range) "
            "| tail lift [mm]: median (max), down | stick delay [ms]: median (range), on time "
            "| apex per thrust [rad] | peak energy per thrust [J] | max pitch [rad] | flip time [s] "
            "| paper success | paper thrusts | paper note |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        rate = "-" if r["success_rate"] is None else f"{100 * r['success_rate']:.0f} % ({r['successes']}/{r['trials']})"
        errors = f", {r['errors']} could not run" if r["errors"] else ""
        mu_t = "-" if r["mu_t"] is None else f"{r['mu_t']:g}"
        lines.append(f"| {r['scenario']} | {mu_t} | {r['trials']}{errors} | {rate} "
                     f"| {r['one_thrust_tail_down']}/{r['trials']} | {_retry(r)} | {_thrusts(r)} | {_tail(r)} "
                     f"| {_stick(r)} "
                     f"| {_per_thrust(r, 'apex', 2)} | {_per_thrust(r, 'energy', 1)} "
                     f"| {_pm(r['max_pitch_mean'], r['max_pitch_std'])} "
                     f"| {_pm(r['flip_time_mean'], r['flip_time_std'], 3)} "
                     f"| {r['paper_success']} | {r['paper_thrusts']} | {r['paper_note']} |")
    notes = [f"Seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per scenario), lockstep. Plants: the simulated "
             "RHex 1.5 (MuJoCo; ROS trials unless --trial closed-loop) and, @model, the paper's rigid model "
             "(sim.model_plant; closed loop, the stick read from the true toe velocity as in the paper's Fig. 10).",
             "mu_t: the controller's surface value (config/surfaces; thin and thick grass are guesses on a rigid "
             "floor: the ground is not modelled). Success: the controller reached FLIPPED and the ground truth "
             "lies upright at the end (the model plant stops at the tip-over: FLIPPED). 1 thrust, tail down: "
             f"successes in one thrust with the tail corner never more than {1000 * TAIL_DOWN:.0f} mm up. "
             "By the retry: successes whose last thrust was the tail-free retry's, from rest on the back. "
             "Thrusts and flip time (goal to FLIPPED) are over the trials that reached FLIPPED. Tail lift: the "
             "tail corner's largest height during the thrust phases (ground truth). Stick delay: the switch to "
             "the stuck-toe model minus the true rear-toe stick in the first thrust (negative: early). Apex and "
             "peak energy: means per thrust over the trials that had it. Max pitch: the ground truth's largest "
             "up to FLIPPED, over all trials."]
    if sim_params:
        notes.append(f"Simulated plant with --sim-params {sim_params} (the controller keeps its surface values).")
    if params:
        notes.append("Parameters set in every trial: " + ", ".join(f"`{t}`" for t in params) + ".")
    if any("~random" in r["scenario"] for r in rows):
        ranges = ", ".join(f"{k} x{lo:g}-{hi:g}" for k, (lo, hi) in random_plants.PLANT_RANGES.items())
        notes.append(f"~random: seed k on randomised plant k (rhex_flip.trial.random_plants: {ranges}, battery "
                     f"EMF {random_plants.EMF_RANGE[0]:g}-{random_plants.EMF_RANGE[1]:g} V, uniform), the "
                     f"controller nominal; each trial's plant is in trials.jsonl (plant_draw) and plants/.")
    fitted = [r for r in rows if r.get("mu_t_estimated")]
    if fitted:
        notes.append("Toe friction fitted online in Thrust I (thrust_optimizer estimate_friction), mean (range) "
                     "over the trials that fitted it: " + "; ".join(
                         f"{r['scenario']} {r['mu_t_estimate_mean']:.3f} ({r['mu_t_estimate_min']:.3f}-"
                         f"{r['mu_t_estimate_max']:.3f}, {r['mu_t_estimated']} trials)" for r in fitted) + ".")
    used = [r["fault"] for r in rows if r.get("fault")]
    if used:
        notes.append("Faults (rhex_sim parameters, rhex_flip.trial.sweep_scenarios.FAULTS): "
                     + "; ".join(f"{f}: {FAULTS[f]}" for f in dict.fromkeys(used)) + ".")
    if wall is not None:
        notes.append(f"Wall time {wall:.0f} s with {jobs} worker process(es).")
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"
