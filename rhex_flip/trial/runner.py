"""One flip trial: bring up the simulated RHex and the four controller nodes, record
everything to a rosbag2 bag, send the SelfRight goal, and summarise the outcome.

The nodes run as separate processes from the installed executables
(trial.processes; --kill: trial.kill_plan) or, with single_process, in this
process (trial.graph).
A client node in this process sends the goal, follows the feedback and owns
the bag recorder. Lockstep (default) runs on sim time and is deterministic.
"""
from __future__ import annotations

import contextlib
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from rhex_flip import suite
from rhex_flip.control.flip_machine import FlipConfig, Phase
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.lockstep import FollowerPace
from rhex_flip.sim.sim_params import SimParams, load_sim_params
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.nodes.scheduling import SchedulingSettings, scheduled
from rhex_flip.trial import metrics
from rhex_flip.trial.graph import NODES, InProcessGraph, graph_parameters, parameter_files
from rhex_flip.trial.kill_plan import CRASH_SAFE_TRANSPORT, REJOIN_STEADY, KillPlan, Killer
from rhex_flip.trial.processes import TrialError, check_alive, keep_logs, node_commands, start_processes, stop_processes
from rhex_flip.trial.recorder import BagRecorder
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, BodyState, FlipState, HipTorque
from std_msgs.msg import Header
from std_srvs.srv import Trigger


@dataclass
class TrialOptions:
    surface: str = "linoleum"
    controller: str = "model_based"
    seed: int = 1
    sim_params_file: str | None = None
    bag: str | None = None               # bag folder; None: trials/<surface>_<controller>_s<seed>_<time>
    realtime: bool = False
    single_process: bool = False
    composed: bool = False               # rhex_sim and flip_controller as two processes (the robot's set-up)
    max_thrusts: int = 0                 # 0: the optimizer's parameter
    autonomous: bool = False             # send no goal: thrust_optimizer's auto_right starts the flip itself
    realtime_priority: int = 0           # SCHED_FIFO priority of the node processes (0: the default scheduler);
    #   in one process: of the trial's own process, its client and recorder included
    rest_before_goal: float = suite.GOAL_TIME   # [s] sim time at rest before the goal is sent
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
    stall_timeout: float = 10.0          # [s] of wall time without sim time advancing ends the trial: in
    #   lockstep the simulator steps on after its 2 s answer timeout, in real time it steps on the wall clock,
    #   so only a stuck graph stays this long (in real time it had waited out the 300 s wall timeout)
    #   (before the controller's first answer: STARTUP_STALL)


@dataclass
class TrialSummary:
    """One trial's outcome. Figures marked (truth) come from the simulator's ground truth (None without it)."""

    surface: str
    controller: str
    seed: int
    success: bool = False
    thrusts: int = 0
    retried: bool | None = None          # the tail-free retry ran (metrics.retried; None: no flip state came)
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
    kill: dict | None = None             # node, phase, t_kill, t_restart (sim time, the latest start), restarts
    #                                      (starts after the kill), rejoin_wall [s], when TrialOptions.kill
    truth_coverage: float | None = None  # share of the attempt's samples behind the (truth) figures: in lockstep
    #   1; in real time a starved client misses some, and below metrics.MIN_COVERAGE the figures are None
    mu_t_estimate: float | None = None   # the online toe friction fit at the end (thrust_optimizer estimate_friction)
    mu_t_sigma: float | None = None      # its 1-sigma

    def as_dict(self) -> dict:
        return dict(self.__dict__)


FOLLOWER_REFRESH = 0.05   # [s] of wall time: the newest truth stamp is sent to the simulator this often


