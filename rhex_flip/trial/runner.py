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

from rhex_flip import suite
from rhex_flip.control.flip_machine import Phase
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.trial import metrics
from rhex_flip.trial.graph import CONTROLLER_NODES, NODES, InProcessGraph, graph_parameters, parameter_files, ros_args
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
    # Fail-safe study (separate processes only): "NODE@PHASE[+RESTART_DELAY]" SIGKILLs NODE when the
    # flip state first reaches PHASE and, with a delay [s of sim time], starts it again that much later.
    # A killed thrust_optimizer loses the goal: with a restart, the goal is sent again once the new
    # optimizer answers (refusals retried, e.g. until the robot is at rest again); without one the
    # trial ends after_kill later.
    kill: str | None = None
    after_kill: float = 1.0              # [s] sim time recorded after a kill without restart
    rejoin_timeout: float = 60.0         # [s] of wall time for a restarted thrust_optimizer to answer


@dataclass
class TrialSummary:
    """One trial's outcome. Figures marked (truth) come from the simulator's ground truth (None without it)."""

    surface: str
    controller: str
    seed: int
    success: bool = False
    thrusts: int = 0
    max_pitch: float = 0.0               # [rad] (truth) the largest pitch up to FLIPPED; else the controller's
    flip_time: float | None = None
    tail_lift_max: float | None = None   # [m] (truth) the tail corner's largest height during the thrust phases
    stick_delay: float | None = None     # [s] (truth) switch to the stuck-toe model minus the true rear-toe stick
    thrust_apex: list = field(default_factory=list)          # [rad] (truth) per thrust: its apex
    thrust_peak_energy: list = field(default_factory=list)   # [J] (truth) per thrust: the peak body energy
    bag: str = ""
    message: str = ""
    peak_energy: float | None = None
    max_pitch_error: float | None = None
    sim_time: float = 0.0
    wall_time: float = 0.0
    kill: dict | None = None             # node, phase, t_kill, t_restart (sim time), when TrialOptions.kill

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
        self.truth: dict[int, tuple] = {}    # stamp -> (pitch, COM z, middle pair touching, rear stuck, energy)
        self.attitude: dict[int, float] = {}
        self.states: dict[int, tuple] = {}   # stamp -> (phase, thrust count)
        self.models: dict[int, int] = {}     # stamp -> HipTorque.contact_model
        self.phase = Phase.IDLE
        self.peak_energy = -math.inf
        self.t = -math.inf
        self.create_subscription(BodyState, "rhex/ground_truth", self.on_truth, 100)
        self.create_subscription(Attitude, "rhex/attitude", self.on_attitude, 100)
        self.create_subscription(FlipState, "rhex/flip_state", self.on_state, 100)
        self.t_answered = -math.inf  # stamp of the newest sample the optimizer has answered
        self.create_subscription(HipTorque, "rhex/hip_torque", self.on_torque, 100)

    def on_truth(self, m: BodyState):
        ns = stamp_ns(m.header.stamp)
        if len(self.truth) % 5 == 0:  # pace the lockstep simulator to what this process has recorded
            self.follower.publish(m.header)
        self.t = ns * 1e-9
        self.truth[ns] = (m.pitch, m.position.z, bool(m.toe_contact[1]), bool(m.toe_stuck[0]), m.energy)
        self.peak_energy = max(self.peak_energy, m.energy)

    def on_attitude(self, m: Attitude):
        self.attitude[stamp_ns(m.header.stamp)] = m.pitch

    def on_torque(self, m: HipTorque):
        ns = stamp_ns(m.header.stamp)
        self.t_answered = ns * 1e-9
        self.models[ns] = m.contact_model

    def on_state(self, m: FlipState):
        phase = Phase(m.phase)
        self.states[stamp_ns(m.header.stamp)] = (m.phase, m.thrust_count)
        if phase != self.phase:
            self.phase = phase
            if self.progress:
                self.progress(phase.name, m.max_pitch, m.thrust_count, self.t)

    def pitch_error(self) -> float | None:
        common = self.truth.keys() & self.attitude.keys()
        if not common:
            return None
        return max(abs(math.remainder(self.truth[k][0] - self.attitude[k], 2 * math.pi)) for k in common)

    def measured(self, robot) -> dict:
        """The summary's ground-truth figures (rhex_flip.trial.metrics) over the samples whose truth, flip
        state and torque answer all arrived; {} without ground truth."""
        stamps = sorted(self.truth.keys() & self.states.keys() & self.models.keys())
        if not stamps:
            return {}
        pitch, z, middle, stuck, energy = (np.array(c) for c in zip(*(self.truth[k] for k in stamps)))
        phase, thrusts = (np.array(c) for c in zip(*(self.states[k] for k in stamps)))
        model = np.array([self.models[k] for k in stamps])
        t = np.array(stamps) * 1e-9
        per = metrics.thrust_summaries(phase, thrusts, pitch, energy)
        return dict(max_pitch=metrics.max_pitch_until_flip(phase, pitch),
                    tail_lift_max=metrics.tail_lift_max(robot, phase, pitch, z),
                    stick_delay=metrics.stick_delay(t, phase, thrusts, middle, stuck, model == metrics.STUCK_MODEL),
                    thrust_apex=[p["apex"] for p in per], thrust_peak_energy=[p["peak_energy"] for p in per])

    def upright(self) -> bool | None:
        """Ground truth at the end: the robot lies on its other face (pitch near +-pi)."""
        if not self.truth:
            return None
        return abs(self.truth[max(self.truth)][0]) > math.pi - suite.UPRIGHT_TOLERANCE


