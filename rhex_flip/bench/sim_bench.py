"""Headless speed of the simulated RHex 1.5, as a multiple of real time, planar and 3D.

Run: ``python -m rhex_flip.bench.sim_bench [--seconds T] [--repeat K]``.
Scenario: from the start pose at rest, all six motors at full negative duty
for 0.8 s (the robot leaps, flips over and lands: contacts make and break,
toes slide and stick), then zero duty while it comes to rest; T simulated
seconds in all. Each run is timed twice: step() alone, and step() followed
by sample() every control period (sensors + ground truth at 500 Hz, what a
ROS node publishes). The best of K repeats is printed (the machine is
shared, so the best is the least disturbed). Target: >= 20x real time.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import Simulator, load_sim_params

THRUST_TIME = 0.8  # [s]


def run_once(dimension: str, seconds: float, with_sample: bool) -> float:
    """Simulated seconds per wall second of one run of the scenario."""
    sim = Simulator(load_robot(), load_sim_params().replace(dimension=dimension), load_surface("linoleum"), seed=0)
    period = sim.sim_params.control_period
    steps = int(round(seconds / period))
    thrust = int(round(THRUST_TIME / period))
    full, off = -np.ones(6), np.zeros(6)
    t0 = time.perf_counter()
    for k in range(steps):
        sim.step(full if k < thrust else off)
        if with_sample:
            sim.sample()
    return steps * period / (time.perf_counter() - t0)


def run(seconds: float = 3.0, repeat: int = 3) -> dict:
    """{(dimension, 'step' | 'step+sample'): best real-time factor over the repeats}."""
    out = {}
    for dimension in ("planar", "3d"):
        for with_sample in (False, True):
            key = (dimension, "step+sample" if with_sample else "step")
            out[key] = max(run_once(dimension, seconds, with_sample) for _ in range(repeat))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per setting (the best is reported)")
    a = ap.parse_args(argv)
    figures = run(a.seconds, a.repeat)
    print(f"simulated RHex 1.5, {a.seconds:g} s leap-and-flip scenario, best of {a.repeat}")
    print(f"{'model':8s} {'step':>10s} {'step+sample':>12s}   (x real time)")
    for dimension in ("planar", "3d"):
        print(f"{dimension:8s} {figures[(dimension, 'step')]:10.1f} {figures[(dimension, 'step+sample')]:12.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
