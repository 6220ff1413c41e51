"""Every rhex_flip_msgs type imports and round-trips through rclpy in one process."""
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, BodyState, FlipState, HipTorque, MotorDuty, ToeContact
from ros_helpers import RosContext, spin_until


def populated(msg_type):
    """A message of msg_type with every field set to a distinct non-default value."""
    msg = msg_type()
    for i, (name, kind) in enumerate(msg_type.get_fields_and_field_types().items()):
        value = getattr(msg, name)
        if name == "header":
            value.stamp.sec, value.stamp.nanosec, value.frame_id = 12, 345, "world"
        elif kind.startswith("double["):
            setattr(msg, name, np.arange(len(value), dtype=float) + 0.25 * (i + 1))
        elif kind.startswith("boolean["):
            setattr(msg, name, [True, False, True][: len(value)])
        elif kind == "double":
            setattr(msg, name, 1.5 + i)
        elif kind in ("uint8", "uint32"):
            setattr(msg, name, 3 + i)
        elif kind == "boolean":
            setattr(msg, name, True)
        elif kind == "string":
            setattr(msg, name, f"value {i}")
        elif hasattr(value, "x"):
            value.x = 0.5 + i
            if hasattr(value, "w"):
                value.w = 0.25
        else:
            raise AssertionError(f"unhandled field {name}: {kind}")
    return msg


TYPES = [MotorDuty, HipTorque, Attitude, ToeContact, FlipState, BodyState,
         SelfRight.Goal, SelfRight.Result, SelfRight.Feedback]


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__name__)
def test_message_round_trips_through_publisher_and_subscription(msg_type):
    sent = populated(msg_type)
    received = []
    with RosContext() as ctx:
        node = rclpy.create_node("roundtrip", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        node.create_subscription(msg_type, "roundtrip", received.append, QoSProfile(depth=10))
        pub = node.create_publisher(msg_type, "roundtrip", QoSProfile(depth=10))
        assert spin_until(ex, lambda: (pub.publish(sent), bool(received))[1], timeout=10.0)
        node.destroy_node()
    assert received[0] == sent
    assert received[0] != msg_type()


def test_phase_constants_cover_the_state_machine():
    names = ["IDLE", "START", "POSE_I", "POSE_II", "THRUST_I", "THRUST_II", "ASCENT", "APEX",
             "DESCENT", "COLLISION", "FALLBACK", "FLIPPED", "ABORTED"]
    values = [getattr(FlipState, n) for n in names]
    assert len(set(values)) == len(names)


def test_motor_duty_has_six_hips():
    assert len(MotorDuty().duty) == 6
    assert len(HipTorque().motor_torque) == 6 and len(HipTorque().pair_torque) == 3