def _with_pause(opts: TrialOptions) -> dict:
    """Node overrides plus, in lockstep, the simulator's pause at the goal time."""
    out = {k: dict(v) for k, v in opts.overrides.items()}
    if not opts.realtime:
        # pause for the goal; never run more than 0.1 s of sim time ahead of the recorder
        out.setdefault("rhex_sim", {}).update(pause_at=opts.rest_before_goal, follower_window=0.1)
        if opts.kill:
            # a dead node answers nothing: step on after 0.25 s of wall time per sample (until the duty
            # mapper's watchdog answers with zero duty) instead of the default 2 s
            out["rhex_sim"].setdefault("lockstep_answer_timeout", 0.25)
    return out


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


class _Killer:
    """Kills and restarts one node process as its KillPlan says; the others must stay alive."""

    def __init__(self, plan: KillPlan | None, procs: dict, commands: dict, log_dir: Path):
        self.plan, self.procs, self.commands, self.log_dir = plan, procs, commands, log_dir
        self.t_kill = self.t_restart = None
        self.wall_restart = None  # time.monotonic() of the restart

    @property
    def down(self) -> bool:
        return self.t_kill is not None and self.t_restart is None

    def check_alive(self):
        _check_alive({n: p for n, p in self.procs.items() if not (self.down and n == self.plan.node)})

    def poll(self, client: "_Client") -> None:
        plan = self.plan
        if plan is None:
            return
        if self.t_kill is None and client.phase == plan.phase:
            proc = self.procs[plan.node]
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            self.t_kill = client.t
        elif self.down and plan.restart_delay is not None and client.t >= self.t_kill + plan.restart_delay:
            log = open(self.log_dir / f"{plan.node}.log", "a")
            self.procs[plan.node] = subprocess.Popen(self.commands[plan.node], stdout=log, stderr=subprocess.STDOUT,
                                                     env=dict(os.environ), start_new_session=True)
            self.t_restart, self.wall_restart = client.t, time.monotonic()

    def record(self) -> dict | None:
        if self.plan is None:
            return None
        return dict(node=self.plan.node, phase=self.plan.phase.name, restart_delay=self.plan.restart_delay,
                    t_kill=self.t_kill, t_restart=self.t_restart)


def _default_bag(opts: TrialOptions) -> Path:
    stamp = time.strftime("%Y%m%d_%H%M%S")
    return Path("trials") / f"{opts.surface}_{opts.controller}_s{opts.seed}_{stamp}"


def _node_commands(files: list[str]) -> dict[str, list[str]]:
    lib = Path(get_package_prefix("rhex_flip")) / "lib" / "rhex_flip"
    return {name: [str(lib / name), *ros_args(files)] for name in NODES}


