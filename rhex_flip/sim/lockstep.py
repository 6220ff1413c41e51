"""The lockstep protocol of the simulated hardware: when the simulator may step on sim time.

In lockstep the simulator publishes a sample, waits for the duty that answers
it (same stamp), then steps: deterministic on a loaded machine. Besides, it
pauses once the first sample from pause_at on that awaits an answer is out (a
trial sends its goal once the controller has answered it; a sample whose IMU
message was dropped gets no answer, so the pause waits for the next one),
holds while a follower (a recorder that must miss nothing) is more than
follower_window behind, and steps on without an answer after answer_timeout
of wall time once the controller has answered at least once (before that,
the graph is not up yet: the sample is offered again). The node (rhex_sim)
asks this object what to do; times are sim seconds, wall times seconds of a
monotonic clock.
"""
from __future__ import annotations

import enum
import math


class Action(enum.Enum):
    NONE = "none"
    STEP = "step"             # step the simulator on
    REPUBLISH = "republish"   # offer the last released sample again
    PUBLISH = "publish"       # publish the current sample; step on if it awaits no answer
    PAUSE = "pause"           # stop before the next step until start()
    HOLD = "hold"             # stop until the follower catches up


class Lockstep:
    def __init__(self, answer_timeout: float, follower_window: float = 0.0, pause_at: float = 0.0,
                 running: bool = True):
        self.answer_timeout = answer_timeout
        self.follower_window = follower_window   # 0: no follower
        self.pause_at = pause_at                 # [s] 0: never
        self.running = running
        self.awaited: int | None = None          # stamp [ns] of the released sample whose answer is awaited
        self.answered = True
        self.ever_answered = False
        self.held = False
        self.follower_t = -math.inf              # [s] newest stamp the follower has seen
        self.released_t = -math.inf              # [s] sim time of the newest released sample
        self.released_awaits = False             # ... and whether an answer to it is awaited
        self.published_wall = None               # [s] wall time of the last publication

    def released(self, released_t: float | None, awaited: int | None, wall: float) -> bool:
        """A sample was published: the newest released sample's time (None: none released) and the stamp
        whose answer is awaited (None: no IMU went out, nothing will answer). Returns whether one is awaited."""
        if released_t is not None:
            self.released_t = released_t
            self.released_awaits = awaited is not None
        self.awaited = awaited
        self.answered = awaited is None
        self.published_wall = wall
        return awaited is not None

    def offered_again(self, wall: float) -> None:
        self.published_wall = wall

    def answer(self, stamp: int) -> bool:
        """A duty stamped `stamp` arrived: True if it answers the awaited sample (step on)."""
        if self.answered or stamp != self.awaited:
            return False
        self.answered = self.ever_answered = True
        return True

    def before_step(self, sim_time: float) -> Action:
        """PAUSE once a sample from pause_at on that awaits an answer is out (with sensor latency: released,
        some steps later), HOLD while the follower lags, else STEP."""
        if self.pause_at > 0.0 and self.released_t >= self.pause_at - 1e-9 and self.released_awaits:
            self.pause_at = 0.0
            self.running = False
            return Action.PAUSE
        if self.follower_behind(sim_time):
            self.held = True
            return Action.HOLD
        return Action.STEP

    def follower_behind(self, sim_time: float) -> bool:
        return self.follower_window > 0.0 and sim_time - self.follower_t > self.follower_window

    def follower(self, follower_t: float, sim_time: float) -> Action:
        """The follower reports the stamp it has reached: STEP if that releases a hold."""
        self.follower_t = follower_t
        if self.held and not self.follower_behind(sim_time):
            self.held = False
            return Action.STEP
        return Action.NONE

    def start(self) -> Action:
        """rhex_sim/start: run. STEP if paused after an answer, else PUBLISH (the paused sample, or the first);
        a start that overtook the pause cancels the pause."""
        if self.running:
            self.pause_at = 0.0
            return Action.NONE
        self.running = True
        if self.answered and self.published_wall is not None:
            return Action.STEP
        return Action.PUBLISH

    def timeout(self, wall: float) -> Action:
        """Called periodically: STEP on when the awaited answer is answer_timeout late (REPUBLISH while the
        controller has never answered)."""
        if not self.running or self.held or self.answered or self.published_wall is None:
            return Action.NONE
        if wall - self.published_wall < self.answer_timeout:
            return Action.NONE
        return Action.STEP if self.ever_answered else Action.REPUBLISH

    def describe(self, sim_time: float, wall: float) -> str:
        """What the simulator is waiting for, in words (its diagnostics: a stalled trial says why)."""
        if not self.running:
            return f"paused at t = {sim_time:.3f} s until rhex_sim/start"
        if self.held:
            return (f"held at t = {sim_time:.3f} s: the follower has reached t = {self.follower_t:.3f} s, more than "
                    f"{self.follower_window:g} s behind")
        if not self.answered and self.published_wall is not None:
            return (f"awaiting the answer to the sample at t = {self.released_t:.3f} s for "
                    f"{wall - self.published_wall:.1f} s of wall time")
        return f"stepping at t = {sim_time:.3f} s"

    def reset(self) -> None:
        """The simulator was reset: nothing released yet, the controller must answer anew."""
        self.released_t = -math.inf
        self.released_awaits = False
        self.ever_answered = False


class FollowerPace:
    """The follower's side: which sample stamps it reports to the simulator (rhex_sim/follower).

    Every `every`-th sample it receives is reported at once (pacing costs one
    message per `every` samples), and refresh(), called on a wall-clock timer,
    reports the newest sample if it is not reported yet: a follower that lost
    the samples after the last paced one would otherwise leave the simulator
    held for ever, each waiting for the other.
    """

    def __init__(self, every: int = 5):
        self.every = every
        self.received = 0
        self.newest = None      # (stamp [ns], what to report: e.g. its header) of the newest sample
        self.reported = None    # the last reported stamp [ns]

    def sample(self, stamp_ns: int, report=None):
        """A sample arrived (report: what to send for it; default its stamp): that to send now, or None."""
        self.received += 1
        self.newest = (stamp_ns, stamp_ns if report is None else report)
        return self._report() if self.received % self.every == 0 else None

    def refresh(self):
        """What to send for the newest sample if it has not been reported, else None."""
        return self._report() if self.newest is not None and self.newest[0] != self.reported else None

    def _report(self):
        self.reported = self.newest[0]
        return self.newest[1]
