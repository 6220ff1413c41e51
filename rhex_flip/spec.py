"""One spec per configuration: unit, range, choices and description on each config field (no ROS).

Every configuration of the suite (robot, surface, sim, faults, the state
machine, the thrust policy, the estimators, the open-loop sweep, the nodes'
own settings) is a dataclass whose fields carry a Spec in their metadata, as
generate_parameter_library's YAML does for ros2_controllers:

    kp: float = param(20.0, "leg PD stiffness per motor", "N m/rad", 0.0, 200.0, name="leg_kp")

The dataclass validates itself in __post_init__ with validate(self), so the
core (e.g. the closed loop) and the nodes (rhex_flip.nodes.base.declare_config,
which declares the ROS parameters from the same specs) refuse the same values
with the same ParameterError naming the parameter and its range. Model inputs
(states, arrays) are checked with check() / vector() and the same error.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

INF = math.inf


class ParameterError(ValueError):
    """A parameter or a model input is missing, malformed or out of its allowed range."""


@dataclass(frozen=True)
class Spec:
    """What one config field means and which values it takes."""

    doc: str                  # what it is and what goes wrong if it is wrong
    unit: str = ""            # SI unit ("" for none); "-" for a ratio
    lo: float | None = None   # allowed range; None: unbounded that side
    hi: float | None = None
    lo_open: bool = False     # the bound itself is refused
    hi_open: bool = False
    choices: tuple = ()       # strings: the allowed values
    size: int | None = None   # vectors: the number of items, each within [lo, hi]
    items: str = ""           # vectors: what the items are ("rear, middle, front")
    name: str | None = None   # the ROS parameter name when it is not the field's
    declared: bool = True     # False: validated in the core but not a node parameter

    def ros_name(self, field_name: str) -> str:
        return self.name or field_name

    @property
    def interval(self) -> str:
        lo = -INF if self.lo is None else self.lo
        hi = INF if self.hi is None else self.hi
        return interval(lo, hi, self.lo_open, self.hi_open)

    @property
    def bounded(self) -> bool:
        return self.lo is not None or self.hi is not None

    def description(self) -> str:
        """The ROS descriptor's text: '[unit] doc', with an open bound or the choices spelled out."""
        text = f"[{self.unit}] {self.doc}" if self.unit else self.doc
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        elif self.bounded and (self.lo_open or self.hi_open):
            text += f" (allowed: {self.interval})"
        return text


def spec(doc: str, unit: str = "", lo=None, hi=None, **kw) -> dict:
    """Field metadata holding a Spec: ``field(..., metadata=spec(...))``."""
    return {"spec": Spec(doc, unit, lo, hi, **kw)}


def param(default, doc: str, unit: str = "", lo=None, hi=None, **kw):
    """A dataclass field with a default and a Spec."""
    return dataclasses.field(default=default, metadata=spec(doc, unit, lo, hi, **kw))


def required(doc: str, unit: str = "", lo=None, hi=None, **kw):
    """A dataclass field without a default (the value comes from a parameter file) and a Spec."""
    return dataclasses.field(metadata=spec(doc, unit, lo, hi, **kw))


def interval(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> str:
    return f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


def check(name: str, value, lo: float = -INF, hi: float = INF, *, lo_open: bool = False, hi_open: bool = False,
          finite: bool = False, what: str = "input") -> float:
    """``value`` as a float within its range, else ParameterError naming ``what`` ``name`` and the range.

    NaN is always refused; +-Inf only where the range holds it (finite: never).
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} '{name}' = {value!r} is not a number") from None
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if below or above or v != v or (finite and v - v != 0.0):  # v - v is NaN for +-Inf
        if lo == -INF and hi == INF:
            why = "is NaN" if v != v else "is not finite"
        else:
            why = f"is outside the allowed range {interval(lo, hi, lo_open, hi_open)}"
        raise ParameterError(f"{what} '{name}' = {value!r} {why}")
    return v


def all_finite(*groups) -> bool:
    """Every value of every group (numbers, or sequences and arrays of them) is finite: the nodes check each
    message, and np.all(np.isfinite(...)) costs ~5 us a call on a handful of values."""
    for g in groups:
        if isinstance(g, (int, float)):
            if not math.isfinite(g):
                return False
        elif not all(map(math.isfinite, g.tolist() if isinstance(g, np.ndarray) else g)):
            return False
    return True


def vector(name: str, value, n: int = 3, lo: float = -INF, hi: float = INF) -> np.ndarray:
    """``value`` as a finite float array of shape (n,) within [lo, hi], else ParameterError (model inputs)."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        a = value
    else:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"input '{name}' = {value!r} is not an array of numbers") from None
    if a.shape != (n,):
        raise ParameterError(f"input '{name}' has shape {a.shape}, expected ({n},)")
    for x in a.tolist():
        if not (lo <= x <= hi) or x - x != 0.0:  # NaN fails both; x - x is NaN for +-Inf
            bad = "contains NaN or Inf" if not np.isfinite(a).all() else f"is outside the allowed range [{lo}, {hi}]"
            raise ParameterError(f"input '{name}' = {a.tolist()} {bad}")
    return a


