"""One flip trial: bring up the simulated RHex and the four controller nodes, record
everything to a rosbag2 bag, send the SelfRight goal, and summarise the outcome.

The nodes run as separate processes from the installed executables (what
`ros2 run` starts) or, with single_process, in this process (trial.graph).
A client node in this process sends the goal, follows the feedback and owns
the bag recorder. Lockstep (default) runs on sim time and is deterministic.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import Parameter

from rhex_flip.control.flip_machine import THRUST_PHASES, Phase
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.trial.graph import NODES, InProcessGraph, graph_parameters, parameter_files, ros_args
from rhex_flip.trial.recorder import BagRecorder
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, BodyState, FlipState, HipTorque
from std_msgs.msg import Header
from std_srvs.srv import Trigger


class TrialError(RuntimeError):
    """The trial could not run (as opposed to: it ran and the robot did not flip)."""


@dataclass
class TrialOptions:
    surface: str = "linoleum"
    controller: str = "model_based"
    seed: int = 1
    sim_params_file: str | None = None
    bag: str | None = None               # bag folder; None: trials/<surface>_<controller>_s<seed>_<time>
    realtime: bool = False
    single_process: bool = False
    max_thrusts: int = 0                 # 0: the optimizer's parameter
    rest_before_goal: float = 1.0        # [s] sim time at rest before the goal is sent
    sim_timeout: float = 12.0            # [s] of sim time after the goal before giving up
    wall_timeout: float = 300.0          # [s] of wall time for the whole trial
    after_flip: float = 1.5              # [s] keep recording after the result (the landing)
    overrides: dict = field(default_factory=dict)  # node -> {parameter: value}


@dataclass
class TrialSummary:
    surface: str
    controller: str
    seed: int
    success: bool = False
    thrusts: int = 0
    max_pitch: float = 0.0
    flip_time: float | None = None
    tail_lifted: bool | None = None
    bag: str = ""
    message: str = ""
    peak_energy: float | None = None
    max_pitch_error: float | None = None
    sim_time: float = 0.0
    wall_time: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class _Client(Node):
    """Sends the goal, follows feedback, keeps the numbers the summary needs."""

    def __init__(self, context, progress):
        super().__init__("flip_trial", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.progress = progress
        self.action = ActionClient(self, SelfRight, "self_right")
        self.start = self.create_client(Trigger, "rhex_sim/start")
        self.follower = self.create_publisher(Header, "rhex_sim/follower", 10)
        self.truth: dict[int, tuple] = {}
        self.attitude: dict[int, float] = {}
        self.phase = Phase.IDLE
        self.thrusting = False
        self.tail_lifted = False
        self.peak_energy = -math.inf
        self.t = -math.inf
        self.create_subscription(BodyState, "rhex/ground_truth", self.on_truth, 100)
        self.create_subscription(Attitude, "rhex/attitude", self.on_attitude, 100)
        self.create_subscription(FlipState, "rhex/flip_state", self.on_state, 100)
        self.t_answered = -math.inf  # stamp of the newest sample the optimizer has answered
        self.create_subscription(HipTorque, "rhex/hip_torque",
                                 lambda m: setattr(self, "t_answered", stamp_ns(m.header.stamp) * 1e-9), 100)

    def on_truth(self, m: BodyState):
        ns = stamp_ns(m.header.stamp)
        if len(self.truth) % 5 == 0:  # pace the lockstep simulator to what this process has recorded
            self.follower.publish(m.header)
        self.t = ns * 1e-9
        self.truth[ns] = m.pitch
        self.peak_energy = max(self.peak_energy, m.energy)
        if self.thrusting and not m.tail_contact:
            self.tail_lifted = True

    def on_attitude(self, m: Attitude):
        self.attitude[stamp_ns(m.header.stamp)] = m.pitch

    def on_state(self, m: FlipState):
        phase = Phase(m.phase)
        self.thrusting = phase in THRUST_PHASES
        if phase != self.phase:
            self.phase = phase
            if self.progress:
                self.progress(phase.name, m.max_pitch, m.thrust_count, self.t)

    def pitch_error(self) -> float | None:
        common = self.truth.keys() & self.attitude.keys()
        if not common:
            return None
        return max(abs(math.remainder(self.truth[k] - self.attitude[k], 2 * math.pi)) for k in common)

    def upright(self) -> bool | None:
        """Ground truth at the end: the robot lies on its other face (pitch near +-pi)."""
        if not self.truth:
            return None
        return abs(self.truth[max(self.truth)]) > math.pi - 0.5


def _with_pause(opts: TrialOptions) -> dict:
    """Node overrides plus, in lockstep, the simulator's pause at the goal time."""
    out = {k: dict(v) for k, v in opts.overrides.items()}
    if not opts.realtime:
        # pause for the goal; never run more than 0.1 s of sim time ahead of the recorder
        out.setdefault("rhex_sim", {}).update(pause_at=opts.rest_before_goal, follower_window=0.1)
    return out


