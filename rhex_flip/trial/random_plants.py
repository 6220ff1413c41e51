"""Unknown plants: robots drawn around the nominal one, for sweeps of a controller that keeps its nominal model.

A learned recovery controller is trained over randomised plants; ours is
model-based and tuned per surface, so the question is how far off its model
the robot may be. Each draw k (seeded: the same k gives the same plant
everywhere) scales, uniformly within PLANT_RANGES, the plant's mass, pitch
inertia, leg stiffness, motor armature resistance and the surface's toe
friction, and sets the battery EMF within EMF_RANGE; the controller keeps
config/robot.yaml and the surface file. The draw becomes a sim params file
(the format of config/sim.yaml, `override:` for the plant alone), as a
model-mismatch study by hand would.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.sim.sim_params import SimParams

# part.field -> (low, high) factor on the nominal value (issue 14: mass +-10 %, pitch inertia +-15 %, leg
# stiffness +-30 %, motor resistance +-20 %, mu_t +-30 % of the surface's).
PLANT_RANGES = {"robot.m": (0.9, 1.1), "robot.I": (0.85, 1.15), "robot.leg_stiffness": (0.7, 1.3),
                "robot.r_a": (0.8, 1.2), "surface.mu_t": (0.7, 1.3)}
EMF_RANGE = (21.0, 24.5)    # [V] battery EMF (sim.battery_voltage; nominal 23.5, the paper's simulation)
DRAW_SEED = 14              # the draws' own seed stream, apart from the trial's noise seed


def draw(k: int, robot: RobotParams, surface: SurfaceParams) -> dict:
    """Plant k: {"robot": {field: value}, "surface": {field: value}, "battery_voltage": EMF} (SI units)."""
    rng = np.random.default_rng([DRAW_SEED, k])
    out: dict = {"robot": {}, "surface": {}}
    for key, (lo, hi) in PLANT_RANGES.items():
        part, name = key.split(".")
        nominal = getattr(robot if part == "robot" else surface, name)
        out[part][name] = float(nominal * rng.uniform(lo, hi))
    out["battery_voltage"] = float(rng.uniform(*EMF_RANGE))
    return out


def sim_params(base: SimParams, plant: dict) -> SimParams:
    """The base sim settings with plant k's overrides (on top of the base's own)."""
    return base.replace(battery_voltage=plant["battery_voltage"],
                        override={"robot": {**base.robot_override, **plant["robot"]},
                                  "surface": {**base.surface_override, **plant["surface"]}})


def write(params: SimParams, path: Path) -> Path:
    """params as a sim params file (`--sim-params`, rhex_sim's sim_params_file)."""
    d = dataclasses.asdict(params)
    d["override"] = {"robot": d.pop("robot_override"), "surface": d.pop("surface_override")}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# A randomised plant (rhex_flip.trial.random_plants)\n"
                    + yaml.safe_dump({"/**": {"ros__parameters": {"sim": d}}}, sort_keys=True))
    return path
