"""flip_controller: the four controller nodes composed in one installed process close the loop."""
import os
import subprocess

import rclpy
from rclpy.parameter import Parameter

from rhex_flip.trial.processes import executable
from rhex_flip.model.params import config_dir, surface_path
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.rhex_sim import RhexSimNode
from rhex_flip_msgs.msg import FlipState, MotorDuty
from ros_helpers import RosContext, spin_until


def test_composed_controller_answers_every_lockstep_sample():
    exe = executable("flip_controller")
    proc = subprocess.Popen([str(exe), "--ros-args", "--params-file", str(config_dir() / "robot.yaml"),
                             "--params-file", str(surface_path("linoleum")), "-p", "use_sim_time:=true",
                             "-p", "input_sync_timeout:=1.0"],
                            env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with RosContext() as ctx:
            sim = RhexSimNode(context=ctx, parameter_overrides=[Parameter("lockstep_answer_timeout", value=2.0)])
            probe = rclpy.create_node("probe", context=ctx)
            duties, states = [], []
            probe.create_subscription(MotorDuty, "motor/duty", duties.append, 100)
            probe.create_subscription(FlipState, "rhex/flip_state", states.append, 100)
            ex = make_executor(ctx)
            ex.add_node(sim)
            ex.add_node(probe)
            assert spin_until(ex, lambda: sim.sim.time >= 0.5, timeout=60.0), \
                proc.stdout.read() if proc.poll() is not None else f"sim at {sim.sim.time} s"
            unanswered = sim.diag.counters.get("unanswered_samples", 0)
            sim.destroy_node()
            probe.destroy_node()
        assert unanswered == 0
        stamps = [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for d in duties]
        assert len(set(stamps)) >= 240  # one answer per 2 ms sample
        assert states and states[-1].phase == FlipState.IDLE
    finally:
        proc.terminate()
        proc.wait(timeout=10)
