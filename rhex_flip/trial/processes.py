"""The node graph as separate processes: the installed executables (what `ros2 run` starts), each in its
own session with its console in a log file, so a trial or a bench can start, kill, restart and stop them.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from pathlib import Path

from ament_index_python.packages import get_package_prefix

from rhex_flip.trial.graph import NODES, ros_args


class TrialError(RuntimeError):
    """The trial could not run (as opposed to: it ran and the robot did not flip)."""


def executable(name: str) -> str:
    """Path of an installed rhex_flip executable (PREFIX/lib/rhex_flip/NAME, what `ros2 run` starts)."""
    return str(Path(get_package_prefix("rhex_flip")) / "lib" / "rhex_flip" / name)


def node_commands(files: list[str], composed: bool = False) -> dict[str, list[str]]:
    """Command line of each process of the graph, with the parameter files `files`: one per node or, composed,
    rhex_sim and flip_controller (the four controller nodes in one process: the robot's set-up)."""
    names = ("rhex_sim", "flip_controller") if composed else NODES
    return {name: [executable(name), *ros_args(files)] for name in names}


def start_process(name: str, command: list[str], log_dir: Path, append: bool = False,
                  env: dict[str, str] | None = None) -> subprocess.Popen:
    """Start one node, with `env` added to this process's environment; its console goes to log_dir/NAME.log
    (appended to on a restart)."""
    log = open(log_dir / f"{name}.log", "a" if append else "w")
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})},
                            start_new_session=True, preexec_fn=end_with_parent)


def end_with_parent() -> None:
    """In a child (a node, a sweep worker): SIGTERM when its parent dies (Linux prctl PR_SET_PDEATHSIG), so
    that a trial or sweep that crashes or is killed leaves no process behind."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # 1: PR_SET_PDEATHSIG
    except OSError:   # not Linux: the trial's own clean-up only
        pass


def start_processes(commands: dict[str, list[str]], log_dir: Path,
                    env: dict[str, str] | None = None) -> dict[str, subprocess.Popen]:
    return {name: start_process(name, cmd, log_dir, env=env) for name, cmd in commands.items()}


def kill_process(proc: subprocess.Popen) -> None:
    """SIGKILL a node and its children (its session): the fail-safe study's crash."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def stop_processes(procs: dict[str, subprocess.Popen]) -> None:
    """SIGINT every node still running (a clean shutdown), SIGKILL what has not exited within 5 s."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 5.0
    for p in procs.values():
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def check_alive(procs: dict[str, subprocess.Popen]) -> None:
    """Raise TrialError naming the nodes that have exited."""
    dead = [n for n, p in procs.items() if p.poll() is not None]
    if dead:
        raise TrialError(f"node process(es) exited: {', '.join(dead)}")


def keep_logs(log_dir: Path, procs: dict, bag: Path) -> dict[str, str]:
    """Copy the nodes' console logs into the bag folder (logs/NODE.log); returns their tails."""
    tails = {}
    keep = bag / "logs" if bag.is_dir() else None
    if keep is not None:
        keep.mkdir(exist_ok=True)
    for name in procs:
        text = (log_dir / f"{name}.log").read_text(errors="replace")
        if keep is not None:
            (keep / f"{name}.log").write_text(text)
        tails[name] = text[-2000:]
    return tails
