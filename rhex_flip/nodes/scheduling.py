"""Real-time scheduling of an executable's process: SCHED_FIFO priority and CPU affinity (both off by default).

The habits of robot software (ros2_control's realtime_tools and its
controller_manager parameters `thread_priority` and `cpu_affinity`): a control
process that runs under the kernel's fixed-priority FIFO scheduler is not
preempted by ordinary processes (a recorder, a compiler, a second ROS graph),
and one pinned to a core keeps its caches and does not migrate. Both apply to
every thread of the process (the executor's and the DDS middleware's), the
ones that exist when they are applied and, by inheritance, those created
later. No rclpy here: the nodes declare SchedulingSettings, main() applies
them once the nodes exist. What they measure is in the README ("Latency").
"""
from __future__ import annotations

import contextlib
import dataclasses
import os

from rhex_flip import spec
from rhex_flip.spec import ParameterError, param

MAX_PRIORITY = 99   # Linux SCHED_FIFO priorities are 1..99


@dataclasses.dataclass(frozen=True)
class SchedulingSettings:
    """How the operating system schedules the node's process (every executable)."""

    realtime_priority: int = param(
        0, "SCHED_FIFO priority of every thread of the process (0: the default scheduler; 1-99, e.g. 50 as "
        "ros2_control's realtime_tools; needs root or CAP_SYS_NICE, else a warning and the default)", "",
        0, MAX_PRIORITY)
    cpu_affinity: tuple[int, ...] = param(
        (), "CPUs the process may run on, e.g. [1] or [0, 1] (empty: every CPU)", "", 0, 1023)

    def __post_init__(self):
        spec.validate(self)

    @property
    def cpus(self) -> frozenset[int]:
        return frozenset(self.cpu_affinity)


def for_process(settings: list[SchedulingSettings]) -> SchedulingSettings:
    """One process's settings from those of the nodes it runs: the highest priority any node asks for; the
    CPU sets that are given must agree (a process has one affinity)."""
    given = {s.cpus for s in settings if s.cpus}
    if len(given) > 1:
        listed = " and ".join(str(sorted(c)) for c in sorted(given, key=sorted))
        raise ParameterError(f"cpu_affinity: the nodes of one process ask for different CPUs ({listed}); "
                             f"give them one value")
    priority = max((s.realtime_priority for s in settings), default=0)
    affinity = next((s.cpu_affinity for s in settings if s.cpus), ())
    return SchedulingSettings(priority, affinity)


def fifo_allowed() -> bool:
    """Whether this process may ask for SCHED_FIFO (root, CAP_SYS_NICE or an rtprio limit): tried on the
    calling thread, which gets its scheduler back at once."""
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, *before)
        return True
    except OSError:
        return False


def caveat(settings: SchedulingSettings) -> str:
    """What measured badly ("" : nothing known): SCHED_FIFO on a single CPU. FIFO threads of one priority take
    no turns, so the executor's thread and the middleware's wait on each other: flip_controller so pinned
    answered 500 of 29 990 samples in latency_bench (README, "Latency")."""
    if settings.realtime_priority and len(settings.cpus) == 1:
        return (f"realtime_priority {settings.realtime_priority} with cpu_affinity {list(settings.cpu_affinity)}: "
                f"SCHED_FIFO threads on one CPU starve each other (measured: most samples unanswered); give "
                f"the process two CPUs or no affinity")
    return ""


# FastDDS's asynchronous writer thread: it busy-waits once a shared-memory peer is gone (a trial process
# killed; measured at 95 % of a core). Under SCHED_FIFO it never yields to the executor's thread of the same
# priority, which then never runs again: the node stopped answering and outlived its trial. It stays on the
# default scheduler (the executor's thread publishes; this thread only hands the samples on).
BUSY_WAITING_THREADS = ("dds.asyn",)


def busy_waiting(pid: int, tid: int) -> bool:
    """Whether the thread is one of BUSY_WAITING_THREADS (by its name; a thread that ended: False)."""
    try:
        with open(f"/proc/{pid}/task/{tid}/comm") as f:
            return f.read().startswith(BUSY_WAITING_THREADS)
    except OSError:
        return False


def _threads(pid: int) -> list[int]:
    try:
        return sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
    except OSError:   # no procfs: the calling thread alone
        return [0]


def apply(settings: SchedulingSettings, pid: int | None = None) -> list[str]:
    """Apply the settings to every thread of the process (default: this one); returns what could not be done
    (empty: all done). Unset settings leave the scheduler alone."""
    pid = os.getpid() if pid is None else pid
    problems = []
    cpus = settings.cpus
    if cpus:
        available = os.sched_getaffinity(pid)
        if not cpus <= available:
            problems.append(f"cpu_affinity {list(settings.cpu_affinity)}: CPU(s) "
                            f"{sorted(cpus - available)} not available (this machine: {sorted(available)})")
        else:
            for tid in _threads(pid):
                try:
                    os.sched_setaffinity(tid, cpus)
                except OSError as exc:
                    problems.append(f"cpu_affinity {list(settings.cpu_affinity)} on thread {tid}: {exc.strerror}")
                    break
    if settings.realtime_priority:
        param_ = os.sched_param(settings.realtime_priority)
        for tid in _threads(pid):
            if busy_waiting(pid, tid):
                continue
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param_)
            except OSError as exc:
                problems.append(f"realtime_priority {settings.realtime_priority} (SCHED_FIFO): {exc.strerror} "
                                f"(run as root, or grant CAP_SYS_NICE / an rtprio limit in "
                                f"/etc/security/limits.conf); the default scheduler stays")
                break
    return problems


def describe(pid: int | None = None) -> str:
    """The scheduling the process's threads have now, e.g. 'SCHED_FIFO 50 on CPUs [1] (12 threads)' (the
    BUSY_WAITING_THREADS apart)."""
    pid = os.getpid() if pid is None else pid
    threads = _threads(pid)
    kinds, left = set(), 0
    for tid in threads:
        if busy_waiting(pid, tid):
            left += 1
            continue
        try:
            policy, prio = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
        except OSError:
            continue
        kinds.add(f"SCHED_FIFO {prio}" if policy == os.SCHED_FIFO else
                  "SCHED_OTHER" if policy == os.SCHED_OTHER else f"policy {policy} {prio}")
    cpus = sorted(os.sched_getaffinity(pid))
    aside = f"; {left} busy-waiting middleware thread(s) on the default scheduler" if left else ""
    return f"{', '.join(sorted(kinds))} on CPUs {cpus} ({len(threads)} threads{aside})"


def release(cpus: frozenset[int] | set[int] | None = None) -> None:
    """Every thread of this process back on the default scheduler (and on `cpus`, if given).

    Called before a FIFO process tears down: a middleware thread that busy-waits during teardown (FastDDS's
    asynchronous writer, once a shared-memory peer was killed: measured at 95 % of a core) never yields to a
    thread of its own FIFO priority, so the main thread that would end the process starved, and the process
    outlived its trial, holding a CPU."""
    for tid in _threads(os.getpid()):
        with contextlib.suppress(OSError):
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            if cpus:
                os.sched_setaffinity(tid, cpus)


@contextlib.contextmanager
def scheduled(settings: SchedulingSettings):
    """Apply the settings to this process for the block (yields what could not be done), then give its
    threads back the default scheduler and the CPUs it had."""
    cpus = os.sched_getaffinity(0)
    try:
        yield apply(settings)
    finally:
        if settings.realtime_priority or settings.cpus:
            release(cpus)
