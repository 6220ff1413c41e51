"""The suite's catalogue: its nodes, topics, hips and shared tolerances, named once.

setup.py (the executables), the trial graph, the recorder, the latency bench
and the tests read this; so a new node, topic or tool is registered here and
nowhere else. Plain data: importing it loads no ROS and no numpy.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NodeEntry:
    module: str                 # rhex_flip.nodes.<module>: the node class and its main()
    node_class: str
    inputs: tuple[str, ...]     # subscribed topics, the one that paces the node first
    output: str                 # the topic the node answers each sample on


# The simulated hardware and the four controller nodes, in the order of a control cycle.
NODES = {
    "rhex_sim": NodeEntry("rhex_sim", "RhexSimNode", ("motor/duty",), "joint_states"),
    "attitude_estimator": NodeEntry("attitude_estimator", "AttitudeEstimatorNode",
                                    ("imu/data_raw", "joint_states"), "rhex/attitude"),
    "toe_stiction_detector": NodeEntry("toe_stiction_detector", "ToeStictionDetectorNode",
                                       ("rhex/attitude", "joint_states"), "rhex/toe_contact"),
    "thrust_optimizer": NodeEntry("thrust_optimizer", "ThrustOptimizerNode",
                                  ("rhex/toe_contact", "rhex/attitude", "joint_states", "battery"), "rhex/hip_torque"),
    "duty_mapper": NodeEntry("duty_mapper", "DutyMapperNode", ("rhex/hip_torque", "joint_states", "battery"),
                             "motor/duty"),
}
SIM_NODE = "rhex_sim"
CONTROLLER_NODES = tuple(n for n in NODES if n != SIM_NODE)   # what runs on the robot (flip_controller)

# Every topic of the suite and its type; relative names resolve in the robot's namespace.
TOPICS = {
    "imu/data_raw": "sensor_msgs/msg/Imu",
    "imu/data": "sensor_msgs/msg/Imu",
    "joint_states": "sensor_msgs/msg/JointState",
    "battery": "sensor_msgs/msg/BatteryState",
    "motor/duty": "rhex_flip_msgs/msg/MotorDuty",
    "rhex/hip_torque": "rhex_flip_msgs/msg/HipTorque",
    "rhex/attitude": "rhex_flip_msgs/msg/Attitude",
    "rhex/toe_contact": "rhex_flip_msgs/msg/ToeContact",
    "rhex/flip_state": "rhex_flip_msgs/msg/FlipState",
    "rhex/ground_truth": "rhex_flip_msgs/msg/BodyState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "self_right/_action/feedback": "rhex_flip_msgs/action/SelfRight_FeedbackMessage",
    "self_right/_action/status": "action_msgs/msg/GoalStatusArray",
}

# The six hips in JointState order (rear, middle, front pairs; left before right); joints are "hip_<name>".
HIP_NAMES = ("rear_left", "rear_right", "middle_left", "middle_right", "front_left", "front_right")
HIP_JOINTS = tuple(f"hip_{n}" for n in HIP_NAMES)

# [rad] a trial ends upright (on its belly) when the true |pitch| is within this of pi.
UPRIGHT_TOLERANCE = 0.5
# [s] sim time at rest before a trial's goal (ROS trials; closed-loop fault trials), when timed faults strike
GOAL_TIME = 1.0

# Each executable: name -> module:function (setup.py installs them under lib/rhex_flip/).
EXECUTABLES = {
    **{name: f"rhex_flip.nodes.{entry.module}:main" for name, entry in NODES.items()},
    "flip_controller": "rhex_flip.nodes.flip_controller:main",
    "flip_trial": "rhex_flip.trial.flip_trial:main",
    "flip_record": "rhex_flip.trial.recorder:main",
    "flip_report": "rhex_flip.trial.report:main",
    "flip_model_fit": "rhex_flip.trial.model_fit_report:main",
    "flip_sweep": "rhex_flip.trial.sweep:main",
    "model_bench": "rhex_flip.bench.model_bench:main",
    "sim_bench": "rhex_flip.bench.sim_bench:main",
    "latency_bench": "rhex_flip.bench.latency_bench:main",
    "shell_bench": "rhex_flip.bench.shell_bench:main",
    "open_loop_tuning": "rhex_flip.bench.open_loop_tuning:main",
    "pumping": "rhex_flip.bench.pumping:main",
    "friction_rows": "rhex_flip.bench.friction_rows:main",
}


def node_class(name: str):
    """The node class of NODES[name] (imports rclpy)."""
    import importlib
    entry = NODES[name]
    return getattr(importlib.import_module(f"rhex_flip.nodes.{entry.module}"), entry.node_class)


def message_class(topic: str):
    """The message class of TOPICS[topic] (imports its package)."""
    import importlib
    package, kind, name = TOPICS[topic].split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)