def _start_processes(commands: dict[str, list[str]], log_dir: Path) -> dict[str, subprocess.Popen]:
    procs = {}
    for name, cmd in commands.items():
        log = open(log_dir / f"{name}.log", "w")
        procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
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
    plan = KillPlan.parse(opts.kill) if opts.kill else None
    if plan and opts.single_process:
        raise TrialError("--kill needs separate processes (not --single-process)")
    summary = TrialSummary(opts.surface, opts.controller, opts.seed, bag=str(bag))
    t_wall = time.monotonic()
    tmp = tempfile.TemporaryDirectory(prefix="rhex_trial_")
    graph, procs, context = None, {}, None
    killer = _Killer(None, procs, {}, Path(tmp.name))
    try:
        if opts.single_process:
            graph = InProcessGraph(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            context, executor = graph.context, graph.executor
        else:
            doc = graph_parameters(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            commands = _node_commands(parameter_files(opts.surface, doc, tmp.name))
            procs.update(_start_processes(commands, Path(tmp.name)))
            killer = _Killer(plan, procs, commands, Path(tmp.name))
            context = rclpy.Context()
            rclpy.init(context=context)
            executor = make_executor(context)
        client = _Client(context, progress)
        executor.add_node(client)
        with BagRecorder(client, bag) as recorder:
            _start_when_connected(client, executor, recorder, procs, t_wall, opts.wall_timeout)
            result = _drive(client, executor, opts, killer, t_wall, stop)
            _linger(executor, client, opts.after_flip, t_wall, opts.wall_timeout, killer)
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
        plant, _ = load_sim_params(opts.sim_params_file).plant(load_robot(), load_surface(opts.surface))
        for key, value in client.measured(plant).items():
            if value is not None or key != "max_pitch":
                setattr(summary, key, value)
        summary.peak_energy = client.peak_energy if math.isfinite(client.peak_energy) else None
        summary.max_pitch_error = client.pitch_error()
        summary.sim_time = max(client.t, 0.0)
        summary.kill = killer.record()
        client.destroy_node()
    finally:
        if graph is not None:
            graph.close()
        elif context is not None:
            context.try_shutdown()
        if procs:
            _stop_processes(procs)
            logs = _keep_logs(Path(tmp.name), procs, bag)
        tmp.cleanup()
    summary.wall_time = time.monotonic() - t_wall
    if procs and not summary.sim_time:
        raise TrialError("the simulation never ran; node logs:\n" + "\n".join(f"--- {n}\n{t}" for n, t in logs.items()))
    return summary


def _keep_logs(log_dir: Path, procs: dict, bag: Path) -> dict[str, str]:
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


def _drive(client: _Client, executor, opts: TrialOptions, killer: _Killer, t_wall: float, stop):
    """Spin until the action result, a timeout or stop(); returns the result or None."""
    goal_future = result_future = None
    t_goal = next_try = None
    procs = killer.procs
    lost_goal = False  # the optimizer holding the goal was killed
    while time.monotonic() - t_wall < opts.wall_timeout and not stop():
        executor.spin_once(timeout_sec=0.01)
        was_down = killer.down
        killer.poll(client)
        killer.check_alive()
        if killer.down and not was_down and killer.plan.node == "thrust_optimizer":
            goal_future = result_future = None
            lost_goal = True
        if lost_goal:
            if killer.plan.restart_delay is None:
                if client.t - killer.t_kill > opts.after_kill:
                    return None
                continue
            if killer.down or client.t_answered <= killer.t_restart:
                if not killer.down and time.monotonic() - killer.wall_restart > opts.rejoin_timeout:
                    raise TrialError(f"the restarted thrust_optimizer did not answer within {opts.rejoin_timeout:g} s "
                                     "of wall time (node logs: logs/ in the bag folder)")
                continue  # wait until the new optimizer answers
            lost_goal, next_try = False, client.t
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
            if not opts.realtime and killer.t_kill is None:
                raise TrialError(f"the self_right goal was refused at t = {client.t:.3f} s (robot not at rest?)")
            goal_future, next_try = None, client.t + 0.05
        # Lockstep: the simulator pauses at rest_before_goal (graph parameter pause_at) and
        # the goal goes once the optimizer has answered that sample: the same sample in every run.
        t_seen = client.t if opts.realtime else client.t_answered
        ready = t_seen >= opts.rest_before_goal - 1e-6 and (next_try is None or client.t >= next_try)
        if ready and client.action.server_is_ready():
            t_first = opts.rest_before_goal if killer.t_restart is None else killer.t_restart
            if next_try is not None and client.t > t_first + 5.0:
                raise TrialError("the self_right goal was refused for 5 s of sim time (robot not at rest?)")
            goal = SelfRight.Goal(controller=opts.controller, max_thrusts=opts.max_thrusts)
            goal_future = client.action.send_goal_async(goal)
    return None


def _linger(executor, client, duration: float, t_wall: float, wall_timeout: float, killer: _Killer):
    t_end = client.t + duration
    while client.t < t_end and time.monotonic() - t_wall < wall_timeout:
        executor.spin_once(timeout_sec=0.01)
        killer.poll(client)
