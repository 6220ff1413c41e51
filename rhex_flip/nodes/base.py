"""What every rhex_flip node shares: parameters declared from the core's specs, diagnostics, main().

A node's parameters are the fields of core config dataclasses (rhex_flip.spec):
declare_config declares them with descriptors (description with unit,
range, read-only) and returns the config the core validated, so a bad value
stops the node at start with the message the core gives (naming the parameter
and the range), and a run-time change the spec refuses is refused with it.
"""
from __future__ import annotations

import dataclasses
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from rhex_flip import spec
from rhex_flip.model import params as P
from rhex_flip.nodes import scheduling
from rhex_flip.nodes.local_bus import LocalBus
from rhex_flip.spec import ParameterError, param

_TYPES = {"bool": Parameter.Type.BOOL, "int": Parameter.Type.INTEGER, "float": Parameter.Type.DOUBLE,
          "str": Parameter.Type.STRING, "vector": Parameter.Type.DOUBLE_ARRAY,
          "int_list": Parameter.Type.INTEGER_ARRAY}
_RANGE_LIMIT = 1e300  # a one-sided range's open end in the descriptor


class StartupError(RuntimeError):
    """The node cannot start: a parameter or file is invalid."""


def _descriptor(s: spec.Spec, k: str, read_only: bool, note: str = "") -> ParameterDescriptor:
    text = s.description() + (f" [{note}]" if note else "")
    desc = ParameterDescriptor(description=text, read_only=read_only, type=_TYPES[k].value)
    if s.bounded and k in ("int", "float"):
        lo = -_RANGE_LIMIT if s.lo is None else s.lo
        hi = _RANGE_LIMIT if s.hi is None else min(s.hi, _RANGE_LIMIT)
        if k == "int":
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc


def _from_ros(k: str, value):
    return list(value) if k in ("vector", "int_list") and value is not None else value


def _to_ros(k: str, value):
    if k == "int_list":
        return [int(v) for v in value]
    return [float(v) for v in value] if k == "vector" else value


RESTART = "read-only: takes effect at restart"


def declare_config(node: Node, cls, prefix: str | None = None, defaults=None, read_only: bool = False,
                   complete: bool = False, apply=None, takes_effect: str = ""):
    """Declare the node parameters of a config class from its spec; returns the validated config.

    Names are prefix (default: the class's PREFIX) + each field's ROS name. A
    value the node is given (parameter file, override) is taken as is; the
    others are the field's default, or defaults[field] for fields without one
    (defaults: a mapping, or a callable giving it, called only if a value is
    needed; its keys that are no parameter, e.g. SimParams.robot_override, go
    to the constructor). complete: the node must be given all of the
    parameters or none (a surface is one unit). The config's own validation
    decides; its ParameterError becomes a StartupError.

    Run time: with apply(new_config) -> reason, a change is checked against
    the same spec (one the config refuses is refused with its reason, the old
    value stays) and handed to apply, which uses it (when: takes_effect, in
    the description) or refuses it with its reason ("" : accepted). Without
    apply the parameters are read-only: they take effect at restart.
    """
    read_only = read_only or apply is None
    note = RESTART if read_only else takes_effect
    prefix = spec.prefix_of(cls) if prefix is None else prefix
    table = [(f, s, spec.kind(cls, f), prefix + s.ros_name(f)) for f, s in spec.specs(cls).items() if s.declared]
    given = {}
    for f, s, k, name in table:  # declared by type: a value is there only if the node was given one
        try:
            value = node.declare_parameter(name, _TYPES[k], ParameterDescriptor(description=s.description())).value
        except ParameterException as exc:
            raise StartupError(f"parameter '{name}': {exc}") from None
        if value is not None:
            given[f] = _from_ros(k, value)
    missing = [name for f, _, _, name in table if f not in given]
    if complete and given and missing:
        raise StartupError(f"parameters incomplete: missing {', '.join(missing)} (give every {prefix}* "
                           f"parameter or none)")
    values = dict(given)
    if missing:
        base = dict(defaults() if callable(defaults) else defaults or {})
        values = {**base, **given}
    elif isinstance(defaults, dict):
        values = {**defaults, **given}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unset = [name for f, _, _, name in table if f not in values and fields[f].default is dataclasses.MISSING]
    if unset:
        raise StartupError(f"missing parameter(s): {', '.join(unset)}")
    try:
        config = cls(**values)
    except ParameterError as exc:
        raise StartupError(str(exc)) from None
    defaulted = [Parameter(name, _TYPES[k], _to_ros(k, getattr(config, f))) for f, _, k, name in table
                 if f not in given]
    for result in node.set_parameters(defaulted):
        if not result.successful:
            raise StartupError(f"cannot set a default of {cls.__name__}: {result.reason}")
    for f, s, k, name in table:
        node.set_descriptor(name, _descriptor(s, k, read_only, note))
    if apply is not None:
        _apply_what_the_spec_allows(node, config, {name: (f, k) for f, _, k, name in table}, apply)
    return config


