"""toe_stiction_detector: rhex/attitude + joint_states -> rhex/toe_contact.

A thin shell over rhex_flip.control.contact_state: which leg pairs touch,
their compression and toe speeds, and whether the rear toe sticks (selects
the optimizer's contact model): from the toe speed the kinematic chain gives
(stiction_method kinematic, the default) or the paper's pitch-acceleration
rise (acceleration).
"""
import rclpy  # noqa: F401
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from rhex_flip.control.contact_state import ContactConfig, ToeContactDetector
from rhex_flip.nodes.base import Diagnostics, declare_config, declare_robot, declare_scheduling, declare_sensor_qos, declare_sync_timeout, main_for, stream_qos
from rhex_flip.nodes.clock_utils import stamp_ns, wall_ns
from rhex_flip.nodes.local_bus import LocalBus, publisher, subscribe
from rhex_flip.nodes.stamp_sync import LastAnswer, StampOrder, StampSync
from rhex_flip.spec import all_finite
from rhex_flip_msgs.msg import Attitude, ToeContact

NOMINAL_DT = 0.002   # [s] the IMU period: the encoder velocity's time base when stamps are not consecutive


class ToeStictionDetectorNode(Node):
    def __init__(self, bus: LocalBus | None = None, **node_kwargs):
        """bus: the process's LocalBus when it shares the process with the other controller nodes."""
        super().__init__("toe_stiction_detector", **node_kwargs)
        self.robot = declare_robot(self)
        self.scheduling = declare_scheduling(self)
        cfg = declare_config(self, ContactConfig, apply=self.apply_config,
                             takes_effect="applies at the next sample; the detector starts afresh")
        self.det = ToeContactDetector(self.robot, cfg)
        self.diag = Diagnostics(self, "toe stiction")
        self.pub = publisher(self, bus, ToeContact, "rhex/toe_contact", stream_qos())
        self.sync = StampSync("att", ["joints"], self.on_sample, declare_sync_timeout(self))
        subscribe(self, bus, Attitude, "rhex/attitude",
                                 lambda m: self.sync.put("att", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        subscribe(self, bus, JointState, "joint_states",
                                 lambda m: self.sync.put("joints", stamp_ns(m.header.stamp), m, wall_ns()),
                                 declare_sensor_qos(self))
        self.create_timer(0.01, lambda: self.sync.poll(wall_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.order = StampOrder()
        self.answer = LastAnswer()
        self._last_ns = None

    def apply_config(self, new: ContactConfig) -> str:
        self.det = ToeContactDetector(self.robot, new)
        return ""

    def on_sample(self, msgs, exact):
        att, joints = msgs["att"], msgs["joints"]
        v = att.velocity
        values = (att.pitch, att.pitch_rate, att.pitch_acceleration, v.x, v.y, v.z, att.velocity_sigma)
        if joints is None or len(joints.position) != 6 or len(joints.velocity) != 6 \
                or not all_finite(joints.position, joints.velocity, values):
            self.diag.error("attitude or joint state missing or not finite: no contact estimate", "rejected_input")
            return
        stamp = stamp_ns(att.header.stamp)
        if self.answer.repeat(stamp):
            self.diag.count("repeated_samples")
            return
        if not self.order.accept(stamp):
            self.diag.error(f"attitude stamp {stamp} ns not after the last: dropped", "rejected_out_of_order")
            return
        if self.order.jumped:
            self.diag.error(f"attitude stamps jumped to {stamp} ns: a new timeline from here", "time_jumps")
            self._last_ns = None
        dt = NOMINAL_DT if self._last_ns is None else min(max((stamp - self._last_ns) * 1e-9, 1e-4), 0.05)
        self._last_ns = stamp
        e = self.det.update(att.pitch, att.pitch_rate, att.pitch_acceleration, (v.x, v.y, v.z), att.velocity_sigma,
                            joints.position, joints.velocity, dt)
        msg = ToeContact(in_contact=[bool(c) for c in e.in_contact], rear_toe_stuck=bool(e.rear_toe_stuck),
                         toe_speed=e.toe_speed.tolist(), toe_speed_sigma=e.toe_speed_sigma.tolist(),
                         compression=e.compression.tolist(), method=self.det.cfg.method,
                         evidence=e.evidence, threshold=e.threshold)
        msg.header.stamp = att.header.stamp
        self.pub.publish(msg)
        self.answer.keep(stamp, (self.pub, msg))
        self.diag.tick()
        self.diag.counters["inexact_sync"] = self.sync.inexact


def main(args=None):
    raise SystemExit(main_for(ToeStictionDetectorNode, args))


if __name__ == "__main__":
    main()
