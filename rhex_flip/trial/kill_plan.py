"""The fail-safe study's kill plan (flip_trial --kill NODE@PHASE[+RESTART_DELAY]) and the Killer that
carries it out: one controller node SIGKILLed when the flip first reaches PHASE, restarted after a delay.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

from rhex_flip.control.flip_machine import Phase
from rhex_flip.trial.graph import CONTROLLER_NODES
from rhex_flip.trial.processes import TrialError, check_alive, kill_process, start_process


# A SIGKILLed participant can leave FastDDS 2.14's shared-memory transport unable to deliver to the
# participant that replaces it, or to its peers (eProsima/Fast-DDS#5469, open): a graph whose nodes are
# killed and restarted talks over UDP on localhost alone. Seen once in CI (the restarted
# thrust_optimizer never answered); see README "Fail-safe behaviour". Seen again over UDP alone
# (2026-12-21, CI): the restarted node published (its diagnostics reached the recorder) but received
# nothing, not even /clock, for 60 s. A supervisor's answer is to restart it once more: a restarted
# node that has not answered REJOIN_RETRY after its start is killed and started again, up to
# MAX_RESTARTS times.
CRASH_SAFE_TRANSPORT = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
REJOIN_STEADY = 0.2   # [s] of sim time answered without a gap before the lost goal is sent again (CI: a goal sent
#                       at the first answer met 96 and 144 ms gaps in the answers as the graph matched)
REJOIN_RETRY = 15.0   # [s] of wall time; a restart answered in 1.5-3.8 s here (TrialSummary.kill rejoin_wall)
MAX_RESTARTS = 3


@dataclass
class KillPlan:
    """TrialOptions.kill parsed: "NODE@PHASE[+RESTART_DELAY]"."""

    node: str
    phase: Phase
    restart_delay: float | None = None

    @classmethod
    def parse(cls, text: str) -> "KillPlan":
        node, at, rest = text.partition("@")
        phase, plus, delay = rest.partition("+")
        if not at or node not in CONTROLLER_NODES:
            raise TrialError(f"--kill {text!r}: expected NODE@PHASE[+RESTART_DELAY] with NODE one of "
                             f"{', '.join(CONTROLLER_NODES)}")
        try:
            ph = Phase[phase]
        except KeyError:
            raise TrialError(f"--kill {text!r}: phase must be one of {', '.join(p.name for p in Phase)}") from None
        try:
            d = float(delay) if plus else None
        except ValueError:
            d = math.nan
        if d is not None and not 0.0 <= d <= 60.0:
            raise TrialError(f"--kill {text!r}: restart delay must be a number of seconds in [0, 60]")
        return cls(node, ph, d)


class Killer:
    """Kills and restarts one node process as its KillPlan says (none: never); the others must stay alive.

    Times t_kill and t_restart are the trial client's sim time when it happened.
    """

    def __init__(self, plan: KillPlan | None, procs: dict, commands: dict, log_dir: Path,
                 env: dict[str, str] | None = None):
        self.plan, self.procs, self.commands, self.log_dir, self.env = plan, procs, commands, log_dir, env
        self.t_kill = self.t_restart = None
        self.wall_restart = None        # time.monotonic() of the latest restart
        self.wall_first_restart = None  # ... and of the first
        self.restarts = 0
        self.rejoin_wall = None         # [s] of wall time from the first restart to the first answer after it

    @property
    def down(self) -> bool:
        return self.t_kill is not None and self.t_restart is None

    @property
    def rejoined(self) -> bool:
        """The restarted node's graph has answered a sample taken after its (latest) start."""
        return self.rejoin_wall is not None

    def steady(self, client) -> bool:
        """The restarted node's graph has answered every sample for REJOIN_STEADY since its start: all its
        inputs and its output have matched (they match one by one after a start), so a goal sent now runs."""
        return (self.rejoined and client.t_answered_run > self.t_restart
                and client.t_answered - client.t_answered_run >= REJOIN_STEADY - 1e-9)

    def check_alive(self):
        check_alive({n: p for n, p in self.procs.items() if not (self.down and n == self.plan.node)})

    def poll(self, client) -> None:
        """Kill or restart now if the plan says so; client: its phase, sim time t and t_answered (the newest
        sample the graph answered)."""
        plan = self.plan
        if plan is None:
            return
        if self.t_kill is None and client.phase == plan.phase:
            kill_process(self.procs[plan.node])
            self.t_kill = client.t
        elif self.down and plan.restart_delay is not None and client.t >= self.t_kill + plan.restart_delay:
            self._start(client)
        elif self.t_restart is not None and not self.rejoined:
            now = time.monotonic()
            if client.t_answered > self.t_restart:
                self.rejoin_wall = now - self.wall_first_restart
            elif now - self.wall_restart > REJOIN_RETRY and self.restarts < MAX_RESTARTS:
                kill_process(self.procs[plan.node])   # deaf (see CRASH_SAFE_TRANSPORT): once more
                self._start(client)

    def _start(self, client) -> None:
        self.procs[self.plan.node] = start_process(self.plan.node, self.commands[self.plan.node], self.log_dir,
                                                   append=True, env=self.env)
        self.t_restart, self.wall_restart = client.t, time.monotonic()
        self.wall_first_restart = self.wall_first_restart or self.wall_restart
        self.restarts += 1

    def record(self) -> dict | None:
        """TrialSummary.kill: what was planned and when it happened."""
        if self.plan is None:
            return None
        return dict(node=self.plan.node, phase=self.plan.phase.name, restart_delay=self.plan.restart_delay,
                    t_kill=self.t_kill, t_restart=self.t_restart, restarts=self.restarts,
                    rejoin_wall=self.rejoin_wall)
