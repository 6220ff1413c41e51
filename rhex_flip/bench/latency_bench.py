"""Loop latency of the node suite at 500 Hz in real time: IMU sample stamp -> the duty that answers it.

Run: ``python -m rhex_flip.bench.latency_bench [--duration 60] [--mode both|separate|single|composed|floor]``.

The five nodes run in real time (rhex_sim clock_mode realtime, 500 Hz on the
wall clock), first as five processes from the installed executables, then
(the same run) in one process (trial.graph.InProcessGraph); --mode composed
runs rhex_sim and flip_controller (the robot's set-up: hardware driver and the
composed controller) as two processes. A bench node
subscribes imu/data_raw and motor/duty; MotorDuty.header.stamp is the stamp
of the IMU sample it answers, so the latency of a sample is the receipt time
of its duty here minus its stamp (both the system clock). The window opens
once a first duty has come (the chain's endpoints matched). After 1 s a
SelfRight goal is sent (retried until accepted), so the run holds a flip:
the LP cycles are in the figures, the rest is the robot standing.

--realtime-priority N and --pin give the node processes the executables'
realtime_priority and cpu_affinity (nodes/scheduling.py), to measure each
against the default scheduler in the same session.

Printed per set-up: latency p50 / p99 / max over all answered samples and
over the flip (goal to result), missed periods (IMU samples that no duty
answered, plus the simulator's late ticks), and CPU per process from
/proc/<pid>/stat over the measured window (in one process: that process,
bench node included). Targets: p99 <= 2 ms, 0 missed periods, <= 100 % of
one core in all for the five processes. Not a timed test: figures on a
shared machine vary; --duration 5 is a smoke run.

--mode floor measures what the five-process graph costs with nodes that
compute nothing: the same topics, message types and subscriptions, each
stand-in answering its primary input with an empty message of its output
type (the simulator's stand-in publishes joint states and IMU samples at
500 Hz, battery at 50 Hz, and times the duty that comes back). What the real
nodes need beyond it is their own work; what it needs is the price of
Python nodes passing messages through DDS on this machine.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.time import Time
from sensor_msgs.msg import BatteryState, Imu, JointState
from std_srvs.srv import Trigger

from rhex_flip import suite
from rhex_flip.nodes.base import make_executor, spin
from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.nodes.scheduling import SchedulingSettings, scheduled
from rhex_flip.trial.graph import InProcessGraph, graph_parameters, parameter_files
from rhex_flip.trial.processes import executable, node_commands, start_processes, stop_processes
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import MotorDuty

TICK = os.sysconf("SC_CLK_TCK")
PERIOD_NS = 2_000_000


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (/proc/<pid>/stat fields 14, 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


@dataclass
class Result:
    setup: str
    duration: float
    samples: int = 0
    answered: int = 0
    missed_answers: int = 0
    late_ticks: int = 0
    latency_ms: dict = field(default_factory=dict)       # p50, p99, max over all
    flip_latency_ms: dict = field(default_factory=dict)  # the same over the flip (goal to result)
    flip: str = ""
    cpu_percent: dict = field(default_factory=dict)      # process -> % of one core

    @property
    def missed(self) -> int:
        return self.missed_answers + self.late_ticks


class _Bench:
    """The bench node: receipt times of duties, the IMU stamps, the goal, the sim's diagnostics."""

    def __init__(self, context):
        self.node = rclpy.create_node("latency_bench", context=context)
        self.imu: list[int] = []
        self.duty: dict[int, int] = {}  # stamp -> receipt time [ns], first answer
        self.late_ticks = 0
        self.node.create_subscription(Imu, "imu/data_raw", lambda m: self.imu.append(stamp_ns(m.header.stamp)), 100)
        self.node.create_subscription(MotorDuty, "motor/duty", self.on_duty, 100)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 100)
        self.start = self.node.create_client(Trigger, "rhex_sim/start")
        self.action = ActionClient(self.node, SelfRight, "self_right")
        self.recording = False
        self.answered = False   # a duty has come: the chain from the simulator to the duty mapper is matched

    def on_duty(self, m: MotorDuty):
        self.answered = True
        if self.recording:
            self.duty.setdefault(stamp_ns(m.header.stamp), time.time_ns())

    def on_diag(self, m: DiagnosticArray):
        for st in m.status:
            if st.name.startswith("rhex_sim:"):
                self.late_ticks = int({kv.key: kv.value for kv in st.values}.get("late_ticks", 0))


CHAIN_TIMEOUT = 60.0   # [s] for the first answer: matching the chain's endpoints took over 3 s on a loaded machine