# -- configs -------------------------------------------------------------------------------------------
def specs(cls) -> dict:
    """field name -> Spec of a config class (or instance), in field order; fields without a Spec are left out."""
    return {name: s for name, s, _ in _table(cls if isinstance(cls, type) else type(cls))}


@functools.lru_cache(maxsize=None)
def _table(cls) -> tuple:
    return tuple((f.name, f.metadata["spec"], _kind(f)) for f in dataclasses.fields(cls) if "spec" in f.metadata)


def _kind(f) -> str:
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    if t.startswith(("tuple[int", "list[int")):
        return "int_list"
    if t.startswith(("tuple", "list")):
        return "vector"
    return {"bool": "bool", "int": "int", "str": "str"}.get(t, "float")


def kind(cls, field_name: str) -> str:
    """'bool', 'int', 'float', 'str', 'vector' (size numbers) or 'int_list' (any number of integers): the
    field's type from its annotation."""
    return next(k for name, _, k in _table(cls) if name == field_name)


def prefix_of(cls) -> str:
    """The ROS name prefix of a config's parameters (its PREFIX class attribute, e.g. 'robot.')."""
    return getattr(cls, "PREFIX", "")


def full_name(cls, field_name: str, prefix: str | None = None) -> str:
    return (prefix_of(cls) if prefix is None else prefix) + specs(cls)[field_name].ros_name(field_name)


def check_field(cls, field_name: str, value, prefix: str | None = None):
    """One field's value, coerced to its type, or ParameterError naming the parameter and its range."""
    s = specs(cls)[field_name]
    return _check_value(s, kind(cls, field_name), full_name(cls, field_name, prefix), value)


def _check_value(s: Spec, k: str, name: str, value):
    lo = -INF if s.lo is None else s.lo
    hi = INF if s.hi is None else s.hi
    rng = dict(lo_open=s.lo_open, hi_open=s.hi_open, finite=True, what="parameter")
    if k == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"parameter '{name}' = {value!r} must be true or false")
        return bool(value)
    if k == "str":
        if not isinstance(value, str) or (s.choices and value not in s.choices):
            allowed = f"one of {', '.join(s.choices)}" if s.choices else "a string"
            raise ParameterError(f"parameter '{name}' = {value!r} must be {allowed}")
        return value
    if k == "vector":
        if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != s.size:
            what = f" ({s.items})" if s.items else ""
            raise ParameterError(f"parameter '{name}' = {value!r} must be a list of {s.size} numbers{what}")
        return tuple(check(f"{name}[{i}]", v, lo, hi, **rng) for i, v in enumerate(value))
    if k == "int_list":
        if not isinstance(value, (list, tuple, np.ndarray)):
            raise ParameterError(f"parameter '{name}' = {value!r} must be a list of integers")
        return tuple(_check_value(s, "int", f"{name}[{i}]", v) for i, v in enumerate(value))
    v = check(name, value, lo, hi, **rng)
    if k == "int":
        if v != int(v):
            raise ParameterError(f"parameter '{name}' = {value!r} must be an integer")
        return int(v)
    return v


def validate(config) -> None:
    """Check and coerce every specced field of a (frozen) config instance in place; for __post_init__."""
    cls = type(config)
    prefix = prefix_of(cls)
    for name, s, k in _table(cls):
        object.__setattr__(config, name, _check_value(s, k, prefix + s.ros_name(name), getattr(config, name)))


def check_keys(cls, values: dict, section: str) -> None:
    """Keys that are no specced field are refused; so are missing ones of the fields without a default."""
    names = set(specs(cls))
    unknown = sorted(set(values) - names)
    if unknown:
        raise ParameterError(f"unknown {section} parameter(s): {', '.join(unknown)}")
    needed = {f.name for f in dataclasses.fields(cls) if f.name in names
              and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    missing = sorted(needed - set(values))
    if missing:
        raise ParameterError(f"missing {section} parameter(s): {', '.join(missing)}")


def markdown_table(*classes) -> str:
    """A Markdown table of configs' node parameters: name, default, unit, range or choices, description."""
    rows = ["| parameter | default | unit | allowed | description |", "|---|---|---|---|---|"]
    for cls in classes:
        defaults = {f.name: f.default for f in dataclasses.fields(cls)}
        for field_name, s in specs(cls).items():
            if not s.declared:
                continue
            d = defaults[field_name]
            default = "" if d is dataclasses.MISSING else f"`{list(d) if isinstance(d, tuple) else d}`"
            allowed = ", ".join(s.choices) if s.choices else (s.interval if s.bounded else "")
            doc = s.doc.replace("|", "\\|")
            rows.append(f"| `{full_name(cls, field_name)}` | {default} | {s.unit} | {allowed} | {doc} |")
    return "\n".join(rows)
