"""attitude_estimator: imu/data_raw + joint_states -> imu/data, rhex/attitude.

A thin shell over rhex_flip.control.attitude (REP-145 topic contract, as
imu_tools): integrates each raw IMU sample's gyro, resets pitch from the leg
kinematics after collisions (joint_states + rhex_flip.model.kinematics).
"""
import math
from dataclasses import dataclass

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from rhex_flip.control.attitude import AttitudeConfig, AttitudeEstimator
from rhex_flip.model import kinematics as kin
from rhex_flip.nodes.base import Diagnostics, declare_config, declare_robot, declare_scheduling, declare_sensor_qos, declare_sync_timeout, main_for, stream_qos
from rhex_flip.nodes.clock_utils import stamp_ns, wall_ns
from rhex_flip.nodes.local_bus import LocalBus, publisher, subscribe
from rhex_flip.nodes.stamp_sync import LastAnswer, StampOrder, StampSync
from rhex_flip.spec import all_finite, param, validate
from rhex_flip_msgs.msg import Attitude

NOMINAL_DT = 0.002


@dataclass(frozen=True)
class AttitudeEstimatorSettings:
    """The node's own parameters (the estimator's are AttitudeConfig)."""

    world_frame: str = param("odom", "frame of the published orientation")

    def __post_init__(self):
        validate(self)


