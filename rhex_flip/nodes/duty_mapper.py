"""duty_mapper: hip torque command -> PWM duty per motor (eq. 17).

Subscribes rhex/hip_torque (HipTorque), joint_states (JointState, six hips),
battery (BatteryState); publishes motor/duty (MotorDuty) once per torque
command, stamped with the command's stamp, and zeros whenever the command is
older than command_timeout (checked on every joint state and by a timer).
"""
import rclpy  # noqa: F401  (imported first: the ROS wheels set up their libraries)
from rclpy.node import Node
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.control.duty_map import DutyMapper
from rhex_flip.nodes.base import Diagnostics, declare, declare_robot, main_for
from rhex_flip_msgs.msg import HipTorque, MotorDuty


class DutyMapperNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("duty_mapper", **node_kwargs)
        robot = declare_robot(self)
        timeout = declare(self, "command_timeout", 0.02,
                          "[s] a torque command older than this gives zero duty; too long lets a dead "
                          "optimizer's last torque drive the motors", 0.001, 0.5)
        self.mapper = DutyMapper(robot, command_timeout=timeout, state_timeout=timeout)
        self.diag = Diagnostics(self, "duty mapping")
        self.pub = self.create_publisher(MotorDuty, "motor/duty", 10)
        self.create_subscription(HipTorque, "rhex/hip_torque", self.on_torque, 10)
        self.create_subscription(JointState, "joint_states", self.on_joint_state, 10)
        self.create_subscription(BatteryState, "battery", self.on_battery, 10)
        self.create_timer(timeout / 2.0, self.on_watchdog)
        self._last_stamp = None
        self._zeroed = False

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_torque(self, msg: HipTorque):
        if not self.mapper.set_torque(msg.motor_torque, self.now()):
            self.diag.error(self.mapper.status.last_error, "rejected_torque")
        self.publish(msg.header.stamp)

    def on_joint_state(self, msg: JointState):
        if not self.mapper.set_hip_speeds(msg.velocity, self.now()):
            self.diag.error(self.mapper.status.last_error, "rejected_joint_state")
        self._last_stamp = msg.header.stamp
        if not self.mapper.command_fresh(self.now()):
            self.publish(msg.header.stamp)

    def on_battery(self, msg: BatteryState):
        if not self.mapper.set_battery(msg.voltage, self.now()):
            self.diag.error(self.mapper.status.last_error, "rejected_battery")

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
