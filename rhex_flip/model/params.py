"""Typed, validated robot and surface parameters loaded from config/ YAML.

The YAML files are standard ROS 2 parameter files (``/**: ros__parameters:``)
so that nodes take them with ``--params-file``; this module reads the same
files for the pure core and for tests, and validates every value with an
error that names the parameter, the value and the allowed range.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import yaml

from rhex_flip.spec import ParameterError, check, check_keys, required, validate

__all__ = ["ParameterError", "RobotParams", "SurfaceParams", "check_params", "config_dir", "load_robot",
           "load_surface", "read_ros_parameters", "surface_path"]


def config_dir() -> Path:
    """The config/ directory: installed share/rhex_flip/config or the source tree."""
    env = os.environ.get("RHEX_FLIP_CONFIG")
    if env:
        return Path(env)
    src = Path(__file__).resolve().parents[2] / "config"
    if (src / "robot.yaml").is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("rhex_flip")) / "config"
    except Exception as exc:  # pragma: no cover - only without either tree
        raise ParameterError(f"cannot find rhex_flip's config directory: {exc}") from exc


def read_ros_parameters(path: str | os.PathLike, section: str) -> dict:
    """Merge ``section`` of every node entry of a ROS 2 parameter file."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"{path}: cannot read parameter file: {exc}") from exc
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: expected a mapping of node names to ros__parameters")
    merged: dict = {}
    for node, body in doc.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(f"{path}: entry '{node}' has no 'ros__parameters' mapping")
        params = body["ros__parameters"] or {}
        if section in params:
            if not isinstance(params[section], dict):
                raise ParameterError(f"{path}: '{section}' must be a mapping")
            merged.update(params[section])
    if not merged:
        raise ParameterError(f"{path}: no '{section}' parameters found")
    return merged


@dataclass(frozen=True)
class RobotParams:
    """RHex 1.5 constants: Table II (planar model), Table III (motors), legs, sensors (config/robot.yaml).

    Each range says what is physically sane, not what is recommended.
    """

    PREFIX: ClassVar[str] = "robot."

    # Table II: planar model
    d: float = required("half body length (nose at +d, tail at -d)", "m", 0.0, 2.0, lo_open=True)
    h: float = required("half body height (midline to contact face)", "m", 0.0, 1.0, lo_open=True)
    width: float = required("body width", "m", 0.0, 2.0, lo_open=True)
    leg_offsets: tuple[float, float, float] = required(
        "hip positions along the midline, ordered, within [-d, d]", "m", size=3, items="rear, middle, front")
    m: float = required("total robot mass (legs included)", "kg", 0.0, 100.0, lo_open=True)
    I: float = required("pitch inertia about the COM", "kg m^2", 0.0, 100.0, lo_open=True)  # noqa: E741
    l: float = required("leg length, hip axis to toe", "m", 0.0, 1.0, lo_open=True)  # noqa: E741
    # legs
    leg_mass: float = required("mass per leg", "kg", 0.0, 10.0)
    leg_stiffness: float = required("radial compliance per leg", "N/m", 0.0, 1e6, lo_open=True)
    leg_damping_ratio: float = required("damping ratio of a leg's radial spring at the front-leg impact", "-",
                                        0.0, 1.0, hi_open=True)
    leg_lateral_offset: float = required("hip plane offset from the sagittal plane (3D sim only)", "m", 0.0, 2.0)
    # Table III: hip motors
    r_d: float = required("amplifier (drive) resistance", "ohm", 0.0, 100.0)
    r_a: float = required("armature resistance", "ohm", 0.0, 100.0, lo_open=True)
    K_s: float = required("motor speed constant", "rad/(V s)", 0.0, 1e4, lo_open=True)
    K_tau: float = required("motor torque constant", "N m/A", 0.0, 10.0, lo_open=True)
    m_g: float = required("gear ratio, leg rev per motor rev", "-", 0.0, 1.0, lo_open=True)
    h_g: float = required("gear efficiency", "-", 0.0, 1.0, lo_open=True)
    motors_per_pair: int = required("motors per planar leg pair (one per leg)", "", 1, 4)
    rotor_inertia: float = required("rotor inertia at the motor shaft", "kg m^2", 0.0, 1.0)
    v_nominal: float = required("nominal battery voltage", "V", 0.0, 100.0, lo_open=True)
    toe_radius: float = required("toe sphere radius, below h and l; its far surface is at l from the hip",
                                 "m", 0.0, 0.1)
    # sensors: data-sheet figures
    gyro_noise_density: float = required("gyro white noise density", "rad/s/sqrt(Hz)", 0.0, 1.0)
    gyro_bias_sigma: float = required("gyro turn-on bias, 1-sigma", "rad/s", 0.0, 10.0)
    gyro_bias_walk: float = required("gyro bias random walk", "rad/s/sqrt(s)", 0.0, 1.0)
    accel_noise_density: float = required("accelerometer white noise density", "m/s^2/sqrt(Hz)", 0.0, 10.0)
    accel_bias_sigma: float = required("accelerometer turn-on bias, 1-sigma", "m/s^2", 0.0, 10.0)
    accel_bias_walk: float = required("accelerometer bias random walk", "m/s^2/sqrt(s)", 0.0, 10.0)
    accel_range: float = required("accelerometer saturation per axis", "m/s^2", 0.0, 1e4, lo_open=True)
    encoder_counts_per_motor_rev: int = required("hip encoder counts per motor revolution", "", 1, 10_000_000)
    battery_noise: float = required("battery voltage measurement noise", "V", 0.0, 10.0)

    def __post_init__(self):
        validate(self)
        if self.toe_radius >= min(self.h, self.l):
            raise ParameterError(f"parameter 'robot.toe_radius' = {self.toe_radius} must be below robot.h = {self.h}")
        offs = tuple(check(f"robot.leg_offsets[{i}]", v, -self.d, self.d, what="parameter")
                     for i, v in enumerate(self.leg_offsets))
        if not offs[0] < offs[1] < offs[2]:
            raise ParameterError(f"parameter 'robot.leg_offsets' = {list(offs)} must be ordered rear < middle < front")

    @classmethod
    def from_dict(cls, values: dict) -> "RobotParams":
        check_keys(cls, values, "robot")
        return cls(**values)

    @property
    def encoder_resolution(self) -> float:
        """Hip angle per encoder count [rad]: the encoder is on the motor, m_g rev of hip per motor rev."""
        return 2.0 * math.pi * self.m_g / self.encoder_counts_per_motor_rev

    @property
    def r_total(self) -> float:
        """Series resistance of amplifier and armature, r_a + r_d [ohm]."""
        return self.r_a + self.r_d


