"""The online friction fit's rows against the simulator's own ground forces (control/friction_estimate.py).

Each row of the fit (the vertical and horizontal force balances, each
touching leg pair's torque, the stuck rear leg's spring and damper) is a
relation between what the robot measures and the ground forces. Closed loop
(the fit on), for every sample the fit used, this puts MuJoCo's period-mean
contact forces into each row and prints what is left: a row's median is its
bias, its RMS the 1-sigma the fit should give it (FrictionConfig), printed
beside. The fit's estimate per run is printed against the plant's mu_t.

    friction_rows [--surfaces linoleum,carpet,asphalt,packed_dirt] [--seeds 3] [--mu-t MU]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from collections import defaultdict

import numpy as np

from rhex_flip.closed_loop import TrialLog, run_flip
from rhex_flip.control.friction_estimate import FrictionConfig, FrictionEstimator
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.model.params import RobotParams, SurfaceParams, load_robot, load_surface
from rhex_flip.sim.sim_params import SimParams, load_sim_params

# row kinds -> the FrictionConfig sigma they are weighted with
KINDS = {"vertical balance": "vertical_sigma", "horizontal balance": "horizontal_sigma",
         "rear pair torque": "rear_torque_sigma", "sliding pair torque": "slide_torque_sigma",
         "rear spring (stuck)": "spring_sigma"}


def _kind(row: str) -> str:
    return {"z": "vertical balance", "y": "horizontal balance", "tau0": "rear pair torque",
            "spring": "rear spring (stuck)"}.get(row, "sliding pair torque")


def row_errors(robot: RobotParams, surface: SurfaceParams, log: TrialLog) -> dict[str, list[float]]:
    """Per row kind, each used sample's row error with the simulator's ground forces in it."""
    fit = FrictionEstimator(robot, surface)
    t = log.array("t")
    toe = log.array("toe_force")          # (n, 6, 2): normal, tangential (world x) per toe
    tail_z, tail_x = log.array("tail_force"), log.array("tail_force_x")
    out: dict[str, list[float]] = defaultdict(list)
    for s in log.friction_samples:
        k = int(np.argmin(np.abs(t - s.t)))
        g_z, g_y = toe[k, :, 0].reshape(3, 2).sum(1), toe[k, :, 1].reshape(3, 2).sum(1)
        errors = fit.row_errors(s, g_z, g_y, float(tail_z[k]), float(tail_x[k]))
        for row, e in errors.items():
            out[_kind(row)].append(e)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="friction_rows", description=__doc__.split("\n")[0])
    parser.add_argument("--surfaces", default="linoleum,carpet,asphalt,packed_dirt")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--mu-t", type=float, default=None, help="the plant's toe friction (default: the file's)")
    args = parser.parse_args(argv)
    robot, base = load_robot(), load_sim_params()
    total: dict[str, list[float]] = defaultdict(list)
    print(f"{'surface':14s} {'seed':>4s} {'plant mu_t':>10s} {'fit':>6s} {'sigma':>6s} {'samples':>7s} flipped")
    for name in [s.strip() for s in args.surfaces.split(",") if s.strip()]:
        surface = load_surface(name)
        sim: SimParams = base if args.mu_t is None else dataclasses.replace(base, surface_override={"mu_t": args.mu_t})
        plant_mu = surface.mu_t if args.mu_t is None else args.mu_t
        for seed in range(1, args.seeds + 1):
            log = run_flip(robot, surface, sim, seed=seed, thrust_config=MaxThrustConfig(estimate_friction=True))
            for kind, errors in row_errors(robot, surface, log).items():
                total[kind] += errors
            print(f"{name:14s} {seed:4d} {plant_mu:10.3f} {log.mu_t_estimate:6.3f} {log.mu_t_sigma:6.3f} "
                  f"{log.mu_t_samples:7d} {log.success}")
    cfg = FrictionConfig()
    print(f"\n{'row':22s} {'samples':>7s} {'median':>8s} {'RMS':>8s} {'weighted as':>12s}")
    for kind, field in KINDS.items():
        e = np.asarray(total.get(kind, []))
        if e.size:
            print(f"{kind:22s} {e.size:7d} {np.median(e):+8.2f} {np.sqrt(np.mean(e * e)):8.2f} "
                  f"{getattr(cfg, field):12.2f}   [N, or N m for torques]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