def _spin_for(executor, seconds: float, until=lambda: False):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        executor.spin_once(timeout_sec=0.01)
    return until()


def _measure(executor, bench: _Bench, duration: float, pids: dict, setup: str, sim_node=None) -> Result:
    """Start the (paused) simulator, send the goal after 1 s, record `duration` seconds."""
    if not _spin_for(executor, 60.0, lambda: bench.start.service_is_ready() and bench.action.server_is_ready()
                     and bench.node.count_publishers("motor/duty") > 0 and bench.node.count_publishers("imu/data_raw") > 0):
        raise RuntimeError(f"{setup}: the nodes did not come up")
    _spin_for(executor, 0.5)  # let the remaining matching finish
    fut = bench.start.call_async(Trigger.Request())
    _spin_for(executor, 10.0, fut.done)
    if not _spin_for(executor, CHAIN_TIMEOUT, lambda: bench.answered):
        raise RuntimeError(f"{setup}: no duty answered the simulator's samples within {CHAIN_TIMEOUT:g} s")
    _spin_for(executor, 0.2)
    late0 = bench.late_ticks if sim_node is None else sim_node.diag.counters.get("late_ticks", 0)
    cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
    t0_wall, t0 = time.time_ns(), time.monotonic()
    bench.imu.clear()
    bench.recording = True
    goal = result = None
    t_goal = t_result = None
    next_goal = t0 + 1.0
    while time.monotonic() - t0 < duration:
        executor.spin_once(timeout_sec=0.01)
        now = time.monotonic()
        if goal is None and now >= next_goal and t_goal is None:
            goal = bench.action.send_goal_async(SelfRight.Goal())
        elif goal is not None and goal.done() and result is None:
            if goal.result().accepted:
                result, t_goal = goal.result().get_result_async(), time.time_ns()
            else:
                goal, next_goal = None, now + 0.2
        elif result is not None and result.done() and t_result is None:
            t_result = time.time_ns()
    wall = time.monotonic() - t0
    cpu = {n: 100.0 * (cpu_seconds(p) - cpu0[n]) / wall for n, p in pids.items()}
    bench.recording = False
    _spin_for(executor, 1.2)  # the last diagnostics
    late = (bench.late_ticks if sim_node is None else sim_node.diag.counters.get("late_ticks", 0)) - late0
    # Samples of the window whose answer had time to come (the last 20 ms excluded).
    stamps = np.array(sorted(s for s in set(bench.imu) if t0_wall <= s <= t0_wall + int(wall * 1e9) - 20_000_000))
    lat = np.array([bench.duty[s] - s for s in stamps if s in bench.duty]) * 1e-6
    res = Result(setup, wall, samples=len(stamps), answered=len(lat), missed_answers=len(stamps) - len(lat),
                 late_ticks=int(late), cpu_percent=cpu)
    res.latency_ms = _percentiles(lat)
    if t_goal is not None:
        end = t_result or t0_wall + int(wall * 1e9)
        flip = np.array([bench.duty[s] - s for s in stamps if t_goal <= s <= end and s in bench.duty]) * 1e-6
        res.flip_latency_ms = _percentiles(flip)
        if result is not None and result.done():
            r = result.result().result
            res.flip = f"{'flipped' if r.success else 'no flip'} ({r.thrusts} thrust(s), {r.message})"
        else:
            res.flip = "no result within the run"
    else:
        res.flip = "goal not accepted within the run"
    return res


def _percentiles(values) -> dict:
    if len(values) == 0:
        return {}
    return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
            "max": float(np.max(values))}


def scheduling_overrides(priority: int, pin: bool) -> tuple[dict, str]:
    """Per-node realtime_priority / cpu_affinity (rhex_sim on the first CPU, the controller nodes on the last),
    and how the set-up's name says it."""
    cpus = sorted(os.sched_getaffinity(0))
    overrides, said = {}, []
    for name in suite.NODES:
        values = {}
        if priority:
            values["realtime_priority"] = priority
        if pin:
            values["cpu_affinity"] = [cpus[0] if name == "rhex_sim" else cpus[-1]]
        if values:
            overrides[name] = values
    if priority:
        said.append(f"SCHED_FIFO {priority}")
    if pin:
        said.append(f"rhex_sim on CPU {cpus[0]}, controller on CPU {cpus[-1]}")
    return overrides, "".join(f", {x}" for x in said)