class _Client(Node):
    """Sends the goal, follows feedback, keeps the numbers the summary needs."""

    def __init__(self, context, progress, realtime: bool = False, period: float = 0.002):
        # lockstep: sim time (/clock); real time: the wall clock the simulator stamps with (the bag's log times)
        super().__init__("flip_trial", context=context,
                         parameter_overrides=[Parameter("use_sim_time", value=not realtime)])
        self.progress = progress
        self.realtime = realtime
        self.t0_ns = None if realtime else 0   # stamp of the trial's time 0: real-time stamps are wall-clock
        self.action = ActionClient(self, SelfRight, "self_right")
        self.start = self.create_client(Trigger, "rhex_sim/start")
        self.follower = self.create_publisher(Header, "rhex_sim/follower", 10)
        self.truth: dict[int, tuple] = {}    # stamp -> (pitch, COM z, middle pair touching, rear stuck, energy)
        self.attitude: dict[int, float] = {}
        self.states: dict[int, tuple] = {}   # stamp -> (phase, thrust count)
        self.models: dict[int, int] = {}     # stamp -> HipTorque.contact_model
        self.phase = Phase.IDLE
        self.auto_start: float | None = None   # [s] the first sample of an autonomous attempt (auto_right)
        self.auto_final: FlipState | None = None   # its entry into FLIPPED or ABORTED (FLIPPED may still fall back)
        self.auto_end: FlipState | None = None   # that state, once the attempt is over (its autonomous flag cleared)
        self.t_final: float | None = None   # [s] stamp of the latest entry into FLIPPED or ABORTED
        self.final: FlipState | None = None   # that state, since the goal was sent
        self.wall_final = 0.0                 # [s] monotonic time it came
        self.t_attempt: float | None = None   # [s] stamp of the last state before the attempt left IDLE
        self.t_state: float | None = None     # [s] stamp of the latest FlipState
        self.attempt_peak = (0, 0.0)          # the highest thrust count and max pitch of the states since the goal
        self.friction: tuple[float, float] | None = None   # the last FlipState's (mu_t_estimate, mu_t_sigma)
        self.peak_energy = -math.inf
        self.t = -math.inf
        self.t_first: float | None = None   # [s] the first sample's time (sim time has advanced once t > t_first)
        self.create_subscription(BodyState, "rhex/ground_truth", self.on_truth, 100)
        self.create_subscription(Attitude, "rhex/attitude", self.on_attitude, 100)
        self.create_subscription(FlipState, "rhex/flip_state", self.on_state, 100)
        self.t_answered = -math.inf  # stamp of the newest sample the optimizer has answered
        self.t_answered_run = -math.inf   # ... since which it has answered every sample (no step over GAP_PERIODS)
        self.period_ns = int(round(period * 1e9))
        self._answered_ns: int | None = None
        self.create_subscription(HipTorque, "rhex/hip_torque", self.on_torque, 100)
        self.sim_lockstep = ""       # what rhex_sim last said it waits for (its diagnostics, 1 Hz)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 10)
        # The newest truth stamp reaches the simulator even when the samples after the last paced one were
        # lost: a simulator held for its follower would wait for ever on a follower that waits for samples.
        self.pace = FollowerPace()
        if not realtime:
            self.create_timer(FOLLOWER_REFRESH, self.follow_newest, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def trial_time(self, ns: int) -> float:
        """[s] since the trial's first sample (lockstep: the sim time)."""
        if self.t0_ns is None:
            self.t0_ns = ns
        return (ns - self.t0_ns) * 1e-9

    def on_truth(self, m: BodyState):
        ns = stamp_ns(m.header.stamp)
        if ns not in self.truth and self.pace.sample(ns, m.header) is not None:
            self.follower.publish(m.header)   # pace the lockstep simulator to what this process has recorded
        self.t = self.trial_time(ns)
        if self.t_first is None:
            self.t_first = self.t
        self.truth[ns] = (m.pitch, m.position.z, bool(m.toe_contact[1]), bool(m.toe_stuck[0]), m.energy)
        self.peak_energy = max(self.peak_energy, m.energy)

    def follow_newest(self):
        header = self.pace.refresh()
        if header is not None:
            self.follower.publish(header)

    def on_diagnostics(self, m: DiagnosticArray):
        for status in m.status:
            if status.name.startswith("rhex_sim:"):
                self.sim_lockstep = next((v.value for v in status.values if v.key == "lockstep"), self.sim_lockstep)

    def on_attitude(self, m: Attitude):
        self.attitude[stamp_ns(m.header.stamp)] = m.pitch

    def on_torque(self, m: HipTorque):
        ns = stamp_ns(m.header.stamp)
        last = self._answered_ns
        if last is None or ns - last > GAP_PERIODS * self.period_ns:   # a repeated or late one leaves the run
            self.t_answered_run = self.trial_time(ns)
        self._answered_ns = ns if last is None else max(ns, last)
        self.t_answered = self.trial_time(ns)
        self.models[ns] = m.contact_model

    def on_state(self, m: FlipState):
        phase = Phase(m.phase)
        self.states[stamp_ns(m.header.stamp)] = (m.phase, m.thrust_count)
        if math.isfinite(m.mu_t_estimate):
            self.friction = (m.mu_t_estimate, m.mu_t_sigma)
        if m.autonomous:
            if self.auto_start is None:
                self.auto_start = self.trial_time(stamp_ns(m.header.stamp))
            final = self.auto_final
            if phase in (Phase.FLIPPED, Phase.ABORTED) and self.auto_end is None and (final is None or
                                                                                    final.phase != m.phase):
                self.auto_final = m
        elif self.auto_final is not None and self.auto_end is None:
            self.auto_end = self.auto_final
        t = self.trial_time(stamp_ns(m.header.stamp))
        self.attempt_peak = (max(self.attempt_peak[0], m.thrust_count), max(self.attempt_peak[1], m.max_pitch))
        if phase != self.phase:
            if phase in (Phase.FLIPPED, Phase.ABORTED):
                self.t_final, self.final, self.wall_final = t, m, time.monotonic()
            elif self.phase == Phase.IDLE and self.t_attempt is None:
                self.t_attempt = self.t_state if self.t_state is not None else t
            self.phase = phase
            if self.progress:
                self.progress(phase.name, m.max_pitch, m.thrust_count, self.t)
        self.t_state = t

    def expect_attempt(self):
        """A goal goes out: the attempt's states are to come (those before belong to no goal of this one)."""
        self.t_final = self.final = self.t_attempt = None
        self.attempt_peak = (0, 0.0)

    def result_from_state(self):
        """The verdict of the attempt's final FlipState as a SelfRight.Result (what the server's result
        says: FLIPPED or ABORTED, its thrusts and max pitch; the duration from the sample before it began)."""
        start = self.t_attempt if self.t_attempt is not None else self.t_final
        return state_verdict(self.final, self.t_final - start,
                             f"verdict from rhex/flip_state: the action's result did not come within "
                             f"{RESULT_GRACE:g} s")

    def result_from_status(self, status: int):
        """The verdict of the goal's final status (the server's own word, on its status topic) when neither the
        result nor the final FlipState came: thrusts and max pitch the highest the attempt's states showed."""
        thrusts, max_pitch = self.attempt_peak
        phase = FlipState.FLIPPED if status == GoalStatus.STATUS_SUCCEEDED else FlipState.ABORTED
        start = self.t_attempt if self.t_attempt is not None else self.t_state
        return state_verdict(FlipState(phase=phase, thrust_count=thrusts, max_pitch=max_pitch),
                             (self.t_state - start) if start is not None else 0.0,
                             f"verdict from the goal's status {STATUS_NAMES.get(status, status)}: neither the "
                             f"action's result nor the final rhex/flip_state came within {RESULT_GRACE:g} s")

    def pitch_error(self) -> float | None:
        common = self.truth.keys() & self.attitude.keys()
        if not common:
            return None
        return max(abs(math.remainder(self.truth[k][0] - self.attitude[k], 2 * math.pi)) for k in common)

    def measured(self, robot, period: float) -> dict:
        """The summary's ground-truth figures (rhex_flip.trial.metrics) over the samples whose truth arrived,
        each with the flip state and the contact model the controller last answered (a sample it did not
        answer, e.g. one whose IMU message was lost, keeps them for up to STATE_HOLD); {} without ground
        truth. truth_coverage: the share of the attempt's periods (its first sample out of IDLE to the last
        sample seen) among them; below metrics.MIN_COVERAGE the figures are None."""
        held_state, held_model = _held(self.states, self.truth), _held(self.models, self.truth)
        stamps = sorted(k for k in self.truth if k in held_state and k in held_model)
        if not stamps:
            return {}
        states = {k: self.states[held_state[k]] for k in stamps}
        coverage = metrics.coverage([k * 1e-9 for k in stamps if states[k][0] != FlipState.IDLE], period)
        if not metrics.covered(coverage):
            return dict(truth_coverage=coverage)
        pitch, z, middle, stuck, energy = (np.array(c) for c in zip(*(self.truth[k] for k in stamps)))
        phase, thrusts = (np.array(c) for c in zip(*(states[k] for k in stamps)))
        model = np.array([self.models[held_model[k]] for k in stamps])
        t = np.array(stamps) * 1e-9
        per = metrics.thrust_summaries(phase, thrusts, pitch, energy)
        return dict(truth_coverage=coverage, max_pitch=metrics.max_pitch_until_flip(phase, pitch),
                    tail_lift_max=metrics.tail_lift_max(robot, phase, pitch, z),
                    stick_delay=metrics.stick_delay(t, phase, thrusts, middle, stuck, model == metrics.STUCK_MODEL),
                    thrust_apex=[p["apex"] for p in per], thrust_peak_energy=[p["peak_energy"] for p in per])

    def retried(self) -> bool | None:
        """Whether the attempt's flip states show the tail-free retry (metrics.retried); None without any."""
        if not self.states:
            return None
        phase, thrusts = (np.array(c) for c in zip(*self.states.values()))
        return metrics.retried(phase, thrusts)

    def upright(self) -> bool | None:
        """Ground truth at the end: the robot lies on its other face (pitch near +-pi)."""
        if not self.truth:
            return None
        return abs(self.truth[max(self.truth)][0]) > math.pi - suite.UPRIGHT_TOLERANCE


GAP_PERIODS = 2   # a step of more periods between two answers breaks their run (real time: a late tick skips one)
STATE_HOLD = FlipConfig.stale_timeout   # [s] the controller's answer holds for the samples it skips: as long
#   as a gap it rides out (a longer one aborts the attempt)


def _held(answers: dict, samples) -> dict:
    """{sample stamp: the stamp of the newest answer at or before it, at most STATE_HOLD older} [ns]."""
    keys = np.array(sorted(answers), dtype=np.int64)
    if keys.size == 0:
        return {}
    out = {}
    for k in samples:
        i = int(np.searchsorted(keys, k, side="right")) - 1
        if i >= 0 and k - keys[i] <= STATE_HOLD * 1e9 + 1:
            out[k] = int(keys[i])
    return out


def _with_pause(opts: TrialOptions) -> dict:
    """Node overrides plus, in lockstep, the simulator's pause at the goal time."""
    out = {k: dict(v) for k, v in opts.overrides.items()}
    if opts.realtime_priority:
        for name in NODES:
            out.setdefault(name, {}).setdefault("realtime_priority", opts.realtime_priority)
    if opts.autonomous:
        out.setdefault("thrust_optimizer", {})["auto_right"] = True
    if not opts.realtime:
        # pause for the goal (none: auto_right); never run more than 0.1 s of sim time ahead of the recorder
        out.setdefault("rhex_sim", {}).update(follower_window=0.1)
        if not opts.autonomous:
            out["rhex_sim"].update(pause_at=opts.rest_before_goal)
        if opts.kill:
            # a dead node answers nothing: step on after 0.25 s of wall time per sample (until the duty
            # mapper's watchdog answers with zero duty) instead of the default 2 s
            out["rhex_sim"].setdefault("lockstep_answer_timeout", 0.25)
    return out


def _default_bag(opts: TrialOptions) -> Path:
    stamp = time.strftime("%Y%m%d_%H%M%S")
    return Path("trials") / f"{opts.surface}_{opts.controller}_s{opts.seed}_{stamp}"


def run_trial(opts: TrialOptions, progress=None, stop=lambda: False) -> TrialSummary:
    """Run one trial; raises TrialError when it cannot run. stop(): an early-stop request (SIGINT)."""
    bag = Path(opts.bag) if opts.bag else _default_bag(opts)
    if bag.exists():
        raise TrialError(f"bag folder {bag} exists already: choose another --bag")
    bag.parent.mkdir(parents=True, exist_ok=True)
    clock_mode = "realtime" if opts.realtime else "lockstep"
    plan = KillPlan.parse(opts.kill) if opts.kill else None
    if plan and (opts.single_process or opts.composed):
        raise TrialError("--kill needs a process per node (not --single-process or --composed)")
    if plan and opts.autonomous:
        raise TrialError("--kill needs a goal to follow (not --autonomous)")
    if opts.single_process and opts.composed:
        raise TrialError("--single-process and --composed exclude each other")
    summary = TrialSummary(opts.surface, opts.controller, opts.seed, bag=str(bag))
    sim_params = load_sim_params(opts.sim_params_file)   # the client's period and the plant the summary judges
    t_wall = time.monotonic()
    tmp = tempfile.TemporaryDirectory(prefix="rhex_trial_")
    graph, procs, context = None, {}, None
    killer = Killer(None, procs, {}, Path(tmp.name))
    stack = contextlib.ExitStack()   # this process's scheduling, in one process
    try:
        if opts.single_process:
            graph = InProcessGraph(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            context, executor = graph.context, graph.executor
            for problem in stack.enter_context(scheduled(SchedulingSettings(opts.realtime_priority))):
                print(f"flip_trial: cannot schedule as asked: {problem}", file=sys.stderr)
        else:
            doc = graph_parameters(opts.surface, opts.controller, opts.seed, clock_mode, opts.sim_params_file,
                                   _with_pause(opts))
            commands = node_commands(parameter_files(opts.surface, doc, tmp.name), opts.composed)
            env = CRASH_SAFE_TRANSPORT if plan else None
            procs.update(start_processes(commands, Path(tmp.name), env))
            killer = Killer(plan, procs, commands, Path(tmp.name), env)
            context = rclpy.Context()
            rclpy.init(context=context)
            executor = make_executor(context)
        client = _Client(context, progress, opts.realtime, sim_params.control_period)

        executor.add_node(client)
        with BagRecorder(client, bag) as recorder:
            _start_when_connected(client, executor, recorder, procs, t_wall, opts.wall_timeout, stop)
            verdict = _drive(client, executor, opts, killer, t_wall, stop)
            if not stop():   # a stop (Ctrl-C) closes the bag now: lingering on took 1.5 s of sim time more
                _linger(executor, client, opts, t_wall, killer)
        summary.bag = str(recorder.path)
        _fill_summary(summary, client, verdict, opts, killer, sim_params)
        client.destroy_node()
    finally:
        stack.close()
        if graph is not None:
            graph.close()
        elif context is not None:
            context.try_shutdown()
        if procs:
            stop_processes(procs)
            logs = keep_logs(Path(tmp.name), procs, bag)
        tmp.cleanup()
    summary.wall_time = time.monotonic() - t_wall
    if procs and not summary.sim_time and not stop():
        raise TrialError("the simulation never ran; node logs:\n" + "\n".join(f"--- {n}\n{t}" for n, t in logs.items()))
    return summary


def _fill_summary(summary: TrialSummary, client: _Client, verdict: _Finished, opts: TrialOptions, killer: Killer,
                  sim_params: SimParams):
    """The outcome: the action's result (None: none came, the verdict says why) checked against the ground
    truth, and the client's figures."""
    result = verdict.result
    if result is not None:
        # Success: the controller saw the flip and, where ground truth exists, the robot
        # really came to lie right side up.
        upright = client.upright()
        summary.success = bool(result.success) and upright is not False
        summary.thrusts = int(result.thrusts)
        summary.max_pitch, summary.message = float(result.max_pitch), result.message
        summary.flip_time = float(result.duration) if result.success else None
    else:
        summary.message = verdict.why
    plant, _ = sim_params.plant(load_robot(), load_surface(opts.surface))
    for key, value in client.measured(plant, sim_params.control_period).items():
        if value is not None or key != "max_pitch":
            setattr(summary, key, value)
    complete = metrics.covered(summary.truth_coverage)
    summary.peak_energy = client.peak_energy if math.isfinite(client.peak_energy) and complete else None
    if not complete:
        summary.message += (f" (ground truth of {100 * summary.truth_coverage:.0f} % of the attempt's samples "
                            "reached this process: no figures from it)")
    summary.max_pitch_error = client.pitch_error()
    summary.retried = client.retried()
    summary.sim_time = max(client.t, 0.0)
    summary.kill = killer.record()
    if client.friction is not None:
        summary.mu_t_estimate, sigma = client.friction
        summary.mu_t_sigma = sigma if math.isfinite(sigma) else None


SERVICE_TIMEOUT = 30.0   # [s] of wall time for rhex_sim/start to answer


def _call(client: _Client, executor, service, procs, timeout: float = SERVICE_TIMEOUT):
    """Call a Trigger service; a TrialError if it has not answered within timeout (a frozen simulator)."""
    future = service.call_async(Trigger.Request())
    deadline = time.monotonic() + timeout
    while not future.done():
        executor.spin_once(timeout_sec=0.02)
        check_alive(procs)
        if time.monotonic() > deadline:
            service.remove_pending_request(future)
            raise TrialError(f"{service.srv_name} did not answer within {timeout:g} s of wall time (node logs: "
                             f"logs/ in the bag folder)")


def _start_when_connected(client: _Client, executor, recorder: BagRecorder, procs, t_wall, wall_timeout, stop):
    """Start the (paused) simulator once every node is up and every recorded topic has its publisher (not
    after stop())."""
    start = client.start
    wanted = [t for t in recorder.counts if not t.startswith("/self_right")]
    while time.monotonic() - t_wall < wall_timeout:
        if stop():
            return
        executor.spin_once(timeout_sec=0.02)
        check_alive(procs)
        names = set(client.get_node_names())
        if (set(NODES) <= names and start.service_is_ready() and client.action.server_is_ready()
                and all(client.count_publishers(t) > 0 for t in wanted)):
            break
    else:
        raise TrialError(f"the nodes did not come up within {wall_timeout} s")
    executor.spin_once(timeout_sec=0.1)  # let the matching finish
    _call(client, executor, start, procs)


_WAIT = "wait"  # a drive step's verdict: this turn is over, spin again


@dataclass
class _Finished:
    """A drive step's verdict: the drive is over, with the action's result (None: none came, and why)."""

    result: object = None
    why: str = "stopped before the result"


def _drive(client: _Client, executor, opts: TrialOptions, killer: Killer, t_wall: float, stop) -> _Finished:
    """Spin until the action result, a timeout or stop(); returns the verdict (its result None: none came)."""
    goal = _Autonomous(client, opts) if opts.autonomous else _Goal(client, executor, opts, killer)
    stall = _StallWatch(client, opts)
    while time.monotonic() - t_wall < opts.wall_timeout and not stop():
        executor.spin_once(timeout_sec=0.01)
        verdict = goal.turn()
        if isinstance(verdict, _Finished):
            return verdict
        stall.check()
    return _Finished()


STARTUP_STALL = 60.0   # [s] of wall time: the stall limit until the controller first answers


class _StallWatch:
    """Ends the trial (TrialError) once sim time has not advanced for stall_timeout of wall time; before it
    first advanced for STARTUP_STALL at least: a graph whose subscriptions are still matching is coming up,
    not stalled (a five-process graph on a loaded machine answered its first sample after more than 10 s;
    the simulator offers it again meanwhile). Not the optimizer's first answer: under load the duty mapper
    had not matched its torque topic when that came, and the trial ended 3 s later at t = 0."""

    def __init__(self, client: _Client, opts: TrialOptions):
        self.client, self.opts = client, opts
        self.t_seen, self.wall_seen = client.t, time.monotonic()

    def check(self):
        client, opts = self.client, self.opts
        live = client.t_first is not None and client.t > client.t_first   # a sample was answered and stepped on
        limit = opts.stall_timeout if live else max(opts.stall_timeout, STARTUP_STALL)
        if client.t != self.t_seen:
            self.t_seen, self.wall_seen = client.t, time.monotonic()
        elif time.monotonic() - self.wall_seen > limit:
            if opts.realtime:   # the simulator steps on the wall clock: no sample for this long is a dead graph
                raise TrialError(f"no sample from rhex_sim for {limit:g} s of wall time after t = "
                                 f"{client.t:.3f} s (node logs: logs/ in the bag folder)")
            says = f"; rhex_sim says: {client.sim_lockstep}" if client.sim_lockstep else ""
            raise TrialError(f"sim time stopped at t = {client.t:.3f} s for {limit:g} s of wall "
                             f"time: waiting for {waited_on(client)}{says} (node logs: logs/ in the bag folder)")


def waited_on(client) -> str:
    """Which part of the chain has not answered the newest sample (the ground truth's)."""
    t = client.t
    if not math.isfinite(t):
        return "rhex_sim (no sample yet)"
    if not client.attitude or (max(client.attitude) - (getattr(client, "t0_ns", 0) or 0)) * 1e-9 < t - 1e-9:
        return "attitude_estimator (no rhex/attitude for the newest sample)"
    if client.t_answered < t - 1e-9:
        return "toe_stiction_detector or thrust_optimizer (no rhex/hip_torque for the newest sample)"
    return "duty_mapper or rhex_sim (the newest sample was answered up to rhex/hip_torque)"


def state_verdict(m: FlipState, duration: float, how: str):
    """A final FlipState (FLIPPED or ABORTED) as the SelfRight.Result a goal's server would send."""
    flipped = m.phase == FlipState.FLIPPED
    return SelfRight.Result(success=flipped, thrusts=m.thrust_count, max_pitch=m.max_pitch, duration=duration,
                            message=f"{m.outcome or ('flipped' if flipped else 'aborted')} ({how})")


class _Autonomous:
    """No goal: wait for the attempt thrust_optimizer's auto_right starts, and its end (FLIPPED or ABORTED),
    or sim_timeout after the delay it should have taken; the verdict is a SelfRight.Result as a goal's."""

    def __init__(self, client: _Client, opts: TrialOptions):
        self.client, self.opts = client, opts

    def turn(self):
        c, opts = self.client, self.opts
        end = c.auto_end
        if end is not None:
            t_end = c.trial_time(stamp_ns(end.header.stamp))
            return _Finished(state_verdict(end, t_end - c.auto_start, "auto_right"))
        if c.auto_start is None and c.t > opts.rest_before_goal + opts.sim_timeout:
            raise TrialError(f"auto_right started no flip in {c.t:.1f} s of sim time (robot not at rest on its "
                             f"back?)")
        if c.auto_start is not None and c.t - c.auto_start > opts.sim_timeout:
            return _Finished()
        return _WAIT


FINAL_STATUS = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED", GoalStatus.STATUS_ABORTED: "ABORTED",
                GoalStatus.STATUS_CANCELED: "CANCELED"}
RESULT_RETRY = 1.0   # [s] of wall time
RESULT_GRACE = 3.0   # [s] of wall time after the final FlipState before its verdict stands in for the result


class _Goal:
    """The self_right goal through one drive: sent, refused and retried, accepted, answered, or lost
    with a killed thrust_optimizer and sent again once its restart answers.

    Each step of turn() returns None to go on to the next step, or a verdict (_WAIT, _Finished).
    """

    def __init__(self, client: _Client, executor, opts: TrialOptions, killer: Killer):
        self.client, self.executor, self.opts, self.killer = client, executor, opts, killer
        self.goal_future = self.result_future = None
        self.t_goal = self.next_try = self.t_sent = None
        self.handle, self.result_asked = None, 0.0
        self.lost = False  # the optimizer holding the goal was killed
        self.wall_status_final: float | None = None   # [s] monotonic time the goal's status was first seen final

    def turn(self):
        """One turn of the drive loop, after a spin: the kill plan, then the goal's next step."""
        self._follow_kill_plan()
        for step in (self._recover_lost_goal, self._verdict_from_state, self._await_result, self._await_acceptance):
            verdict = step()
            if verdict is not None:
                return verdict
        self._send_when_ready()
        return _WAIT

    def _follow_kill_plan(self):
        killer = self.killer
        was_down = killer.down
        killer.poll(self.client)
        killer.check_alive()
        if killer.down and not was_down and killer.plan.node == "thrust_optimizer":
            self.goal_future = self.result_future = None
            self.lost = True

    def _recover_lost_goal(self):
        """Without a restart, end after_kill later; with one, wait until the new optimizer answers."""
        if not self.lost:
            return None
        client, killer, opts = self.client, self.killer, self.opts
        if killer.plan.restart_delay is None:
            return _Finished() if client.t - killer.t_kill > opts.after_kill else _WAIT
        if not killer.steady(client):   # down, restarted and not yet answering, or not yet every sample
            if not killer.down and time.monotonic() - killer.wall_first_restart > opts.rejoin_timeout:
                raise TrialError(f"the restarted thrust_optimizer did not answer every sample for {REJOIN_STEADY:g} s "
                                 f"of sim time within {opts.rejoin_timeout:g} s of wall time ({killer.restarts} "
                                 f"start(s)): restarted at t = {killer.t_restart:.3f} s, samples seen up to "
                                 f"{client.t:.3f} s, answered up to {client.t_answered:.3f} s, without a gap since "
                                 f"{client.t_answered_run:.3f} s (node logs: logs/ in the bag folder)")
            return _WAIT
        self.lost, self.next_try = False, client.t
        return None

    def _verdict_from_state(self):
        """The final FlipState's verdict once RESULT_GRACE of wall time has passed without the result (or the
        acceptance): in real time on a slow 2-core machine the action's service answers came seconds late or
        never while the topics kept flowing (the robot flipped, the status said SUCCEEDED). Without that state
        (a client seconds behind lost the one-sample ABORTED from its subscription's history), the goal's final
        status gives the verdict, RESULT_GRACE after it was first seen."""
        client = self.client
        if self.goal_future is None or self.lost:
            return None
        if self.result_future is not None and self.result_future.done():
            return None
        if client.final is not None:
            late = time.monotonic() - client.wall_final > RESULT_GRACE
            return _Finished(client.result_from_state()) if late else None
        status = self.handle.status if self.handle is not None else None
        if status not in FINAL_STATUS:
            return None
        if self.wall_status_final is None:
            self.wall_status_final = time.monotonic()
        if time.monotonic() - self.wall_status_final > RESULT_GRACE:
            return _Finished(client.result_from_status(status))
        return None

    def _await_result(self):
        """The result; asked for again once the goal's status is final and no answer came within
        RESULT_RETRY of wall time (a service response can be lost while the server's writer has not yet
        matched the client's reader: measured in real time on a slower machine, the robot flipped, the status
        said SUCCEEDED and the first answer never came)."""
        if self.result_future is None:
            return None
        if self.result_future.done():
            return _Finished(self.result_future.result().result)
        if self.handle.status in FINAL_STATUS and time.monotonic() - self.result_asked > RESULT_RETRY:
            self.result_future, self.result_asked = self.handle.get_result_async(), time.monotonic()
        if self.client.t - self.t_goal > self.opts.sim_timeout:
            return _Finished()
        return _WAIT

    def _await_acceptance(self):
        """Accepted: resume the paused simulator. Refused: a fault in lockstep with nothing killed, else sent
        again 50 ms of sim time later. Unanswered for sim_timeout of sim time (real time: the simulator steps
        on; lockstep pauses for the answer): the drive ends. A real-time trial on a loaded 2-core machine had
        its answer seconds late and ran on to the 300 s wall timeout with the robot at rest."""
        if self.goal_future is None:
            return None
        client, opts = self.client, self.opts
        if not self.goal_future.done():
            if client.t - self.t_sent > opts.sim_timeout:
                return _Finished(why=f"the self_right goal sent at t = {self.t_sent:.3f} s was neither accepted "
                                     f"nor refused within {opts.sim_timeout:g} s of sim time")
            return _WAIT
        handle = self.goal_future.result()
        if handle.accepted:
            self.handle, self.result_asked = handle, time.monotonic()
            self.result_future, self.t_goal = handle.get_result_async(), client.t
            if not opts.realtime:
                _call(client, self.executor, client.start, self.killer.procs)  # resume the paused simulator
            return _WAIT
        if not opts.realtime and self.killer.t_kill is None:
            raise TrialError(f"the self_right goal was refused at t = {client.t:.3f} s (robot not at rest?)")
        self.goal_future, self.next_try = None, client.t + 0.05
        return None

    def _send_when_ready(self):
        # Lockstep: the simulator pauses at rest_before_goal (graph parameter pause_at) and
        # the goal goes once the optimizer has answered that sample: the same sample in every run.
        client, opts, killer = self.client, self.opts, self.killer
        t_seen = client.t if opts.realtime else client.t_answered
        ready = t_seen >= opts.rest_before_goal - 1e-6 and (self.next_try is None or client.t >= self.next_try)
        if ready and client.action.server_is_ready():
            t_first = opts.rest_before_goal if killer.t_restart is None else killer.t_restart
            if self.next_try is not None and client.t > t_first + 5.0:
                raise TrialError("the self_right goal was refused for 5 s of sim time (robot not at rest?)")
            goal = SelfRight.Goal(controller=opts.controller, max_thrusts=opts.max_thrusts)
            client.expect_attempt()
            self.goal_future, self.t_sent = client.action.send_goal_async(goal), client.t


def _linger(executor, client, opts: TrialOptions, t_wall: float, killer: Killer):
    """Record opts.after_flip more seconds of sim time after the flip's final state (the result's arrival,
    until that state's message has come). The end is a sample's stamp, not an arrival: the same in every
    lockstep run. A simulator that stops ends the trial here too: its silence can bring the result first
    (the optimizer aborts on stale inputs)."""
    t_result = client.t
    stall = _StallWatch(client, opts)

    def t_end():
        return (client.t_final if client.t_final is not None else t_result) + opts.after_flip
    while client.t < t_end() and time.monotonic() - t_wall < opts.wall_timeout:
        executor.spin_once(timeout_sec=0.01)
        killer.poll(client)
        stall.check()
