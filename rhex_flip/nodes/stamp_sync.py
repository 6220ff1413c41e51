"""Pairs messages of several topics by header stamp (no rclpy: testable alone).

The suite's loop is a chain (IMU + joint states -> attitude -> contacts ->
torque -> duty) across processes, and DDS does not order messages across
topics. A node therefore handles sample k only once every input holding
stamp k has arrived: deterministic in lockstep simulation. On the robot, or
when an input is lost, it falls back to the newest message after max_wait.
"""
from __future__ import annotations

from collections import deque
from typing import Callable


class StampSync:
    """Calls on_ready({name: msg}) once per stamp of the primary input."""

    def __init__(self, primary: str, secondaries: list[str], on_ready: Callable[[dict, bool], None],
                 max_wait_ns: int = 5_000_000, depth: int = 8):
        self.primary = primary
        self.secondaries = list(secondaries)
        self.on_ready = on_ready
        self.max_wait_ns = max_wait_ns
        self._buf = {n: deque(maxlen=depth) for n in self.secondaries}
        self._pending = None          # (stamp, msg, arrival time)
        self.inexact = 0              # samples handled with a non-matching secondary

    def put(self, name: str, stamp_ns: int, msg, now_ns: int) -> None:
        if name == self.primary:
            if self._pending is not None:  # a newer primary supersedes a stuck one
                self._fire(force=True)
            self._pending = (stamp_ns, msg, now_ns)
        else:
            self._buf[name].append((stamp_ns, msg))
        self._try()

    def poll(self, now_ns: int) -> None:
        """Call from a wall-clock timer: handles a sample whose inputs did not all come."""
        if self._pending is not None and now_ns - self._pending[2] > self.max_wait_ns:
            self._fire(force=True)

    def _match(self, name: str, stamp: int):
        buf = self._buf[name]
        for s, m in reversed(buf):
            if s == stamp:
                return m, True
        if buf and buf[-1][0] > stamp:  # the matching one was lost: newer data exists
            return buf[-1][1], False
        return None, False

    def _try(self) -> None:
        if self._pending is None:
            return
        stamp = self._pending[0]
        for n in self.secondaries:
            m, _ = self._match(n, stamp)
            if m is None:
                return
        self._fire(force=False)

    def _fire(self, force: bool) -> None:
        stamp, msg, _ = self._pending
        self._pending = None
        out, exact = {self.primary: msg}, True
        for n in self.secondaries:
            m, ok = self._match(n, stamp)
            if m is None and self._buf[n]:
                m, ok = self._buf[n][-1][1], False
            out[n] = m
            exact = exact and ok
        if not exact:
            self.inexact += 1
        self.on_ready(out, exact)


class StampedHistory:
    """The last few values of a slow input (e.g. battery), looked up by stamp.

    latest_before(k) is the newest value stamped strictly before sample k: in
    lockstep it has surely arrived, so the choice does not depend on delivery
    order; on the robot it is at most one battery period old.
    """

    def __init__(self, depth: int = 8):
        self._items: deque = deque(maxlen=depth)

    def put(self, stamp_ns: int, value) -> None:
        self._items.append((stamp_ns, value))

    def latest_before(self, stamp_ns: int):
        """(stamp, value) newest before stamp_ns, else the newest of all, else None."""
        for s, v in reversed(self._items):
            if s < stamp_ns:
                return s, v
        return self._items[-1] if self._items else None


class StampOrder:
    """Refuses a sample out of line with the stamps accepted so far, and follows a clock that jumped.

    A node whose core integrates or filters over time must not be fed an
    out-of-order or repeated sample: accept() says whether to use it (a
    repeat of the sample just answered: LastAnswer). In line is after the
    newest accepted stamp (or, not strict, at it) and at most max_gap later.
    A sample out of line is refused; but confirm of them in a row, each in
    line with the one before, are a new timeline (a sim reset, a restarted
    /clock or bag replay, a sensor that paused): the last of them is accepted
    with `jumped` set, and the node restarts what depends on the time since
    the last sample. So one stray stamp, in the past or far in the future,
    costs that sample alone.
    """

    def __init__(self, strict: bool = True, confirm: int = 5, max_gap_ns: int = 1_000_000_000):
        self.strict = strict
        self.confirm = confirm          # [samples] 5: 10 ms at 500 Hz
        self.max_gap_ns = max_gap_ns    # [ns] a forward step longer than this is out of line
        self.last: int | None = None
        self.jumped = False             # the last accept() started a new timeline
        self.jumps = 0
        self.refusing = 0               # samples refused in a row (the node drops everything meanwhile)
        self._run = 0                   # out-of-line samples in a row, in line among themselves
        self._run_last: int | None = None

    def _in_line(self, stamp_ns: int, last: int | None, any_gap: bool = False) -> bool:
        if last is None:
            return True
        after = stamp_ns > last if self.strict else stamp_ns >= last
        return after and (any_gap or stamp_ns - last <= self.max_gap_ns)

    def accept(self, stamp_ns: int, any_gap: bool = False) -> bool:
        """any_gap: a step forward of any length is in line (the input was silent: its gap is no stray
        stamp's)."""
        self.jumped = False
        if not self._in_line(stamp_ns, self.last, any_gap):
            self._run = self._run + 1 if self._run and self._in_line(stamp_ns, self._run_last) else 1
            self._run_last = stamp_ns
            if self._run < self.confirm:
                self.refusing += 1
                return False
            self.jumped = True
            self.jumps += 1
        self._run, self._run_last, self.refusing = 0, None, 0
        self.last = stamp_ns
        return True


class LastAnswer:
    """A node's last answer, published again when the sample it answered is offered again.

    A lockstep simulator re-offers a sample nobody answered while the graph
    comes up. A node that did answer it (the answer was lost further down the
    chain) answers again, unchanged: processing it twice would integrate it
    twice, and dropping it as out of order leaves the loop waiting for ever.
    """

    def __init__(self):
        self.stamp_ns: int | None = None
        self._out: tuple = ()

    def keep(self, stamp_ns: int, *published) -> None:
        """Remember the (publisher, message) pairs just published for sample stamp_ns."""
        self.stamp_ns, self._out = stamp_ns, published

    def repeat(self, stamp_ns: int) -> bool:
        """If stamp_ns is the sample answered last, publish that answer again and say so."""
        if stamp_ns != self.stamp_ns:
            return False
        for publisher, msg in self._out:
            publisher.publish(msg)
        return True