def run_separate(duration: float, composed: bool = False, priority: int = 0, pin: bool = False) -> Result:
    """Five node processes or, composed, rhex_sim and flip_controller (the four controller nodes in one)."""
    overrides, said = scheduling_overrides(priority, pin)
    with tempfile.TemporaryDirectory(prefix="rhex_bench_") as tmp:
        doc = graph_parameters(clock_mode="realtime", overrides=overrides)
        commands = node_commands(parameter_files("linoleum", doc, tmp), composed)
        procs = start_processes(commands, Path(tmp))
        # The bench timestamps each duty on receipt: with the nodes under SCHED_FIFO it runs one priority above
        # them, so that it does not wait behind what it measures.
        bench_scheduling = SchedulingSettings(min(priority + 1, 99) if priority else 0)
        try:
            context = rclpy.Context()
            rclpy.init(context=context)
            executor = make_executor(context)
            bench = _Bench(context)
            executor.add_node(bench.node)
            pids = {n: p.pid for n, p in procs.items()}
            pids["bench (this process)"] = os.getpid()
            with scheduled(bench_scheduling) as problems:
                if problems:
                    raise RuntimeError("; ".join(problems))
                res = _measure(executor, bench, duration, pids, ("2 processes: rhex_sim + flip_controller" if composed
                                                                 else "5 processes") + said)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f"node process(es) exited: {', '.join(dead)}")
            bench.node.destroy_node()
            context.try_shutdown()
            return res
        finally:
            stop_processes(procs)


def run_single(duration: float) -> Result:
    with InProcessGraph(clock_mode="realtime") as g:
        bench = _Bench(g.context)
        g.add_node(bench.node)
        res = _measure(g.executor, bench, duration, {"one process (5 nodes + bench)": os.getpid()}, "1 process",
                       sim_node=g.nodes["rhex_sim"])
        bench.node.destroy_node()
        return res


# The controller nodes' subscriptions and their one per-sample output (rhex/flip_state and imu/data
# only go to subscribers, none here), from the suite's catalogue.
FLOOR_NODES = suite.CONTROLLER_NODES


def floor_node(name: str) -> int:
    """One stand-in controller node (a process of --mode floor): answers its primary input, keeps the others."""
    entry = suite.NODES[name]
    topic, msg_type = entry.inputs[0], suite.message_class(entry.inputs[0])
    others = [(t, suite.message_class(t)) for t in entry.inputs[1:]]
    out_topic, out_type = entry.output, suite.message_class(entry.output)
    rclpy.init()
    node = rclpy.create_node(name)
    pub = node.create_publisher(out_type, out_topic, 10)
    kept = {}

    def answer(m):
        out = out_type()
        out.header.stamp = m.header.stamp
        pub.publish(out)
    node.create_subscription(msg_type, topic, answer, 10)
    for t, ty in others:
        node.create_subscription(ty, t, lambda m, t=t: kept.__setitem__(t, m), 10)
    executor = make_executor()
    executor.add_node(node)
    try:
        spin(executor)
    except KeyboardInterrupt:
        pass
    return 0


def run_floor(duration: float) -> Result:
    """The five-process graph with nodes that compute nothing (see the module's docstring)."""
    with tempfile.TemporaryDirectory(prefix="rhex_floor_") as tmp:
        procs = start_processes({n: [sys.executable, "-m", "rhex_flip.bench.latency_bench", "--floor-node", n]
                                  for n in FLOOR_NODES}, Path(tmp))
        try:
            return _measure_floor(duration, procs)
        finally:
            stop_processes(procs)


