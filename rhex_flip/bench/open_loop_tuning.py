"""The open-loop baseline's sweep, chosen by the paper's rule (Sec. V-F).

"Manually tuned motor gains and leg trajectories in an attempt to gain as
much thrust as possible while keeping the tail on the ground." Here the
tuning is a grid search anyone can rerun: every (rear-pair gain factor,
sweep speed) of the grid is flown on linoleum for a few seeds; a candidate
keeps the tail down when its tail corner never rises above ``tail_limit``
in a thrust phase on any seed. The choice is the fastest such sweep, the
stiffer rear pair breaking ties. Sweep speeds stop at the hips' no-load
speed at the nominal battery voltage (K_s v m_g): a faster reference is not
a sweep the motors can track. The outcome (max pitch, success) is measured
after the choice and plays no part in it.

    open_loop_tuning [--seeds 3] [--surface linoleum]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.model.params import RobotParams, load_robot, load_surface
from rhex_flip.closed_loop import run_flip
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial import metrics

TAIL_LIMIT = metrics.TAIL_DOWN   # [m] "tail down": the bound the model-based controller is held to
REAR_GAIN_SCALES = (0.0, 0.05, 0.1, 0.25, 0.5, 1.0)


@dataclasses.dataclass(frozen=True)
class Candidate:
    rear_gain_scale: float
    speed: float            # [rad/s]
    tail_lift_max: float    # [m] worst over the seeds
    max_pitch: float        # [rad] worst (lowest) over the seeds
    successes: int
    seeds: int


def no_load_hip_speed(robot: RobotParams) -> float:
    """[rad/s] hip speed of an unloaded motor at the nominal battery voltage (Table III)."""
    return robot.K_s * robot.v_nominal * robot.m_g


def speed_grid(robot: RobotParams, step: float = 4.0) -> tuple[float, ...]:
    top = no_load_hip_speed(robot)
    return tuple(float(v) for v in np.arange(step, top + 1e-9, step))


def sweep_config(rear_gain_scale: float, speed: float, base: SweepConfig = SweepConfig()) -> SweepConfig:
    g = (rear_gain_scale,) + tuple(base.pair_gain_scale[1:])
    return dataclasses.replace(base, speed=speed, pair_gain_scale=g)


def evaluate(robot, surface, sim_params, rear_gain_scale: float, speed: float, seeds) -> Candidate:
    figs = [metrics.log_figures(robot, run_flip(robot, surface, sim_params, controller="open_loop", seed=s,
                                                sweep_config=sweep_config(rear_gain_scale, speed)))
            for s in seeds]
    tails = [f["tail_lift_max"] if f["tail_lift_max"] is not None else 0.0 for f in figs]
    pitches = [f["max_pitch"] if f["max_pitch"] is not None else float("nan") for f in figs]
    return Candidate(rear_gain_scale, speed, max(tails), min(pitches), sum(bool(f["success"]) for f in figs),
                     len(figs))


def choose(candidates, tail_limit: float = TAIL_LIMIT) -> Candidate | None:
    """The paper's rule: the fastest sweep keeping the tail down on every seed; stiffer rear legs break ties."""
    down = [c for c in candidates if c.tail_lift_max <= tail_limit]
    return max(down, key=lambda c: (c.speed, c.rear_gain_scale), default=None)


def tune(robot, surface, sim_params, seeds=(1, 2, 3), rear_gain_scales=REAR_GAIN_SCALES, speeds=None,
         progress=None) -> tuple[list[Candidate], Candidate | None]:
    speeds = speed_grid(robot) if speeds is None else speeds
    out = []
    for g in rear_gain_scales:
        for v in speeds:
            out.append(evaluate(robot, surface, sim_params, g, v, seeds))
            if progress:
                progress(out[-1])
    return out, choose(out)


def _row(c: Candidate) -> str:
    return (f"| {c.rear_gain_scale:g} | {c.speed:g} | {1000 * c.tail_lift_max:.1f} | {c.max_pitch:.3f} | "
            f"{c.successes}/{c.seeds} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--surface", default="linoleum")
    a = p.parse_args(argv)
    robot, surface, sp = load_robot(), load_surface(a.surface), load_sim_params()
    print(f"open-loop sweep grid on {a.surface}, seeds 1-{a.seeds}; tail down = tail corner <= "
          f"{1000 * TAIL_LIMIT:g} mm; no-load hip speed {no_load_hip_speed(robot):.1f} rad/s")
    print("| rear gain scale | speed [rad/s] | tail lift max [mm] | max pitch [rad] (lowest) | flips |")
    print("|---|---|---|---|---|")
    _, best = tune(robot, surface, sp, seeds=tuple(range(1, a.seeds + 1)),
                   progress=lambda c: print(_row(c), flush=True))
    if best is None:
        print("no sweep of the grid keeps the tail down")
        return 1
    d = SweepConfig()
    print(f"chosen: rear gain scale {best.rear_gain_scale:g}, speed {best.speed:g} rad/s -> tail "
          f"{1000 * best.tail_lift_max:.1f} mm, max pitch {best.max_pitch:.3f} rad, flips {best.successes}/{best.seeds}")
    print(f"SweepConfig default: rear gain scale {d.pair_gain_scale[0]:g}, speed {d.speed:g} rad/s "
          f"({'matches' if (d.pair_gain_scale[0], d.speed) == (best.rear_gain_scale, best.speed) else 'DIFFERS'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
