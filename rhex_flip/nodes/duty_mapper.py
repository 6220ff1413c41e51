"""duty_mapper: hip torque command -> PWM duty per motor (eq. 17).

Subscribes rhex/hip_torque (HipTorque), joint_states (JointState, six hips),
battery (BatteryState); publishes motor/duty (MotorDuty) once per torque
command, stamped with the command's stamp, and zeros whenever the command is
older than command_timeout (checked on every joint state, answering it, once
commands have come, and by a timer).
Refused and counted in /diagnostics (the previous command stays, so a dead
or confused optimizer ends in zero duty by the timeout): a command with NaN
or Inf, a command stamped before the newest accepted one (after the timeout,
a later one is taken however far ahead: a restarted optimizer's), hip speeds that
are not six finite values, a battery voltage outside (0, 100) V. A command
beyond the motor limits gives duty clipped to [-1, 1] (counted). The
command_timeout parameter may be changed at run time within its range.
"""
from dataclasses import dataclass

import rclpy  # noqa: F401  (imported first: the ROS wheels set up their libraries)
from rclpy.node import Node
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.control.duty_map import DutyMapper
from rclpy.clock import Clock, ClockType

from rhex_flip.nodes.base import Diagnostics, declare_config, declare_robot, declare_scheduling, declare_sensor_qos, declare_sync_timeout, main_for, stream_qos
from rhex_flip.nodes.clock_utils import stamp_ns, wall_ns
from rhex_flip.nodes.local_bus import LocalBus, publisher, subscribe
from rhex_flip.nodes.stamp_sync import StampedHistory, StampOrder, StampSync
from rhex_flip.spec import param, validate
from rhex_flip_msgs.msg import HipTorque, MotorDuty


@dataclass(frozen=True)
class DutyMapperSettings:
    """The node's own parameters."""

    command_timeout: float = param(DutyMapper.command_timeout, "a torque command older than this gives zero duty; "
                                   "too long lets a dead optimizer's last torque drive the motors", "s", 0.001, 0.5)

    def __post_init__(self):
        validate(self)


class DutyMapperNode(Node):
    def __init__(self, bus: LocalBus | None = None, **node_kwargs):
        """bus: the process's LocalBus when it shares the process with the other controller nodes."""
        super().__init__("duty_mapper", **node_kwargs)
        robot = declare_robot(self)
        self.scheduling = declare_scheduling(self)
        timeout = declare_config(self, DutyMapperSettings, apply=self.apply_settings,
                                 takes_effect="applies at once").command_timeout
        self.mapper = DutyMapper(robot, command_timeout=timeout, state_timeout=timeout)
        self.diag = Diagnostics(self, "duty mapping")
        self.pub = publisher(self, bus, MotorDuty, "motor/duty", stream_qos())
        # Each command is mapped with the hip speeds of the sample it answers (same stamp).
        self.sync = StampSync("torque", ["joints"], self.on_command, declare_sync_timeout(self))
        self.battery = StampedHistory()
        subscribe(self, bus, HipTorque, "rhex/hip_torque",
                                 lambda m: self.sync.put("torque", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        qos = declare_sensor_qos(self)
        subscribe(self, bus, JointState, "joint_states", self.on_joint_state, qos)
        subscribe(self, bus, BatteryState, "battery", self.on_battery, qos)
        self.create_timer(0.01, lambda: self.sync.poll(wall_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(timeout / 2.0, self.on_watchdog)
        self._zeroed = False
        self._had_command = False
        self.order = StampOrder(strict=False)  # an equal stamp is the same sample's command again

    def apply_settings(self, new: DutyMapperSettings) -> str:
        """A run-time command_timeout (declare_config has refused what its spec refuses)."""
        self.mapper.command_timeout = self.mapper.state_timeout = new.command_timeout
        return ""

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_command(self, msgs, exact):
        self._had_command = True
        cmd, joints = msgs["torque"], msgs["joints"]
        now = self.now()
        if joints is not None and not self.mapper.set_hip_speeds(joints.velocity, now):
            self.diag.error(self.mapper.status.last_error, "rejected_joint_state")
        bat = self.battery.latest_before(stamp_ns(cmd.header.stamp))
        if bat is not None and not self.mapper.set_battery(bat[1], now):
            self.diag.error(self.mapper.status.last_error, "rejected_battery")
        # After the watchdog's timeout the last command is over: a new optimizer's first command, however
        # much later it is stamped, starts the stream at once (an older one is still refused).
        if not self.order.accept(stamp_ns(cmd.header.stamp), any_gap=not self.mapper.command_fresh(now)):
            self.diag.error(f"torque command stamped {stamp_ns(cmd.header.stamp)} ns, before the newest "
                            f"{self.order.last} ns: refused", "rejected_out_of_order")
        else:
            if self.order.jumped:
                self.diag.error(f"torque command stamps jumped to {stamp_ns(cmd.header.stamp)} ns: a new "
                                "timeline from here", "time_jumps")
            if not self.mapper.set_torque(cmd.motor_torque, now):
                self.diag.error(self.mapper.status.last_error, "rejected_torque")
        self.publish(cmd.header.stamp)

    def on_joint_state(self, msg: JointState):
        self.sync.put("joints", stamp_ns(msg.header.stamp), msg, wall_ns())
        # Commands stopped: answer every sample with zero duty (the watchdog). Before the first
        # command nothing answers (the timer sends one zero): a sample then gets one answer, the
        # optimizer's, so a lockstep simulator never steps on ahead of a controller still starting.
        if self._had_command and not self.mapper.command_fresh(self.now()):
            self.publish(msg.header.stamp)

    def on_battery(self, msg: BatteryState):
        if 0.0 < msg.voltage < 100.0:  # False for NaN
            self.battery.put(stamp_ns(msg.header.stamp), msg.voltage)
        else:
            self.diag.error(f"battery voltage {msg.voltage} is not in (0, 100) V: refused", "rejected_battery")

    def on_watchdog(self):
        if not self.mapper.command_fresh(self.now()) and not self._zeroed:
            self.publish(self.get_clock().now().to_msg())

    def publish(self, stamp):
        duty = self.mapper.duty(self.now())
        self._zeroed = not duty.any()
        msg = MotorDuty(duty=duty)
        msg.header.stamp = stamp
        self.pub.publish(msg)
        self.diag.tick()
        self.diag.counters["stale_zeroed"] = self.mapper.status.stale_zeroed
        self.diag.counters["clipped"] = self.mapper.status.clipped


def main(args=None):
    raise SystemExit(main_for(DutyMapperNode, args))


if __name__ == "__main__":
    main()