def _apply_what_the_spec_allows(node: Node, config, names: dict, apply) -> None:
    """Run-time changes: the config with the new values must validate (ranges, choices, cross-checks), then
    apply() takes it or says why not."""
    def on_set(params):
        changes = {names[p.name][0]: _from_ros(names[p.name][1], p.value) for p in params if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        current = {f: _from_ros(k, node.get_parameter(name).value) for name, (f, k) in names.items()}
        try:
            new = dataclasses.replace(config, **{**current, **changes})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        reason = apply(new)
        return SetParametersResult(successful=not reason, reason=reason or "")
    node.add_on_set_parameters_callback(on_set)


def declare_scheduling(node: Node) -> scheduling.SchedulingSettings:
    """realtime_priority, cpu_affinity (read-only): main() applies them to the process the node runs in."""
    return declare_config(node, scheduling.SchedulingSettings)


def declare_robot(node: Node) -> P.RobotParams:
    """robot.* (read-only; defaults: the installed config/robot.yaml)."""
    return declare_config(node, P.RobotParams, defaults=lambda: _file_section(P.config_dir() / "robot.yaml", "robot"),
                          read_only=True)


PRIOR_SURFACE = "linoleum"   # the surface values a node starts from when it is given none


def declare_surface(node: Node, default_surface: str = PRIOR_SURFACE) -> P.SurfaceParams:
    """surface.* (read-only; defaults: config/surfaces/linoleum.yaml, the prior, and the node says so).

    A surface is one unit: parameters that give some surface.* values must give
    all of them (else a file missing mu_t would silently run with linoleum's).
    """
    prior = []

    def defaults():
        prior.append(default_surface)
        return _file_section(P.surface_path(default_surface), "surface")
    surface = declare_config(node, P.SurfaceParams, read_only=True, complete=True, defaults=defaults)
    if prior:
        node.get_logger().warning(
            f"no surface.* parameters (no config/surfaces file given): starting from the prior, {default_surface}'s "
            f"values (mu_t {surface.mu_t:g}, mu_b {surface.mu_b:g}, k_r {surface.k_r:g})"
            + ("; estimate_friction fits mu_t online in Thrust I" if node.get_name() == "thrust_optimizer" else ""))
    return surface


def _file_section(path, section: str) -> dict:
    try:
        return P.read_ros_parameters(path, section)
    except ParameterError as exc:
        raise StartupError(str(exc)) from None


@dataclasses.dataclass(frozen=True)
class SyncSettings:
    """What every node that pairs its inputs by stamp shares."""

    input_sync_timeout: float = param(0.005, "wait for every input of a sample (same stamp) this long, then use "
                                      "the newest; lockstep simulation sets it long so that runs are deterministic",
                                      "s", 0.0005, 5.0)

    def __post_init__(self):
        spec.validate(self)

    @property
    def sync_timeout_ns(self) -> int:
        return int(self.input_sync_timeout * 1e9)


SENSOR_QOS = ("sensor_data", "reliable")

# [samples] what the publishers of the 500 Hz streams keep (0.2 s). A reliable reader that falls behind (a
# recorder on a loaded machine, a UDP datagram lost) is served from this history; KEEP_LAST drops what is
# older, and with 10 a recorder lost 1-25 samples in a row under load. The loop's subscriptions keep 10.
STREAM_HISTORY = 100


def stream_qos() -> QoSProfile:
    """QoS of a 500 Hz stream's publisher: reliable, volatile, keep last STREAM_HISTORY."""
    return QoSProfile(depth=STREAM_HISTORY, reliability=ReliabilityPolicy.RELIABLE)


@dataclasses.dataclass(frozen=True)
class SensorQosSettings:
    """How the nodes subscribe to the robot's sensor topics (imu/data_raw, joint_states, battery)."""

    sensor_qos: str = param("sensor_data", "QoS of the sensor subscriptions: sensor_data (best effort, depth 10, "
                            "REP-2003: matches best-effort and reliable drivers alike) or reliable (a lockstep "
                            "simulation, where no sample may be lost)", choices=SENSOR_QOS)

    def __post_init__(self):
        spec.validate(self)


def declare_sensor_qos(node: Node) -> QoSProfile:
    """The QoS profile of the node's sensor subscriptions (read-only: takes effect at restart)."""
    reliability = ReliabilityPolicy.RELIABLE
    if declare_config(node, SensorQosSettings).sensor_qos == "sensor_data":
        reliability = qos_profile_sensor_data.reliability   # best effort; keep last 10 (rclpy's profile: 5)
    return QoSProfile(depth=10, reliability=reliability)


def declare_sync_timeout(node: Node) -> int:
    """[ns] how long a node waits for all inputs of a sample before using the newest it has (live: the node's
    StampSync, node.sync, takes a change at once)."""
    def apply(new: SyncSettings) -> str:
        node.sync.max_wait_ns = new.sync_timeout_ns
        return ""
    return declare_config(node, SyncSettings, apply=apply, takes_effect="applies at once").sync_timeout_ns


NO_INPUT = "no input: no sample handled this period"


class Diagnostics:
    """Publishes one DiagnosticStatus on /diagnostics at 1 Hz of wall time: rate, counters, last error.

    Wall time, not the node's clock: a lockstep simulation whose sim time
    stands still (a stalled graph) is when its health matters most.

    The level says how the node did in the period just past: ERROR when it
    had errors and did nothing else (it drops everything), WARN with the
    period's last error when it had one or when it handled no sample at all
    (NO_INPUT: a paused lockstep simulation, or inputs that stopped or never
    came), OK again once a period passes clean with samples.
    Counters and the last error (with its age) stay in the values; a peak
    (peak()) is the period's largest, reported only for a period that had one.
    """

    def __init__(self, node: Node, name: str, period: float = 1.0):
        self._node = node
        self._name = f"{node.get_name()}: {name}"
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.counters: dict[str, int] = {}
        self.values: dict[str, float] = {}
        self._peaks: dict[str, float] = {}   # the current period's largest of each peak()
        self.report: Callable[[], dict[str, str]] | None = None   # more values in words, asked at each publication
        self.last_error = ""
        self._last_error_t = None   # [s, monotonic] when last_error happened
        self._period_error = ""     # the last error of the current period ("" none)
        self._ticks = 0
        self._t0 = time.monotonic()
        self._logged = -math.inf  # [s, monotonic] of the last error logged
        node.create_timer(period, self._publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def tick(self):
        """Count one main-loop iteration (for the rate)."""
        self._ticks += 1

    def count(self, key: str, n: int = 1):
        self.counters[key] = self.counters.get(key, 0) + n

    def peak(self, key: str, value: float):
        """Keep the period's largest value of key (e.g. the age of the inputs a node acts on)."""
        if not value <= self._peaks.get(key, -math.inf):
            self._peaks[key] = value

    def error(self, message: str, key: str = "errors"):
        """Record an error: counted, kept as last_error, logged at most once a second.

        Throttled here: rclpy's throttle inspects the caller's frame and source file on
        every call (~0.3 ms), which a node erring each 2 ms cycle cannot afford.
        """
        self.count(key)
        self.last_error = self._period_error = message
        now = time.monotonic()
        self._last_error_t = now
        if now - self._logged >= 1.0:
            self._logged = now
            self._node.get_logger().warn(message)

    def _publish(self):
        now = time.monotonic()
        ticks = self._ticks
        rate = ticks / max(now - self._t0, 1e-9)
        self._ticks, self._t0 = 0, now
        st = DiagnosticStatus(name=self._name, hardware_id="rhex15")
        # ERROR: errors and nothing done (the node drops everything); WARN: errors besides its work, or no
        # sample handled at all (its inputs stopped or never came: a node that hears nothing is not "ok")
        if self._period_error:
            st.level = DiagnosticStatus.ERROR if ticks == 0 else DiagnosticStatus.WARN
            st.message = self._period_error
        elif ticks == 0:
            st.level, st.message = DiagnosticStatus.WARN, NO_INPUT
        else:
            st.level, st.message = DiagnosticStatus.OK, "ok"
        self._period_error = ""
        st.values = [KeyValue(key="rate_hz", value=f"{rate:.1f}")]
        if self.last_error:
            st.values += [KeyValue(key="last_error", value=self.last_error),
                          KeyValue(key="last_error_age_s", value=f"{now - self._last_error_t:.1f}")]
        st.values += [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        st.values += [KeyValue(key=k, value=f"{v:.6g}") for k, v in sorted(self.values.items())]
        st.values += [KeyValue(key=k, value=f"{v:.6g}") for k, v in sorted(self._peaks.items())]
        self._peaks = {}
        if self.report is not None:
            st.values += [KeyValue(key=k, value=v) for k, v in self.report().items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)


def make_executor(context=None):
    """The executor measured to keep 500 Hz in Python (docs: TOOLCHAIN.md)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def spin(executor, should_stop=lambda: False):
    """Spin in short slices (EventsExecutor needs a timeout) until shutdown."""
    while rclpy.ok() and not should_stop():
        executor.spin_once(timeout_sec=0.1)


def main_for(node_class, args=None) -> int:
    """Standard main(): init, build the node, spin; quiet on Ctrl-C; exit 2 on bad parameters."""
    return main_for_all([node_class], args)


def _stop_on_signals() -> threading.Event:
    """SIGINT and SIGTERM set the returned event: the spin loop ends between callbacks, then the nodes are
    destroyed and the context shut down in that order (rclpy's own handler shuts the context down at once,
    under a running callback, whose next publish then fails). A second signal ends the process at once."""
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
        signal.signal(signum, signal.SIG_DFL)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop


def _wants_help(args) -> bool:
    argv = list(sys.argv[1:] if args is None else args[1:])
    argv = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    return "-h" in argv or "--help" in argv


def usage(node_classes) -> str:
    """What --help prints: each node's docstring and its parameters (from the specs)."""
    from rhex_flip.nodes.parameter_docs import node_help
    exe = Path(sys.argv[0]).name
    out = [f"usage: {exe} [--help] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]", ""]
    for cls in node_classes:
        module = sys.modules[cls.__module__]
        out += [(module.__doc__ or "").strip(), "", node_help(cls), ""]
    return "\n".join(out)


def _schedule(nodes) -> None:
    """The process's real-time scheduling (each node's declare_scheduling), applied once the nodes, and with
    them the middleware's threads, exist."""
    try:
        settings = scheduling.for_process([n.scheduling for n in nodes])
    except ParameterError as exc:
        raise StartupError(str(exc)) from None
    if not (settings.realtime_priority or settings.cpus):
        return
    log = nodes[0].get_logger()
    caveat = scheduling.caveat(settings)
    if caveat:
        log.warning(caveat)
    for problem in scheduling.apply(settings):
        log.warning(f"cannot schedule as asked: {problem}")
    log.info(f"scheduling: {scheduling.describe()}")


def main_for_all(node_classes, args=None) -> int:
    """main() for one or several nodes in one process, on one EventsExecutor; several share a LocalBus (give
    them in chain order)."""
    if _wants_help(args):
        print(usage(node_classes))
        return 0
    names = ", ".join(c.__name__ for c in node_classes)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # e.g. a parameter file that is not valid YAML
        print(f"[{names}] cannot start: cannot read the arguments or parameter files: {exc}", file=sys.stderr)
        return 2
    stop = _stop_on_signals()
    nodes = []
    bus = LocalBus() if len(node_classes) > 1 else None   # nodes sharing the process hand samples on directly
    try:
        executor = make_executor()
        for node_class in node_classes:
            try:
                nodes.append(node_class() if bus is None else node_class(bus=bus))
            except StartupError as exc:
                print(f"[{node_class.__name__}] cannot start: {exc}", file=sys.stderr)
                return 2
            executor.add_node(nodes[-1])
        try:
            _schedule(nodes)
        except StartupError as exc:
            print(f"[{names}] cannot start: {exc}", file=sys.stderr)
            return 2
        spin(executor, stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        _teardown(nodes)
    return 0


TEARDOWN_LIMIT = 10.0   # [s] a teardown taking longer than this ends the process at once (exit code 3)


def _teardown(nodes) -> None:
    """Destroy the nodes and shut the context down, off the real-time scheduler and within TEARDOWN_LIMIT: a
    process whose parent died (its trial killed) gets one SIGTERM and must end on it, not linger."""
    scheduling.release()
    def give_up():
        print(f"teardown took over {TEARDOWN_LIMIT} s: exiting", file=sys.stderr, flush=True)
        os._exit(3)
    guard = threading.Timer(TEARDOWN_LIMIT, give_up)
    guard.daemon = True
    guard.start()
    for node in nodes:
        node.destroy_node()
    if rclpy.ok():
        rclpy.try_shutdown()
    guard.cancel()