class AttitudeEstimatorNode(Node):
    def __init__(self, bus: LocalBus | None = None, **node_kwargs):
        """bus: the process's LocalBus when it shares the process with the other controller nodes."""
        super().__init__("attitude_estimator", **node_kwargs)
        self.robot = declare_robot(self)
        self.scheduling = declare_scheduling(self)
        cfg = declare_config(self, AttitudeConfig, apply=self.apply_config,
                             takes_effect="applies at the next sample; the estimate is kept")
        self.gyro_noise = self.robot.gyro_noise_density   # for the published covariances (robot.yaml)
        self.frame = declare_config(self, AttitudeEstimatorSettings, apply=self.apply_settings,
                                    takes_effect="applies at the next sample").world_frame
        self.est = AttitudeEstimator(cfg, robot=self.robot)
        self.diag = Diagnostics(self, "attitude")
        self.pub_imu = publisher(self, bus, Imu, "imu/data", stream_qos())
        self.pub_att = publisher(self, bus, Attitude, "rhex/attitude", stream_qos())
        self.sync = StampSync("imu", ["joints"], self.on_sample, declare_sync_timeout(self))
        qos = declare_sensor_qos(self)
        subscribe(self, bus, Imu, "imu/data_raw", lambda m: self.sync.put("imu", stamp_ns(m.header.stamp), m, wall_ns()), qos)
        subscribe(self, bus, JointState, "joint_states",
                                 lambda m: self.sync.put("joints", stamp_ns(m.header.stamp), m, wall_ns()), qos)
        self.create_timer(0.01, lambda: self.sync.poll(wall_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._last_ns = None
        self.order = StampOrder()
        self.answer = LastAnswer()

    def apply_config(self, new: AttitudeConfig) -> str:
        self.est.cfg = new   # the estimator reads its settings each sample; its state (attitude, bias) stays
        return ""

    def apply_settings(self, new: AttitudeEstimatorSettings) -> str:
        self.frame = new.world_frame
        return ""

    def kinematic_pitch(self, joints) -> float | None:
        """Pitch with the tail and the highest-propping toe on the ground (None if unknown)."""
        if joints is None:
            return None
        if len(joints.position) != 6 or not all_finite(joints.position):
            self.diag.error(f"joint state with {len(joints.position)} positions or non-finite ones: "
                            "no kinematic pitch", "rejected_joint_state")
            return None
        return kin.pitch_from_legs(self.robot, joints.position)

    def on_sample(self, msgs, exact):
        imu = msgs["imu"]
        t = stamp_ns(imu.header.stamp)
        if self.answer.repeat(t):
            self.diag.count("repeated_samples")
            return
        if not self.order.accept(t):
            self.diag.error(f"IMU stamp {t} ns not after the last {self.order.last} ns: sample dropped",
                            "rejected_out_of_order")
            return
        if self.order.jumped:
            self.diag.error(f"IMU stamps jumped to {t} ns: a new timeline from here", "time_jumps")
            self._last_ns = None
        dt = NOMINAL_DT if self._last_ns is None else (t - self._last_ns) * 1e-9
        if dt > 0.05:
            self.diag.error(f"IMU gap of {dt:.3f} s: integrating one nominal period", "gaps")
            dt = NOMINAL_DT
        g, a = imu.angular_velocity, imu.linear_acceleration
        try:
            e = self.est.update((g.x, g.y, g.z), (a.x, a.y, a.z), dt, self.kinematic_pitch(msgs["joints"]))
        except ValueError as exc:
            self.diag.error(f"IMU sample rejected: {exc}", "rejected_imu")
            return
        if not all(math.isfinite(v) for v in (e.pitch, e.pitch_rate, e.pitch_acceleration, *e.q, *e.velocity)):
            self.diag.error("estimate not finite: not published", "rejected_estimate")
            return
        self._last_ns = t
        self.diag.tick()
        self.diag.counters.update(resets=self.est.resets, impacts=self.est.impacts, relevels=self.est.relevels,
                                  inexact_sync=self.sync.inexact, bridged_samples=self.est.velocity.stream.lost)
        self.publish(imu, e)

    def publish(self, raw: Imu, e):
        w, x, y, z = e.q
        att = Attitude(pitch=e.pitch, pitch_rate=e.pitch_rate, pitch_acceleration=e.pitch_acceleration,
                       kinematic_reset=e.kinematic_reset, velocity_sigma=float(e.velocity_sigma), at_rest=e.at_rest)
        att.velocity.x, att.velocity.y, att.velocity.z = (float(v) for v in e.velocity)
        att.acceleration.x, att.acceleration.y, att.acceleration.z = (float(v) for v in e.acceleration)
        att.header.stamp = raw.header.stamp
        att.header.frame_id = self.frame
        att.orientation.x, att.orientation.y, att.orientation.z, att.orientation.w = x, y, z, w
        att.gyro_bias.x, att.gyro_bias.y, att.gyro_bias.z = (float(v) for v in e.bias)
        self.pub_att.publish(att)
        published = [(self.pub_att, att)]
        if self.pub_imu.get_subscription_count():  # the REP-145 output: built only for whoever listens
            imu = self.imu_out(raw, att, e)
            self.pub_imu.publish(imu)
            published.append((self.pub_imu, imu))
        self.answer.keep(stamp_ns(raw.header.stamp), *published)

    def imu_out(self, raw: Imu, att: Attitude, e) -> Imu:
        out = Imu()
        out.header.stamp = raw.header.stamp
        out.header.frame_id = raw.header.frame_id
        out.orientation = att.orientation
        # Orientation variance: gyro random walk over ~1 s since the last reset, floor 1e-4 rad^2.
        var_o = max(1e-4, self.gyro_noise ** 2 * 1.0)
        out.orientation_covariance = [var_o, 0.0, 0.0, 0.0, var_o, 0.0, 0.0, 0.0, var_o]
        out.angular_velocity.x = raw.angular_velocity.x - e.bias[0]
        out.angular_velocity.y = raw.angular_velocity.y - e.bias[1]
        out.angular_velocity.z = raw.angular_velocity.z - e.bias[2]
        var_w = self.gyro_noise ** 2 / (2 * NOMINAL_DT)
        out.angular_velocity_covariance = [var_w, 0.0, 0.0, 0.0, var_w, 0.0, 0.0, 0.0, var_w]
        out.linear_acceleration = raw.linear_acceleration
        out.linear_acceleration_covariance = raw.linear_acceleration_covariance
        return out


def main(args=None):
    raise SystemExit(main_for(AttitudeEstimatorNode, args))


if __name__ == "__main__":
    main()
