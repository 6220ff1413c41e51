"""Input checks for the model core: one typed error that names the bad input.

The controller calls the core every 2 ms with measured values; a NaN, an
array of the wrong shape or a value outside its physical range must stop at
the door with a message naming it, not surface later as a NaN torque.
"""
from __future__ import annotations

import math

import numpy as np

from .params import RobotParams, SurfaceParams


class ModelInputError(ValueError):
    """A state, array or parameter handed to the model core is malformed or out of range."""


def scalar(name: str, value, lo: float = -math.inf, hi: float = math.inf) -> float:
    """``value`` as a finite float in [lo, hi], else ModelInputError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelInputError(f"input '{name}' = {value!r} is not a number") from None
    if not (lo <= v <= hi):  # also false for NaN
        why = "is NaN" if v != v else f"is outside the allowed range [{lo}, {hi}]"
        raise ModelInputError(f"input '{name}' = {value!r} {why}")
    return v


def vector(name: str, value, n: int = 3, lo: float = -math.inf, hi: float = math.inf) -> np.ndarray:
    """``value`` as a finite float array of shape (n,) within [lo, hi], else ModelInputError."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        a = value
    else:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ModelInputError(f"input '{name}' = {value!r} is not an array of numbers") from None
    if a.shape != (n,):
        raise ModelInputError(f"input '{name}' has shape {a.shape}, expected ({n},)")
    for x in a.tolist():
        if not (lo <= x <= hi) or x - x != 0.0:  # NaN fails both; x - x is NaN for +-Inf
            bad = "contains NaN or Inf" if not np.isfinite(a).all() else f"is outside the allowed range [{lo}, {hi}]"
            raise ModelInputError(f"input '{name}' = {a.tolist()} {bad}")
    return a


def params(robot, surface=None) -> None:
    """Reject objects that are not validated RobotParams / SurfaceParams."""
    if not isinstance(robot, RobotParams):
        raise ModelInputError(f"input 'robot' must be a RobotParams (params.load_robot), got {type(robot).__name__}")
    if surface is not None and not isinstance(surface, SurfaceParams):
        raise ModelInputError(
            f"input 'surface' must be a SurfaceParams (params.load_surface), got {type(surface).__name__}")
