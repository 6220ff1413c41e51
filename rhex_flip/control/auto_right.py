"""Autonomous self-righting: start the flip without a goal once the robot has lain on its back at rest.

Recovery controllers of today's legged robots trigger themselves; the paper's
is started by an operator. AutoRight decides, sample by sample, when the
thrust_optimizer starts an attempt as if a self_right goal had come:

- only while the start gate would let a goal start (lying on its back, flat,
  at rest: control/start_gate.py), continuously for `auto_right_delay`, so a
  robot that is upright, on its side or moving is never flipped;
- never while an attempt runs; after one ends, only once the robot has been
  at rest for the delay again, counted from the end;
- at most `auto_right_attempts` in a row that do not right the robot (a
  persistent fault must not loop); the count restarts once the robot is seen
  off its back (righted by hand, or a flip that landed).

A goal always takes precedence: it starts at once, whatever the delay.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from rhex_flip.spec import param, validate


@dataclass(frozen=True)
class AutoRightConfig:
    """thrust_optimizer's auto_right* parameters."""

    enabled: bool = param(False, "start the flip without a goal once the robot has lain on its back at rest for "
                          "auto_right_delay (a self_right goal still works and takes precedence)", name="auto_right")
    delay: float = param(2.0, "on its back, flat and at rest this long (after an attempt: counted from its end) "
                         "before an autonomous start", "s", 0.0, 600.0, name="auto_right_delay")
    attempts: int = param(3, "autonomous attempts in a row that do not right the robot; then only a goal, or "
                          "the robot seen off its back, starts again", "", 1, 100, name="auto_right_attempts")

    def __post_init__(self):
        validate(self)


class AutoRight:
    """update() once per sample; says when to start an attempt. ended() when an attempt has ended."""

    def __init__(self, config: AutoRightConfig = AutoRightConfig()):
        self.cfg = config
        self.ready_since: float | None = None   # [s] since when the gate allows a start, continuously
        self.t_end = -math.inf                   # [s] the last attempt's end
        self.tried = 0                           # autonomous attempts since the robot was last off its back

    def update(self, t: float, on_back: bool, at_rest: bool, busy: bool) -> bool:
        """t [s]; on_back: the gate's lying-on-its-back test; at_rest: its rest test; busy: an attempt runs
        (a goal's or an autonomous one). True: start an autonomous attempt now."""
        if not on_back:
            self.tried = 0
        if busy or not (on_back and at_rest) or t < self.t_end:
            self.ready_since = None
            return False
        if self.ready_since is None:
            self.ready_since = t
        if not self.cfg.enabled or self.tried >= self.cfg.attempts or t - self.ready_since < self.cfg.delay:
            return False
        self.tried += 1
        self.ready_since = None
        return True

    def ended(self, t: float, success: bool) -> None:
        """An attempt (autonomous or a goal's) ended at t: the delay counts anew from here."""
        self.t_end, self.ready_since = t, None
        if success:
            self.tried = 0

    @property
    def exhausted(self) -> bool:
        return self.cfg.enabled and self.tried >= self.cfg.attempts
