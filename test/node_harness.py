"""One node (or a few) of the suite in this process, with a tester node that feeds it and listens (rclpy)."""
from __future__ import annotations

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter

from rhex_flip.nodes.base import make_executor
from rhex_flip.trial.graph import ros_args


class Harness:
    """Context + node under test + a tester node on one EventsExecutor; a context manager."""

    def __init__(self, node_class, files=(), use_sim_time=False, **params):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=ros_args(list(files)) if files else None)
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        if use_sim_time:
            overrides.append(Parameter("use_sim_time", value=True))
        try:
            self.node = node_class(context=self.context, parameter_overrides=overrides)
        except BaseException:
            self.context.try_shutdown()
            raise
        self.tester = rclpy.create_node("tester", context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.tester)
        self.got: dict[str, list] = {}
        self.diagnostics: list = []
        self.tester.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 10)

    def listen(self, msg_type, topic):
        self.got[topic] = out = []
        self.tester.create_subscription(msg_type, topic, out.append, 100)
        return out

    def publisher(self, msg_type, topic):
        return self.tester.create_publisher(msg_type, topic, 10)

    def spin(self, seconds=0.05):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def spin_until(self, predicate, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.005)
        return predicate()

    def counters(self, timeout=3.0) -> dict:
        """The node's counters from the next /diagnostics message (published at 1 Hz)."""
        name = self.node.get_name() + ":"
        n = len(self.diagnostics)
        assert self.spin_until(lambda: any(s.name.startswith(name) for m in self.diagnostics[n:] for s in m.status),
                               timeout), "no diagnostics from the node"
        st = next(s for m in reversed(self.diagnostics) for s in m.status if s.name.startswith(name))
        return {kv.key: kv.value for kv in st.values}

    def close(self):
        self.tester.destroy_node()
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def stamp(t: float):
    from builtin_interfaces.msg import Time
    ns = int(round(t * 1e9))
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def finite(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))
