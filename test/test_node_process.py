"""An installed executable runs as its own process and talks to the test over DDS."""
import contextlib
import os
import signal
import subprocess
import time
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.trial.processes import executable
from rhex_flip.model.motor import duty_from_torque
from rhex_flip.model.params import load_robot
from rhex_flip_msgs.msg import HipTorque, MotorDuty
from ros_helpers import RosContext, spin_until


def start_executable(name, *ros_args):
    exe = executable(name)
    return subprocess.Popen([str(exe), "--ros-args", *ros_args], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@contextlib.contextmanager
def beside(executable, *ros_args, stop=signal.SIGTERM):
    """An installed executable as its own process, and a node of the test's own beside it: yields a
    namespace with node and ex (its executor). After the block the process gets `stop` and must exit 0;
    its console output is then side.out."""
    proc = start_executable(executable, *ros_args)
    side = SimpleNamespace(proc=proc, out="")
    try:
        with RosContext() as ctx:
            side.node = rclpy.create_node("tester", context=ctx)
            side.ex = SingleThreadedExecutor(context=ctx)
            side.ex.add_node(side.node)
            yield side
            proc.send_signal(stop)
            side.out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, side.out[-2000:]


def test_duty_mapper_process_answers_a_torque_command_with_eq17_duty():
    proc = start_executable("duty_mapper")
    got = []
    try:
        with RosContext() as ctx:
            node = rclpy.create_node("tester", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            node.create_subscription(MotorDuty, "motor/duty", got.append, 10)
            p_tau = node.create_publisher(HipTorque, "rhex/hip_torque", 10)
            p_js = node.create_publisher(JointState, "joint_states", 10)
            p_bat = node.create_publisher(BatteryState, "battery", 10)
            tau = np.array([0.5, -0.5, 1.0, -1.0, 2.0, -2.0])
            speed = np.array([1.0, -1.0, 2.0, -2.0, 3.0, -3.0])

            def send():
                p_bat.publish(BatteryState(voltage=23.5))
                p_js.publish(JointState(name=[f"hip{i}" for i in range(6)], position=[0.0] * 6,
                                        velocity=speed.tolist(), effort=[0.0] * 6))
                msg = HipTorque(motor_torque=tau)
                msg.header.stamp.sec = 77
                p_tau.publish(msg)
                return any(m.header.stamp.sec == 77 and np.any(m.duty) for m in got)

            assert spin_until(ex, send, timeout=20.0), proc.stdout.read() if proc.poll() is not None else ""
            answer = next(m for m in got if m.header.stamp.sec == 77 and np.any(m.duty))
            np.testing.assert_allclose(answer.duty, duty_from_torque(load_robot(), tau, speed, 23.5), rtol=1e-12)
            # The watchdog: once commands stop, the node sends zero duty within its timeout.
            n = len(got)
            t0 = time.monotonic()
            assert spin_until(ex, lambda: len(got) > n and not np.any(got[-1].duty), timeout=5.0)
            assert time.monotonic() - t0 < 1.0
            node.destroy_node()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_duty_mapper_refuses_to_start_with_out_of_range_parameter():
    proc = start_executable("duty_mapper", "-p", "command_timeout:=3.0")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "command_timeout" in out and "0.001" in out and "0.5" in out


@pytest.mark.parametrize("name, args, topic, msg_type, sig", [
    ("rhex_sim", ("-p", "clock_mode:=realtime"), "joint_states", JointState, signal.SIGINT),
    ("rhex_sim", ("-p", "clock_mode:=realtime"), "joint_states", JointState, signal.SIGTERM),
    ("rhex_sim", ("-p", "clock_mode:=lockstep"), "/diagnostics", DiagnosticArray, signal.SIGINT),
    ("attitude_estimator", (), "/diagnostics", DiagnosticArray, signal.SIGINT),
    ("toe_stiction_detector", (), "/diagnostics", DiagnosticArray, signal.SIGTERM),
    ("thrust_optimizer", (), "/diagnostics", DiagnosticArray, signal.SIGINT),
    ("duty_mapper", (), "/diagnostics", DiagnosticArray, signal.SIGTERM),
    ("flip_controller", (), "/diagnostics", DiagnosticArray, signal.SIGINT),
])
def test_a_stop_signal_ends_a_busy_executable_cleanly(name, args, topic, msg_type, sig):
    """Ctrl-C (or SIGTERM) while it works: exit 0, no traceback, no callback on a shut-down context."""
    with beside(name, *args, stop=sig) as side:
        got = []
        side.node.create_subscription(msg_type, topic, got.append, 10)
        assert spin_until(side.ex, lambda: len(got) >= 3, 30.0), f"{name} published nothing on {topic}"
    out = side.out
    assert "Traceback" not in out and "Exception in" not in out and "context is invalid" not in out, out[-2000:]


@pytest.mark.parametrize("name, parameter", [("thrust_optimizer", "tail_force_margin"), ("rhex_sim", "clock_mode"),
                                             ("flip_controller", "stiction_method")])
def test_help_describes_the_node_and_its_parameters_and_exits(name, parameter):
    exe = executable(name)
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith(f"usage: {name}") and f"`{parameter}`" in out.stdout and "Parameters of" in out.stdout
