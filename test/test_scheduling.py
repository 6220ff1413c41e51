"""Real-time scheduling of an executable's process (realtime_priority, cpu_affinity): parsing, one process's
settings from its nodes', and what an installed executable does with them."""
import json
import os
import subprocess
import sys
import textwrap
import time

import pytest

from rhex_flip.nodes.scheduling import (SchedulingSettings, apply, busy_waiting, caveat, fifo_allowed,
                                        for_process)
from rhex_flip.spec import ParameterError
from rhex_flip.trial.processes import executable

CPUS = sorted(os.sched_getaffinity(0))


def _can_use_fifo() -> bool:
    """Whether this process may ask for SCHED_FIFO (root or CAP_SYS_NICE), tried in a child."""
    code = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_whether_fifo_is_allowed_is_found_without_keeping_it():
    assert fifo_allowed() == _can_use_fifo()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.parametrize("cpus", [[-1], [1.5], "1"])
def test_a_cpu_list_that_is_not_one_is_refused_naming_the_parameter(cpus):
    with pytest.raises(ParameterError, match="cpu_affinity"):
        SchedulingSettings(cpu_affinity=cpus)


@pytest.mark.parametrize("priority", [-1, 100])
def test_a_priority_outside_1_to_99_is_refused_naming_the_parameter(priority):
    with pytest.raises(ParameterError, match=r"realtime_priority.*\[0, 99\]"):
        SchedulingSettings(realtime_priority=priority)


def test_a_process_takes_the_highest_priority_and_the_one_cpu_set_its_nodes_ask_for():
    s = for_process([SchedulingSettings(0, ()), SchedulingSettings(40, (1,)), SchedulingSettings(20, [1])])
    assert (s.realtime_priority, s.cpus) == (40, {1})
    assert for_process([SchedulingSettings()]) == SchedulingSettings()
    with pytest.raises(ParameterError, match="different CPUs"):
        for_process([SchedulingSettings(cpu_affinity=[0]), SchedulingSettings(cpu_affinity=[1])])


def test_fifo_on_a_single_cpu_is_warned_of_as_measured():
    assert "starve" in caveat(SchedulingSettings(50, [1]))
    assert caveat(SchedulingSettings(50, [0, 1])) == caveat(SchedulingSettings(0, [1])) == ""


def test_unset_settings_leave_the_scheduler_alone():
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0))
    assert apply(SchedulingSettings()) == []
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before


def test_a_cpu_the_machine_lacks_is_reported_not_applied():
    missing = max(CPUS) + 1
    before = os.sched_getaffinity(0)
    problems = apply(SchedulingSettings(cpu_affinity=[missing]))
    assert len(problems) == 1 and f"[{missing}]" in problems[0]
    assert os.sched_getaffinity(0) == before


def test_every_thread_of_the_process_is_scheduled_also_those_started_later():
    """In a child process (the test's own stays as it is): threads before and after apply()."""
    code = textwrap.dedent(f"""
        import json, os, threading
        from rhex_flip.nodes.scheduling import SchedulingSettings, apply
        done = threading.Event()
        before = [threading.Thread(target=done.wait) for _ in range(3)]
        [t.start() for t in before]
        problems = apply(SchedulingSettings(realtime_priority=7, cpu_affinity=[{CPUS[-1]}]))
        after = threading.Thread(target=done.wait); after.start()
        seen = set()
        for tid in os.listdir("/proc/self/task"):
            tid = int(tid)
            seen.add((os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority,
                      tuple(sorted(os.sched_getaffinity(tid)))))
        done.set()
        print(json.dumps(dict(threads=len(os.listdir("/proc/self/task")), seen=sorted(seen), problems=problems)))
    """)
    out = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                    check=True).stdout)
    assert out["threads"] >= 5   # the four started here, and any numpy started
    if _can_use_fifo():
        assert out["seen"] == [[os.SCHED_FIFO, 7, [CPUS[-1]]]] and out["problems"] == []
    else:   # refused: said, with the fix, and the affinity still applied
        assert out["seen"] == [[os.SCHED_OTHER, 0, [CPUS[-1]]]] and "CAP_SYS_NICE" in out["problems"][0]


def _thread_scheduling(pid: int) -> set:
    """The (policy, priority, CPUs) of the process's threads, FastDDS's busy-waiting writer thread apart (it
    stays on the default scheduler: scheduling.BUSY_WAITING_THREADS)."""
    out = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            if busy_waiting(pid, int(tid)):
                assert os.sched_getscheduler(int(tid)) == os.SCHED_OTHER
                continue
            out.add((os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority,
                     tuple(sorted(os.sched_getaffinity(int(tid))))))
        except OSError:   # a thread that ended meanwhile
            pass
    return out


def _start(name, *params):
    args = [str(executable(name)), "--ros-args"] + [a for p in params for a in ("-p", p)]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("name", ["duty_mapper", "flip_controller"])
def test_an_installed_executable_runs_every_thread_as_its_parameters_ask(name):
    if not _can_use_fifo():
        pytest.skip("SCHED_FIFO needs root or CAP_SYS_NICE here")
    proc = _start(name, "realtime_priority:=11", f"cpu_affinity:=[{CPUS[0]}]")
    try:
        deadline = time.monotonic() + 30
        seen = set()
        while time.monotonic() < deadline and proc.poll() is None:
            seen = _thread_scheduling(proc.pid)
            if seen == {(os.SCHED_FIFO, 11, (CPUS[0],))} and len(os.listdir(f"/proc/{proc.pid}/task")) > 2:
                break
            time.sleep(0.2)
        assert seen == {(os.SCHED_FIFO, 11, (CPUS[0],))}, seen
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "scheduling: SCHED_FIFO 11 on CPUs" in out


def test_an_installed_executable_refuses_a_bad_cpu_list_at_start():
    proc = _start("duty_mapper", "cpu_affinity:=[-1]")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "cannot start" in out and "cpu_affinity" in out, out


def test_without_the_parameters_an_installed_executable_keeps_the_default_scheduler():
    proc = _start("duty_mapper")
    try:
        time.sleep(2.0)
        assert proc.poll() is None
        assert {policy for policy, _, _ in _thread_scheduling(proc.pid)} == {os.SCHED_OTHER}
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert "scheduling:" not in out


def test_a_process_leaves_fifo_for_its_teardown_and_a_teardown_that_hangs_ends_it():
    """base._teardown: every thread back on the default scheduler first (a FIFO middleware thread that
    busy-waits in teardown starved the main thread, and the node outlived its killed trial at 95 % of a core);
    a teardown still stuck after TEARDOWN_LIMIT ends the process (exit 3) instead of leaving it running."""
    code = textwrap.dedent("""
        import os, sys, threading, time
        from rhex_flip.nodes import base
        from rhex_flip.nodes.scheduling import SchedulingSettings, apply
        base.TEARDOWN_LIMIT = 1.0
        fifo = not apply(SchedulingSettings(realtime_priority=5))
        class Stuck:
            def destroy_node(self):
                kinds = {os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}
                print(f"fifo={fifo} teardown_policies={sorted(kinds)}", flush=True)
                time.sleep(60)
        base._teardown([Stuck()])
    """)
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 3 and time.monotonic() - t0 < 30, out
    assert f"teardown_policies={[os.SCHED_OTHER]}" in out.stdout and "teardown took over 1.0 s" in out.stderr
    if _can_use_fifo():
        assert "fifo=True" in out.stdout