def _measure_floor(duration: float, procs: dict) -> Result:
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("rhex_sim_floor", context=context)
        pub_js = node.create_publisher(JointState, "joint_states", 10)
        pub_imu = node.create_publisher(Imu, "imu/data_raw", 10)
        pub_bat = node.create_publisher(BatteryState, "battery", 10)
        duty, sent, ticks = {}, [], []
        node.create_subscription(MotorDuty, "motor/duty", lambda m: duty.setdefault(stamp_ns(m.header.stamp),
                                                                                    time.time_ns()), 10)
        names = [f"hip_{k}" for k in range(6)]

        def tick():
            ticks.append(time.monotonic_ns())
            t = time.time_ns()
            stamp = Time(nanoseconds=t).to_msg()
            js = JointState(name=names, position=[0.0] * 6, velocity=[0.0] * 6, effort=[0.0] * 6)
            js.header.stamp = stamp
            imu = Imu()
            imu.header.stamp = stamp
            pub_js.publish(js)
            pub_imu.publish(imu)
            if len(ticks) % 10 == 0:
                bat = BatteryState(voltage=24.0)
                bat.header.stamp = stamp
                pub_bat.publish(bat)
            sent.append(t)
        executor = make_executor(context)
        executor.add_node(node)
        if not _spin_for(executor, 60.0, lambda: all(node.count_subscribers(t) > 0 for t in
                                                      ("joint_states", "imu/data_raw", "battery"))
                         and node.count_publishers("motor/duty") > 0):
            raise RuntimeError("floor: the stand-in nodes did not come up")
        _spin_for(executor, 1.0)
        node.create_timer(PERIOD_NS * 1e-9, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not _spin_for(executor, CHAIN_TIMEOUT, lambda: bool(duty)):
            raise RuntimeError(f"floor: no duty answered the samples within {CHAIN_TIMEOUT:g} s")
        _spin_for(executor, 1.0)
        pids = {n: p.pid for n, p in procs.items()}
        pids["rhex_sim stand-in (this process)"] = os.getpid()
        cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
        t0, sent[:], ticks[:] = time.monotonic(), [], []
        _spin_for(executor, duration)
        wall = time.monotonic() - t0
        cpu = {n: 100.0 * (cpu_seconds(p) - cpu0[n]) / wall for n, p in pids.items()}
        stamps = sent[:-10]  # the last 20 ms: answers may still be on the way
        lat = np.array([duty[s] - s for s in stamps if s in duty]) * 1e-6
        late = int(np.sum(np.diff(ticks) > 1.5 * PERIOD_NS)) if len(ticks) > 1 else 0
        res = Result("floor: 5 processes, nodes that compute nothing", wall, samples=len(stamps), answered=len(lat),
                     missed_answers=len(stamps) - len(lat), late_ticks=late, cpu_percent=cpu,
                     flip="(no flip: nothing computes)")
        res.latency_ms = _percentiles(lat)
        node.destroy_node()
        return res
    finally:
        context.try_shutdown()


def report(r: Result) -> str:
    def lat(d):
        return "-" if not d else f"{d['p50']:.3f} / {d['p99']:.3f} / {d['max']:.3f} ms"
    nodes_cpu = sum(v for k, v in r.cpu_percent.items() if not k.startswith("bench"))
    lines = [f"== {r.setup}, {r.duration:.1f} s real time at 500 Hz",
             f"  samples {r.samples}, answered {r.answered}",
             f"  latency p50 / p99 / max: {lat(r.latency_ms)}   (target p99 <= 2 ms)",
             f"  during the flip:         {lat(r.flip_latency_ms)}   {r.flip}",
             f"  missed periods: {r.missed} ({r.missed_answers} unanswered samples, {r.late_ticks} late sim ticks)"
             f"   (target 0)",
             "  CPU [% of one core]: " + ", ".join(f"{k} {v:.1f}" for k, v in r.cpu_percent.items()),
             f"  CPU of the nodes in all: {nodes_cpu:.1f} %   (target <= 100 %)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="latency_bench", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="[s] of measurement per set-up (default 60)")
    p.add_argument("--mode", choices=("both", "separate", "single", "composed", "floor"), default="both",
                   help="both: separate then single; composed: rhex_sim + flip_controller (2 processes); "
                        "floor: the five-process graph with nodes that compute nothing (the price of DDS)")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                   help="the node processes' realtime_priority (SCHED_FIFO 1-99; default 0: off); separate and "
                        "composed")
    p.add_argument("--pin", action="store_true", help="cpu_affinity: rhex_sim on the first CPU, the controller "
                                                      "process(es) on the last; separate and composed")
    p.add_argument("--json", action="store_true", help="also print the results as one JSON line, the last")
    p.add_argument("--floor-node", choices=tuple(FLOOR_NODES), help=argparse.SUPPRESS)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.floor_node:
        return floor_node(args.floor_node)
    if args.duration < 1.0:
        print("latency_bench: --duration must be at least 1 s", file=sys.stderr)
        return 2
    if not 0 <= args.realtime_priority <= 99:
        print("latency_bench: --realtime-priority must be 0-99", file=sys.stderr)
        return 2
    if (args.realtime_priority or args.pin) and args.mode not in ("separate", "composed"):
        print("latency_bench: --realtime-priority and --pin apply to --mode separate or composed", file=sys.stderr)
        return 2
    results = []
    if args.mode in ("both", "separate"):
        results.append(run_separate(args.duration, priority=args.realtime_priority, pin=args.pin))
        print(report(results[-1]), flush=True)
    if args.mode in ("both", "single"):
        results.append(run_single(args.duration))
        print(report(results[-1]), flush=True)
    if args.mode == "composed":
        results.append(run_separate(args.duration, composed=True, priority=args.realtime_priority, pin=args.pin))
        print(report(results[-1]), flush=True)
    if args.mode == "floor":
        results.append(run_floor(args.duration))
        print(report(results[-1]), flush=True)
    if args.json:
        print(json.dumps([dict(r.__dict__, missed=r.missed) for r in results]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
