"""Sim-only parameters (config/sim.yaml, section ``sim:``) and the simulated plant's constants.

The simulator's settings are kept apart from the controller's: the robot and
surface constants come from config/robot.yaml and config/surfaces/*.yaml, and
sim.yaml may override any of them for the simulated plant alone (model
mismatch studies). Each field carries its spec (rhex_flip.spec): every error is a
ParameterError naming the key, the value and the allowed range.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from rhex_flip.model.params import RobotParams, SurfaceParams, config_dir, read_ros_parameters
from rhex_flip.spec import ParameterError, check, check_keys, required, validate

INTEGRATORS = ("Euler", "implicitfast", "implicit", "RK4")  # MJCF spelling


@dataclass(frozen=True)
class SimParams:
    """Settings of the MuJoCo RHex 1.5 (config/sim.yaml gives every one, with its reasons).

    The ranges say what is physically or numerically sane, not what is recommended.
    """

    PREFIX: ClassVar[str] = "sim."

    dimension: str = required("planar: the paper's sagittal model (3 DOF root); 3d: a free root joint",
                              choices=("planar", "3d"))
    timestep: float = required("physics step", "s", 0.0, 0.01, lo_open=True)
    substeps: int = required("physics steps per step() call (the sensor and control period)", "", 1, 1000)
    integrator: str = required("MuJoCo integrator", choices=INTEGRATORS)
    solver_iterations: int = required("constraint solver (Newton) iterations", "", 1, 1000)
    solver_tolerance: float = required("constraint solver tolerance", "", 0.0, 1e-3)
    cone: str = required("friction cone", choices=("elliptic", "pyramidal"))
    impratio: float = required("frictional-to-normal constraint impedance ratio (stiction)", "", 1.0, 1e4)
    noslip_iterations: int = required("hard-friction post-pass iterations (0: off)", "", 0, 1000)
    contact_timeconst: float = required("contact reference time constant, at least 2 timestep", "s", 0.0, 1.0,
                                        lo_open=True)
    contact_dampratio: float = required("contact damping ratio", "-", 0.0, 10.0, lo_open=True)
    contact_solimp: tuple[float, float, float] = required(
        "contact impedance: dmin in (0, 1), dmax in [dmin, 1), width in (0, 1] m", size=3, items="dmin, dmax, width")
    toe_friction_timeconst: float = required("toe friction reference time constant", "s", 0.0, 1.0, lo_open=True)
    body_friction_timeconst: float = required("body friction reference time constant", "s", 0.0, 1.0,
                                              lo_open=True)
    battery_voltage: float = required("battery EMF", "V", 0.0, 100.0, lo_open=True)
    battery_resistance: float = required("battery internal resistance (0: stiff source)", "ohm", 0.0, 10.0)
    motor_inductance: float = required("armature inductance (0: off)", "H", 0.0, 1.0)
    torque_error_rms: float = required("RMS of a per-motor torque gain error drawn at reset (0: off)", "-",
                                       0.0, 1.0)
    stuck_speed: float = required("ground truth: a touching toe slower than this is stuck", "m/s", 0.0, 1.0,
                                  lo_open=True)
    settle_time: float = required("reset(): settle passively at most this long", "s", 0.0, 60.0)
    settle_speed: float = required("reset(): settled when every joint is slower than this", "rad/s or m/s",
                                   0.0, 1.0, lo_open=True)
    robot_override: dict = field(default_factory=dict)    # robot constants of the plant alone (override.robot)
    surface_override: dict = field(default_factory=dict)  # surface values of the plant alone (override.surface)

    def __post_init__(self):
        validate(self)
        name = "sim.contact_solimp"
        dmin, dmax, width = self.contact_solimp
        check(f"{name}[0]", dmin, 0.0, 1.0, lo_open=True, hi_open=True, what="parameter")
        check(f"{name}[1]", dmax, dmin, 1.0, hi_open=True, what="parameter")
        check(f"{name}[2]", width, 0.0, 1.0, lo_open=True, what="parameter")
        if self.contact_timeconst < 2.0 * self.timestep * (1 - 1e-9):
            raise ParameterError(
                f"parameter 'sim.contact_timeconst' = {self.contact_timeconst} must be at least 2 x "
                f"sim.timestep = {2 * self.timestep} for a stable MuJoCo contact")
        for part in ("robot", "surface"):
            if not isinstance(getattr(self, f"{part}_override"), dict):
                raise ParameterError(f"parameter 'sim.override.{part}' = {getattr(self, f'{part}_override')!r} "
                                     "must be a mapping")

    @property
    def control_period(self) -> float:
        """Duration of one step() call [s]: substeps x timestep (the sensor period)."""
        return self.substeps * self.timestep

    @classmethod
    def file_values(cls, values: dict) -> dict:
        """The constructor's keywords from a sim.yaml section: every setting, 'override' split by part."""
        values = dict(values)
        override = values.pop("override", None) or {}
        check_keys(cls, values, "sim")
        if not isinstance(override, dict) or set(override) - {"robot", "surface"}:
            raise ParameterError(f"parameter 'sim.override' = {override!r} may only hold 'robot' and 'surface' mappings")
        for part in ("robot", "surface"):
            sub = override.get(part) or {}
            values[f"{part}_override"] = dict(sub) if isinstance(sub, dict) else sub
        return values

    @classmethod
    def from_dict(cls, values: dict) -> "SimParams":
        return cls(**cls.file_values(values))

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


def load_sim_params(path: str | os.PathLike | None = None) -> SimParams:
    """Sim settings from ``path`` (default: config/sim.yaml)."""
    path = Path(path) if path else config_dir() / "sim.yaml"
    return SimParams.from_dict(read_ros_parameters(path, "sim"))