@dataclass(frozen=True)
class SurfaceParams:
    """Per-surface values: friction, restitution, torque scale (config/surfaces/*.yaml)."""

    PREFIX: ClassVar[str] = "surface."

    name: str = required("surface name")
    mu_t: float = required("toe-ground Coulomb friction", "-", 0.0, 2.0, lo_open=True, hi_open=True)
    mu_b: float = required("body-ground Coulomb friction", "-", 0.0, 2.0, lo_open=True, hi_open=True)
    k_r: float = required("front-leg impact restitution, eq. (16)", "-", 0.0, 1.0)
    torque_scale: tuple[float, float, float] = required(
        "per pair factor on the torque limits (14)", "-", 0.0, 1.0, lo_open=True, size=3,
        items="rear, middle, front")

    def __post_init__(self):
        validate(self)

    @classmethod
    def from_dict(cls, values: dict) -> "SurfaceParams":
        check_keys(cls, values, "surface")
        return cls(**{**values, "name": str(values["name"])})


def check_params(robot, surface=None) -> None:
    """Refuse objects that are not validated RobotParams / SurfaceParams (model inputs)."""
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"input 'robot' must be a RobotParams (params.load_robot), got {type(robot).__name__}")
    if surface is not None and not isinstance(surface, SurfaceParams):
        raise ParameterError(
            f"input 'surface' must be a SurfaceParams (params.load_surface), got {type(surface).__name__}")


def load_robot(path: str | os.PathLike | None = None) -> RobotParams:
    """Robot constants from ``path`` (default: config/robot.yaml)."""
    path = Path(path) if path else config_dir() / "robot.yaml"
    return RobotParams.from_dict(read_ros_parameters(path, "robot"))


def surface_path(name: str) -> Path:
    """The parameter file of a named surface in config/surfaces/."""
    path = config_dir() / "surfaces" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (config_dir() / "surfaces").glob("*.yaml"))
        raise ParameterError(f"unknown surface '{name}'; known: {', '.join(known)}")
    return path


def load_surface(name_or_path: str | os.PathLike) -> SurfaceParams:
    """Surface values by name (config/surfaces/NAME.yaml) or by file path."""
    p = Path(name_or_path)
    path = p if p.suffix in (".yaml", ".yml") else surface_path(str(name_or_path))
    return SurfaceParams.from_dict(read_ros_parameters(path, "surface"))