def _default_bag(opts: TrialOptions) -> Path:
    stamp = time.strftime("%Y%m%d_%H%M%S")
    return Path("trials") / f"{opts.surface}_{opts.controller}_s{opts.seed}_{stamp}"


def _start_processes(files: list[str], log_dir: Path) -> dict[str, subprocess.Popen]:
    lib = Path(get_package_prefix("rhex_flip")) / "lib" / "rhex_flip"
    procs = {}
    for name in NODES:
        log = open(log_dir / f"{name}.log", "w")
        procs[name] = subprocess.Popen([str(lib / name), *ros_args(files)], stdout=log, stderr=subprocess.STDOUT,
                                       env=dict(os.environ), start_new_session=True)
    return procs


def _stop_processes(procs: dict[str, subprocess.Popen]):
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


def run_trial(opts: TrialOptions, progress=None, stop=lambda: False) -> TrialSummary:
    """Run one trial; raises TrialError when it cannot run. stop(): an early-stop request (SIGINT)."""
    bag = Path(opts.bag) if opts.bag else _default_bag(opts)
    if bag.exists():
        raise TrialError(f"bag folder {bag} exists already: choose another --bag")
    bag.parent.mkdir(parents=True, exist_ok=True)
    clock_mode = "realtime" if opts.realtime else "lockstep"
    summary = TrialSummary(opts.surface, opts.controller, opts.seed, bag=str(bag))
    t_wall = time.monotonic()
    tmp = tempfile.TemporaryDirectory(prefix="rhex_trial_")
    graph, procs, context = None, {}, None
    try:
        if opts.single_process:
            graph = InProcessGraph(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            context, executor = graph.context, graph.executor
        else:
            doc = graph_parameters(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            procs = _start_processes(parameter_files(opts.surface, doc, tmp.name), Path(tmp.name))
            context = rclpy.Context()
            rclpy.init(context=context)
            executor = make_executor(context)
        client = _Client(context, progress)
        executor.add_node(client)
        with BagRecorder(client, bag) as recorder:
            _start_when_connected(client, executor, recorder, procs, t_wall, opts.wall_timeout)
            result = _drive(client, executor, opts, procs, t_wall, stop)
            _linger(executor, client, opts.after_flip, t_wall, opts.wall_timeout)
        summary.bag = str(recorder.path)
        if result is not None:
            # Success: the controller saw the flip and, where ground truth exists, the robot
            # really came to lie right side up.
            upright = client.upright()
            summary.success = bool(result.success) and upright is not False
            summary.thrusts = int(result.thrusts)
            summary.max_pitch, summary.message = float(result.max_pitch), result.message
            summary.flip_time = float(result.duration) if result.success else None
        else:
            summary.message = "stopped before the result"
        summary.tail_lifted = client.tail_lifted
        summary.peak_energy = client.peak_energy if math.isfinite(client.peak_energy) else None
        summary.max_pitch_error = client.pitch_error()
        summary.sim_time = max(client.t, 0.0)
        client.destroy_node()
    finally:
        if graph is not None:
            graph.close()
        elif context is not None:
            context.try_shutdown()
        if procs:
            _stop_processes(procs)
            logs = {n: (Path(tmp.name) / f"{n}.log").read_text()[-2000:] for n in procs}
        tmp.cleanup()
    summary.wall_time = time.monotonic() - t_wall
    if procs and not summary.sim_time:
        raise TrialError("the simulation never ran; node logs:\n" + "\n".join(f"--- {n}\n{t}" for n, t in logs.items()))
    return summary


def _check_alive(procs):
    dead = [n for n, p in procs.items() if p.poll() is not None]
    if dead:
        raise TrialError(f"node process(es) exited: {', '.join(dead)}")


def _call(client: _Client, executor, service, procs):
    future = service.call_async(Trigger.Request())
    while not future.done():
        executor.spin_once(timeout_sec=0.02)
        _check_alive(procs)


def _start_when_connected(client: _Client, executor, recorder: BagRecorder, procs, t_wall, wall_timeout):
    """Start the (paused) simulator once every node is up and every recorded topic has its publisher."""
    start = client.start
    wanted = [t for t in recorder.counts if not t.startswith("/self_right")]
    while time.monotonic() - t_wall < wall_timeout:
        executor.spin_once(timeout_sec=0.02)
        _check_alive(procs)
        names = set(client.get_node_names())
        if (set(NODES) <= names and start.service_is_ready() and client.action.server_is_ready()
                and all(client.count_publishers(t) > 0 for t in wanted)):
            break
    else:
        raise TrialError(f"the nodes did not come up within {wall_timeout} s")
    executor.spin_once(timeout_sec=0.1)  # let the matching finish
    _call(client, executor, start, procs)


def _drive(client: _Client, executor, opts: TrialOptions, procs, t_wall: float, stop):
    """Spin until the action result, a timeout or stop(); returns the result or None."""
    goal_future = result_future = None
    t_goal = next_try = None
    while time.monotonic() - t_wall < opts.wall_timeout and not stop():
        executor.spin_once(timeout_sec=0.01)
        _check_alive(procs)
        if result_future is not None:
            if result_future.done():
                return result_future.result().result
            if client.t - t_goal > opts.sim_timeout:
                return None
            continue
        if goal_future is not None:
            if not goal_future.done():
                continue
            handle = goal_future.result()
            if handle.accepted:
                result_future, t_goal = handle.get_result_async(), client.t
                if not opts.realtime:
                    _call(client, executor, client.start, procs)  # resume the paused simulator
                continue
            if not opts.realtime:
                raise TrialError(f"the self_right goal was refused at t = {client.t:.3f} s (robot not at rest?)")
            goal_future, next_try = None, client.t + 0.05
        # Lockstep: the simulator pauses at rest_before_goal (graph parameter pause_at) and
        # the goal goes once the optimizer has answered that sample: the same sample in every run.
        t_seen = client.t if opts.realtime else client.t_answered
        ready = t_seen >= opts.rest_before_goal - 1e-6 and (next_try is None or client.t >= next_try)
        if ready and client.action.server_is_ready():
            if next_try is not None and client.t > opts.rest_before_goal + 5.0:
                raise TrialError("the self_right goal was refused for 5 s of sim time (robot not at rest?)")
            goal = SelfRight.Goal(controller=opts.controller, max_thrusts=opts.max_thrusts)
            goal_future = client.action.send_goal_async(goal)
    return None


def _linger(executor, client, duration: float, t_wall: float, wall_timeout: float):
    t_end = client.t + duration
    while client.t < t_end and time.monotonic() - t_wall < wall_timeout:
        executor.spin_once(timeout_sec=0.01)
