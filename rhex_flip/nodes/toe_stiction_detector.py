"""toe_stiction_detector: rhex/attitude + joint_states -> rhex/toe_contact.

A thin shell over rhex_flip.control.stiction: which leg pairs touch, and
whether the rear toe sticks (selects the optimizer's contact model).
"""
import numpy as np
import rclpy  # noqa: F401
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from rhex_flip.control.stiction import StictionDetector
from rhex_flip.nodes.base import Diagnostics, declare_sync_timeout, declare, declare_robot, declare_surface, main_for
from rhex_flip.nodes.clock_utils import stamp_ns, wall_ns
from rhex_flip.nodes.stamp_sync import LastAnswer, StampOrder, StampSync
from rhex_flip_msgs.msg import Attitude, ToeContact


class ToeStictionDetectorNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("toe_stiction_detector", **node_kwargs)
        robot = declare_robot(self)
        surface = declare_surface(self)
        tol = declare(self, "contact_tolerance", 0.02,
                      "[m] a rigid-model toe this close to the ground counts as touching (leg compliance)", 0.0, 0.1)
        self.det = StictionDetector(robot, surface, contact_tolerance=tol)
        self.diag = Diagnostics(self, "toe stiction")
        self.pub = self.create_publisher(ToeContact, "rhex/toe_contact", 10)
        self.sync = StampSync("att", ["joints"], self.on_sample, declare_sync_timeout(self))
        self.create_subscription(Attitude, "rhex/attitude",
                                 lambda m: self.sync.put("att", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        self.create_subscription(JointState, "joint_states",
                                 lambda m: self.sync.put("joints", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        self.create_timer(0.01, lambda: self.sync.poll(wall_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.order = StampOrder()
        self.answer = LastAnswer()

    def on_sample(self, msgs, exact):
        att, joints = msgs["att"], msgs["joints"]
        values = (att.pitch, att.pitch_rate, att.pitch_acceleration)
        if joints is None or len(joints.position) != 6 or not np.all(np.isfinite(joints.position)) \
                or not np.all(np.isfinite(values)):
            self.diag.error("attitude or joint state missing or not finite: no contact estimate", "rejected_input")
            return
        if self.answer.repeat(stamp_ns(att.header.stamp)):
            self.diag.count("repeated_samples")
            return
        if not self.order.accept(stamp_ns(att.header.stamp)):
            self.diag.error(f"attitude stamp {stamp_ns(att.header.stamp)} ns not after the last: dropped",
                            "rejected_out_of_order")
            return
        e = self.det.update(*values, joints.position)
        msg = ToeContact(in_contact=[bool(c) for c in e.in_contact], rear_toe_stuck=bool(e.rear_toe_stuck),
                         evidence=e.evidence, threshold=e.threshold)
        msg.header.stamp = att.header.stamp
        self.pub.publish(msg)
        self.answer.keep(stamp_ns(msg.header.stamp), (self.pub, msg))
        self.diag.tick()
        self.diag.counters["inexact_sync"] = self.sync.inexact


def main(args=None):
    raise SystemExit(main_for(ToeStictionDetectorNode, args))


if __name__ == "__main__":
    main()
