"""What every rhex_flip node shares: declared parameters, diagnostics, main().

Parameters are declared with descriptors (description with unit, range); a
value out of range stops the node at start with a message naming the
parameter and the range. Robot and surface constants are declared from the
same tables the core validates with (rhex_flip.model.params).
"""
from __future__ import annotations

import math
import signal
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rhex_flip.model import params as P


class StartupError(RuntimeError):
    """The node cannot start: a parameter or file is invalid."""


def declare(node: Node, name: str, default, description: str, lo=None, hi=None, read_only=False):
    """Declare one parameter with a descriptor; returns its (validated) value."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None and isinstance(default, bool):
        raise TypeError("booleans have no range")
    if lo is not None and isinstance(default, int):
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    try:
        value = node.declare_parameter(name, default, desc).value
    except (InvalidParameterValueException, ParameterException) as exc:
        rng = f" (allowed range [{lo}, {hi}])" if lo is not None else ""
        raise StartupError(f"parameter '{name}': {exc}{rng}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise StartupError(f"parameter '{name}' = {value} is not finite")
    return value


def _declare_section(node: Node, section: str, defaults: dict, read_only=True) -> dict:
    table = P.ranges(section)
    out = {}
    for key, default in defaults.items():
        name = f"{section}.{key}"
        if key in table:
            lo, hi, _, _ = table[key]
            hi = min(hi, 1e300)
            default = default if isinstance(default, int) and key in P.ROBOT_INTEGERS else float(default)
            out[key] = declare(node, name, default, f"{section} constant '{key}' (config/{section}.yaml)",
                               lo, hi, read_only=read_only)
        else:
            if isinstance(default, list):
                default = [float(v) for v in default]
            out[key] = declare(node, name, default, f"{section} value '{key}'", read_only=read_only)
    return out


def declare_robot(node: Node) -> P.RobotParams:
    """Declare robot.* (defaults: the installed config/robot.yaml) and validate them."""
    defaults = P.read_ros_parameters(P.config_dir() / "robot.yaml", "robot")
    try:
        return P.RobotParams.from_dict(_declare_section(node, "robot", defaults))
    except P.ParameterError as exc:
        raise StartupError(str(exc)) from None


def declare_surface(node: Node, default_surface: str = "linoleum") -> P.SurfaceParams:
    """Declare surface.* (defaults: config/surfaces/linoleum.yaml) and validate them.

    A surface is one unit: parameters that give some surface.* values must give
    all of them (else a file missing mu_t would silently run with linoleum's).
    """
    defaults = P.read_ros_parameters(P.surface_path(default_surface), "surface")
    given = {k.split(".", 1)[1] for k in getattr(node, "_parameter_overrides", {}) if k.startswith("surface.")}
    missing = sorted(set(defaults) - given)
    if given and missing:
        raise StartupError(f"surface parameters incomplete: missing {', '.join('surface.' + k for k in missing)} "
                           f"(a surface file must give every key of config/surfaces/{default_surface}.yaml)")
    try:
        return P.SurfaceParams.from_dict(_declare_section(node, "surface", defaults))
    except P.ParameterError as exc:
        raise StartupError(str(exc)) from None


def declare_sync_timeout(node: Node) -> int:
    """[ns] how long a node waits for all inputs of a sample before using the newest it has."""
    value = declare(node, "input_sync_timeout", 0.005,
                    "[s] wait for every input of a sample (same stamp) this long, then use the newest; "
                    "lockstep simulation sets it long so that runs are deterministic", 0.0005, 5.0)
    return int(value * 1e9)


def reject_runtime_changes_outside(node: Node, validators: dict):
    """Reject a run-time parameter change that a validator refuses; the old value stays.

    validators: name -> callable(value) raising ValueError with the reason.
    """
    def on_set(params):
        for p in params:
            check = validators.get(p.name)
            if check is None:
                continue
            try:
                check(p.value)
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=f"parameter '{p.name}': {exc}")
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(on_set)


class Diagnostics:
    """Publishes one DiagnosticStatus on /diagnostics at 1 Hz: rate, counters, last error.

    The level says how the node did in the period just past: WARN with the
    period's last error when it had one, OK again once a period passes clean.
    Counters and the last error (with its age) stay in the values.
    """

    def __init__(self, node: Node, name: str, period: float = 1.0):
        self._node = node
        self._name = f"{node.get_name()}: {name}"
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.counters: dict[str, int] = {}
        self.values: dict[str, float] = {}
        self.last_error = ""
        self._last_error_t = None   # [s, monotonic] when last_error happened
        self._period_error = ""     # the last error of the current period ("" none)
        self._ticks = 0
        self._t0 = time.monotonic()
        self._logged = -math.inf  # [s, monotonic] of the last error logged
        node.create_timer(period, self._publish)

    def tick(self):
        """Count one main-loop iteration (for the rate)."""
        self._ticks += 1

    def count(self, key: str, n: int = 1):
        self.counters[key] = self.counters.get(key, 0) + n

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
        rate = self._ticks / max(now - self._t0, 1e-9)
        self._ticks, self._t0 = 0, now
        st = DiagnosticStatus(name=self._name, hardware_id="rhex15")
        st.level = DiagnosticStatus.WARN if self._period_error else DiagnosticStatus.OK
        st.message = self._period_error or "ok"
        self._period_error = ""
        st.values = [KeyValue(key="rate_hz", value=f"{rate:.1f}")]
        if self.last_error:
            st.values += [KeyValue(key="last_error", value=self.last_error),
                          KeyValue(key="last_error_age_s", value=f"{now - self._last_error_t:.1f}")]
        st.values += [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        st.values += [KeyValue(key=k, value=f"{v:.6g}") for k, v in sorted(self.values.items())]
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


def main_for_all(node_classes, args=None) -> int:
    """main() for one or several nodes in one process, on one EventsExecutor."""
    names = ", ".join(c.__name__ for c in node_classes)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # e.g. a parameter file that is not valid YAML
        print(f"[{names}] cannot start: cannot read the arguments or parameter files: {exc}", file=sys.stderr)
        return 2
    stop = _stop_on_signals()
    nodes = []
    try:
        executor = make_executor()
        for node_class in node_classes:
            try:
                nodes.append(node_class())
            except StartupError as exc:
                print(f"[{node_class.__name__}] cannot start: {exc}", file=sys.stderr)
                return 2
            executor.add_node(nodes[-1])
        spin(executor, stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0
