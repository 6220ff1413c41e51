"""Sim-only parameters (config/sim.yaml, section ``sim:``) and the simulated plant's constants.

The simulator's settings are kept apart from the controller's: the robot and
surface constants come from config/robot.yaml and config/surfaces/*.yaml, and
sim.yaml may override any of them for the simulated plant alone (model
mismatch studies). Validation reuses rhex_flip.model.params: every error is a
ParameterError naming the key, the value and the allowed range.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from rhex_flip.model.params import (
    ParameterError,
    RobotParams,
    SurfaceParams,
    _check,
    config_dir,
    read_ros_parameters,
)


# name: (lo, hi, lo_open, hi_open) for the real-valued keys; what is physically
# or numerically sane, not what is recommended (sim.yaml's comments say that).
_REAL = {
    "timestep": (0.0, 0.01, True, False),
    "solver_tolerance": (0.0, 1e-3, False, False),
    "impratio": (1.0, 1e4, False, False),
    "contact_timeconst": (0.0, 1.0, True, False),
    "contact_dampratio": (0.0, 10.0, True, False),
    "toe_friction_timeconst": (0.0, 1.0, True, False),
    "body_friction_timeconst": (0.0, 1.0, True, False),
    "leg_damping_ratio": (0.0, 1.0, False, True),
    "battery_voltage": (0.0, 100.0, True, False),
    "battery_resistance": (0.0, 10.0, False, False),
    "motor_inductance": (0.0, 1.0, False, False),
    "torque_error_rms": (0.0, 1.0, False, False),
    "stuck_speed": (0.0, 1.0, True, False),
    "settle_time": (0.0, 60.0, False, False),
    "settle_speed": (0.0, 1.0, True, False),
}
_INT = {
    "substeps": (1, 1000),
    "solver_iterations": (1, 1000),
    "noslip_iterations": (0, 1000),
}
_CHOICE = {
    "dimension": ("planar", "3d"),
    "integrator": ("Euler", "implicitfast", "implicit", "RK4"),  # MJCF spelling
    "cone": ("elliptic", "pyramidal"),
}


@dataclass(frozen=True)
class SimParams:
    """Settings of the MuJoCo RHex 1.5 (see config/sim.yaml for units and reasons)."""

    dimension: str
    timestep: float
    substeps: int
    integrator: str
    solver_iterations: int
    solver_tolerance: float
    cone: str
    impratio: float
    noslip_iterations: int
    contact_timeconst: float
    contact_dampratio: float
    contact_solimp: tuple[float, float, float]
    toe_friction_timeconst: float
    body_friction_timeconst: float
    leg_damping_ratio: float
    battery_voltage: float
    battery_resistance: float
    motor_inductance: float
    torque_error_rms: float
    stuck_speed: float
    settle_time: float
    settle_speed: float
    robot_override: dict = field(default_factory=dict)
    surface_override: dict = field(default_factory=dict)

    @property
    def control_period(self) -> float:
        """Duration of one step() call [s]: substeps x timestep (the sensor period)."""
        return self.substeps * self.timestep

    @classmethod
    def from_dict(cls, values: dict) -> "SimParams":
        values = dict(values)
        override = values.pop("override", None) or {}
        expected = set(_REAL) | set(_INT) | set(_CHOICE) | {"contact_solimp"}
        if sorted(set(values) - expected):
            raise ParameterError(f"unknown sim parameter(s): {', '.join(sorted(set(values) - expected))}")
        if sorted(expected - set(values)):
            raise ParameterError(f"missing sim parameter(s): {', '.join(sorted(expected - set(values)))}")
        out: dict = {}
        for name, (lo, hi, lo_open, hi_open) in _REAL.items():
            out[name] = _check(f"sim.{name}", values[name], lo, hi, lo_open=lo_open, hi_open=hi_open)
        for name, (lo, hi) in _INT.items():
            v = _check(f"sim.{name}", values[name], lo, hi)
            if v != int(v):
                raise ParameterError(f"parameter 'sim.{name}' = {values[name]!r} must be an integer")
            out[name] = int(v)
        for name, choices in _CHOICE.items():
            if values[name] not in choices:
                raise ParameterError(f"parameter 'sim.{name}' = {values[name]!r} must be one of {', '.join(choices)}")
            out[name] = values[name]
        out["contact_solimp"] = _solimp(values["contact_solimp"])
        if out["contact_timeconst"] < 2.0 * out["timestep"] * (1 - 1e-9):
            raise ParameterError(
                f"parameter 'sim.contact_timeconst' = {out['contact_timeconst']} must be at least 2 x "
                f"sim.timestep = {2 * out['timestep']} for a stable MuJoCo contact")
        if not isinstance(override, dict) or set(override) - {"robot", "surface"}:
            raise ParameterError(f"parameter 'sim.override' = {override!r} may only hold 'robot' and 'surface' mappings")
        for part in ("robot", "surface"):
            sub = override.get(part) or {}
            if not isinstance(sub, dict):
                raise ParameterError(f"parameter 'sim.override.{part}' = {sub!r} must be a mapping")
            out[f"{part}_override"] = dict(sub)
        return cls(**out)

    def plant(self, robot: RobotParams, surface: SurfaceParams) -> tuple[RobotParams, SurfaceParams]:
        """The simulated plant's constants: robot and surface with this file's overrides applied.

        Overrides are validated by RobotParams/SurfaceParams.from_dict, so their
        ranges and errors are the constants' own ("robot.m", "surface.mu_t").
        """
        r = RobotParams.from_dict({**dataclasses.asdict(robot), **self.robot_override})
        s = SurfaceParams.from_dict({**dataclasses.asdict(surface), **self.surface_override})
        return r, s

    def replace(self, **changes) -> "SimParams":
        """A validated copy with some settings changed (e.g. dimension='3d')."""
        d = dataclasses.asdict(self)
        d["override"] = {"robot": d.pop("robot_override"), "surface": d.pop("surface_override")}
        d.update(changes)
        return SimParams.from_dict(d)


def _solimp(value) -> tuple[float, float, float]:
    name = "sim.contact_solimp"
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ParameterError(f"parameter '{name}' = {value!r} must be a list of 3 numbers (dmin, dmax, width)")
    dmin = _check(f"{name}[0]", value[0], 0.0, 1.0, lo_open=True, hi_open=True)
    dmax = _check(f"{name}[1]", value[1], dmin, 1.0, hi_open=True)
    width = _check(f"{name}[2]", value[2], 0.0, 1.0, lo_open=True)
    return dmin, dmax, width


def load_sim_params(path: str | os.PathLike | None = None) -> SimParams:
    """Sim settings from ``path`` (default: config/sim.yaml)."""
    path = Path(path) if path else config_dir() / "sim.yaml"
    return SimParams.from_dict(read_ros_parameters(path, "sim"))
