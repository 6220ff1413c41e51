"""Helpers for tests that talk to nodes over DDS (rclpy)."""
import time

import rclpy


def spin_until(executor, predicate, timeout=10.0, step=0.01):
    """Spin until predicate() is true or timeout [s] elapses; returns predicate()."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()


def wait_for(executor, future, timeout=60.0):
    """Spin until the future is done (an assertion error after timeout [s]); returns its result."""
    assert spin_until(executor, future.done, timeout), f"no answer within {timeout} s"
    return future.result()


def start_for_goals(graph, node, timeout=60.0):
    """A self_right action client on `node` (in `graph`, an InProcessGraph), once the simulator's start
    service and the action server are up; the simulator is then started. Returns the client."""
    from rclpy.action import ActionClient
    from rhex_flip_msgs.action import SelfRight
    from std_srvs.srv import Trigger
    client = ActionClient(node, SelfRight, "self_right")
    start = node.create_client(Trigger, "rhex_sim/start")
    assert spin_until(graph.executor, lambda: start.service_is_ready() and client.server_is_ready(), timeout)
    wait_for(graph.executor, start.call_async(Trigger.Request()), timeout)
    return client


class RosContext:
    """An rclpy context for one test: init on enter, shutdown on exit."""

    def __init__(self):
        self.context = rclpy.Context()

    def __enter__(self):
        rclpy.init(context=self.context)
        return self.context

    def __exit__(self, *exc):
        self.context.try_shutdown()
