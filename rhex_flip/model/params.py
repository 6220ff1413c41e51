"""Typed, validated robot and surface parameters loaded from config/ YAML.

The YAML files are standard ROS 2 parameter files (``/**: ros__parameters:``)
so that nodes take them with ``--params-file``; this module reads the same
files for the pure core and for tests, and validates every value with an
error that names the parameter, the value and the allowed range.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

import yaml


class ParameterError(ValueError):
    """A parameter is missing, malformed or out of its allowed range."""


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


def _check(name: str, value, lo: float, hi: float, *, lo_open=False, hi_open=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}' = {value!r} is not a number") from None
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if not math.isfinite(v) or below or above:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ParameterError(f"parameter '{name}' = {value!r} is outside the allowed range {lb}{lo}, {hi}{rb}")
    return v


def _triple(name: str, value, lo: float, hi: float, **kw) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ParameterError(f"parameter '{name}' = {value!r} must be a list of 3 numbers (rear, middle, front)")
    return tuple(_check(f"{name}[{i}]", v, lo, hi, **kw) for i, v in enumerate(value))


INF = float("inf")

# name: (lo, hi, lo_open, hi_open); each range says what is physically sane.
_ROBOT_RANGES = {
    "d": (0.0, 2.0, True, False),
    "h": (0.0, 1.0, True, False),
    "width": (0.0, 2.0, True, False),
    "m": (0.0, 100.0, True, False),
    "I": (0.0, 100.0, True, False),
    "l": (0.0, 1.0, True, False),
    "leg_mass": (0.0, 10.0, False, False),
    "leg_stiffness": (0.0, 1e6, True, False),
    "leg_lateral_offset": (0.0, 2.0, False, False),
    "r_d": (0.0, 100.0, False, False),
    "r_a": (0.0, 100.0, True, False),
    "K_s": (0.0, 1e4, True, False),
    "K_tau": (0.0, 10.0, True, False),
    "m_g": (0.0, 1.0, True, False),
    "h_g": (0.0, 1.0, True, False),
    "motors_per_pair": (1, 4, False, False),
    "rotor_inertia": (0.0, 1.0, False, False),
    "v_nominal": (0.0, 100.0, True, False),
    "toe_radius": (0.0, 0.1, False, False),
    "gyro_noise_density": (0.0, 1.0, False, False),
    "gyro_bias_sigma": (0.0, 10.0, False, False),
    "gyro_bias_walk": (0.0, 1.0, False, False),
    "accel_noise_density": (0.0, 10.0, False, False),
    "accel_bias_sigma": (0.0, 10.0, False, False),
    "accel_bias_walk": (0.0, 10.0, False, False),
    "accel_range": (0.0, 1e4, True, False),
    "encoder_counts_per_motor_rev": (1, 10_000_000, False, False),
    "battery_noise": (0.0, 10.0, False, False),
}
ROBOT_INTEGERS = ("motors_per_pair", "encoder_counts_per_motor_rev")  # robot keys that are whole numbers


@dataclass(frozen=True)
class RobotParams:
    """RHex 1.5 constants: Table II (planar model), Table III (motors), legs."""

    d: float
    h: float
    width: float
    leg_offsets: tuple[float, float, float]
    m: float
    I: float  # noqa: E741 - the paper's symbol
    l: float  # noqa: E741 - the paper's symbol
    leg_mass: float
    leg_stiffness: float
    leg_lateral_offset: float
    r_d: float
    r_a: float
    K_s: float
    K_tau: float
    m_g: float
    h_g: float
    motors_per_pair: int
    rotor_inertia: float
    v_nominal: float
    toe_radius: float
    gyro_noise_density: float
    gyro_bias_sigma: float
    gyro_bias_walk: float
    accel_noise_density: float
    accel_bias_sigma: float
    accel_bias_walk: float
    accel_range: float
    encoder_counts_per_motor_rev: int
    battery_noise: float

    @classmethod
    def from_dict(cls, values: dict) -> "RobotParams":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ParameterError(f"unknown robot parameter(s): {', '.join(unknown)}")
        missing = sorted(names - set(values))
        if missing:
            raise ParameterError(f"missing robot parameter(s): {', '.join(missing)}")
        out = {}
        for name, (lo, hi, lo_open, hi_open) in _ROBOT_RANGES.items():
            out[name] = _check(f"robot.{name}", values[name], lo, hi, lo_open=lo_open, hi_open=hi_open)
        for name in ROBOT_INTEGERS:
            if out[name] != int(out[name]):
                raise ParameterError(f"parameter 'robot.{name}' = {values[name]!r} must be an integer")
            out[name] = int(out[name])
        if out["toe_radius"] >= min(out["h"], out["l"]):
            raise ParameterError(f"parameter 'robot.toe_radius' = {out['toe_radius']} must be below robot.h = {out['h']}")
        offs = _triple("robot.leg_offsets", values["leg_offsets"], -out["d"], out["d"])
        if not offs[0] < offs[1] < offs[2]:
            raise ParameterError(f"parameter 'robot.leg_offsets' = {list(offs)} must be ordered rear < middle < front")
        out["leg_offsets"] = offs
        return cls(**out)

    @property
    def encoder_resolution(self) -> float:
        """Hip angle per encoder count [rad]: the encoder is on the motor, m_g rev of hip per motor rev."""
        return 2.0 * math.pi * self.m_g / self.encoder_counts_per_motor_rev

    @property
    def r_total(self) -> float:
        """Series resistance of amplifier and armature, r_a + r_d [ohm]."""
        return self.r_a + self.r_d


_SURFACE_RANGES = {
    "mu_t": (0.0, 2.0, True, True),
    "mu_b": (0.0, 2.0, True, True),
    "k_r": (0.0, 1.0, False, False),
}


@dataclass(frozen=True)
class SurfaceParams:
    """Per-surface values: friction, restitution, torque scale."""

    name: str
    mu_t: float
    mu_b: float
    k_r: float
    torque_scale: tuple[float, float, float]

    @classmethod
    def from_dict(cls, values: dict) -> "SurfaceParams":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ParameterError(f"unknown surface parameter(s): {', '.join(unknown)}")
        missing = sorted(names - set(values))
        if missing:
            raise ParameterError(f"missing surface parameter(s): {', '.join(missing)}")
        out = {"name": str(values["name"])}
        for name, (lo, hi, lo_open, hi_open) in _SURFACE_RANGES.items():
            out[name] = _check(f"surface.{name}", values[name], lo, hi, lo_open=lo_open, hi_open=hi_open)
        out["torque_scale"] = _triple("surface.torque_scale", values["torque_scale"], 0.0, 1.0, lo_open=True)
        return cls(**out)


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


def ranges(section: str) -> dict:
    """The validation table of 'robot' or 'surface': name -> (lo, hi, lo_open, hi_open).

    Nodes declare their ROS parameters with these ranges so that the ROS
    descriptor and the core's validation can never disagree.
    """
    return {"robot": _ROBOT_RANGES, "surface": _SURFACE_RANGES}[section]
