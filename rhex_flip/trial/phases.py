"""The flip's phases in a trial bag: their runs, the flip's start, and the thrust shading of a time plot.

Shared by the report's figures and the animation, so that both shade the same
thrusts in the same colours and measure time from the same start.
"""
from __future__ import annotations

import numpy as np
from rhex_flip_msgs.msg import FlipState

from rhex_flip.trial.bag_io import Trial

PHASE_NAMES = {getattr(FlipState, n): n for n in dir(FlipState) if n.isupper() and n != "SLOT_TYPES"}
THRUST_COLORS = {FlipState.THRUST_I: "tab:orange", FlipState.THRUST_II: "gold", FlipState.FALLBACK: "tab:purple"}


def phase_runs(trial: Trial) -> list[tuple[float, float, int]]:
    """(start, end, phase) of each run of one FlipState phase [s since the bag start].

    A run lasts until the next phase's first message; the last one until the bag's end.
    """
    flip = trial.get("rhex/flip_state")
    if flip is None:
        return []
    t, phase = flip["t"], flip["phase"].astype(int)
    first = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    ends = np.r_[t[first[1:]], max(trial.duration, t[-1])]
    return [(float(t[i]), float(e), int(phase[i])) for i, e in zip(first, ends)]


def flip_start(runs) -> float | None:
    """Time of the first phase after IDLE (the goal's acceptance), None if the flip never started."""
    return next((s for s, _, p in runs if p != FlipState.IDLE), None)


def shade_thrusts(ax, runs, origin: float) -> None:
    """Shade the thrust phases of a plot whose time axis starts at origin [s in the bag]."""
    for start, end, phase in runs:
        if phase in THRUST_COLORS:
            ax.axvspan(start - origin, end - origin, color=THRUST_COLORS[phase], alpha=0.18, lw=0)
