"""The installed executables as their own processes (what `ros2 run` starts), judged from outside through the
ROS graph: sensor QoS that a best-effort driver reaches, and a second goal after rhex_sim/reset."""
import contextlib
import time
from types import SimpleNamespace

import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import Trigger

from rhex_flip import suite
from rhex_flip.trial.graph import graph_parameters, parameter_files
from rhex_flip.trial.processes import check_alive, node_commands, start_processes, stop_processes
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import FlipState
from rhex_flip_msgs.srv import ResetSim
from ros_helpers import RosContext, spin_until
from test_node_process import beside

SENSOR_TOPICS = ("imu/data_raw", "joint_states", "battery")


@pytest.mark.parametrize("executable", [n for n, e in suite.NODES.items() if set(e.inputs) & set(SENSOR_TOPICS)])
def test_the_installed_node_takes_a_best_effort_sensor_driver(executable):
    """A best-effort publisher (a driver's sensor data QoS) is matched on every sensor topic the node reads;
    on a controller topic, which the node subscribes reliable, the same publisher is not (the check can fail)."""
    entry = suite.NODES[executable]
    with beside(executable) as side:
        node, ex = side.node, side.ex
        sensors = {t: node.create_publisher(suite.message_class(t), t, qos_profile_sensor_data)
                   for t in entry.inputs if t in SENSOR_TOPICS}
        others = {t: node.create_publisher(suite.message_class(t), t, qos_profile_sensor_data)
                  for t in entry.inputs if t not in SENSOR_TOPICS}
        assert spin_until(ex, lambda: all(p.get_subscription_count() for p in sensors.values()), 30.0), \
            {t: p.get_subscription_count() for t, p in sensors.items()}
        # discovery has run (the sensor topics matched); a reliable subscription never takes a best-effort writer
        assert all(node.count_subscribers(t) for t in others)
        spin_until(ex, lambda: False, 1.0)
        assert not any(p.get_subscription_count() for p in others.values())


@contextlib.contextmanager
def installed_graph(directory, surface="linoleum"):
    """The five installed executables with a lockstep trial's parameter files, and a node of the test's own."""
    doc = graph_parameters(surface)
    procs = start_processes(node_commands(parameter_files(surface, doc, directory)), directory)
    try:
        with RosContext() as ctx:
            node = rclpy.create_node("tester", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            yield SimpleNamespace(node=node, ex=ex, procs=procs)
            check_alive(procs)
    finally:
        stop_processes(procs)
    assert {n: p.returncode for n, p in procs.items()} == {n: 0 for n in procs}


def _wait(ex, future, timeout):
    assert spin_until(ex, future.done, timeout), "no answer"
    return future.result()


def test_the_installed_graph_flips_again_after_a_reset(tmp_path):
    """Goal, flip, rhex_sim/reset (the robot put back on its back), second goal, flip: on five processes."""
    with installed_graph(tmp_path) as g:
        node, ex = g.node, g.ex
        states = []
        node.create_subscription(FlipState, "rhex/flip_state", states.append, 100)
        action = ActionClient(node, SelfRight, "self_right")
        start = node.create_client(Trigger, "rhex_sim/start")
        reset = node.create_client(ResetSim, "rhex_sim/reset")
        assert spin_until(ex, lambda: start.service_is_ready() and reset.service_is_ready()
                          and action.server_is_ready(), 60.0)
        assert _wait(ex, start.call_async(Trigger.Request()), 30.0).success
        results = []
        for attempt in range(2):
            # 1 s of samples at 500 Hz before the first goal; 2 s after the reset (the estimator re-levels at
            # rest, then the start gate's rest time), then a goal every 50 samples until one is accepted
            n0 = len(states)
            assert spin_until(ex, lambda: len(states) >= n0 + (500 if attempt == 0 else 1000), 120.0)
            for _ in range(20):
                handle = _wait(ex, action.send_goal_async(SelfRight.Goal()), 30.0)
                if handle.accepted:
                    break
                n1 = len(states)
                spin_until(ex, lambda: len(states) >= n1 + 50, 30.0)
            assert handle.accepted, f"goal {attempt + 1} refused for 1000 samples"
            t0 = time.monotonic()
            results.append(_wait(ex, handle.get_result_async(), 300.0).result)
            assert time.monotonic() - t0 < 300.0
            assert _wait(ex, reset.call_async(ResetSim.Request()), 30.0).success
        assert [r.success for r in results] == [True, True], [r.message for r in results]
        action.destroy()
