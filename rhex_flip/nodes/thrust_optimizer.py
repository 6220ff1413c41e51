"""thrust_optimizer: the maximal-thrust controller and the energy-pumping state machine.

Each cycle (one per toe-contact estimate, paired by stamp with the attitude and
joint states it came from) it steps rhex_flip.control.flip_machine with the
model-based maximal-thrust policy (rhex_flip.control.max_thrust) or the
paper's open-loop baseline, and publishes rhex/hip_torque and
rhex/flip_state (when subscribed). Serves the self_right action (SelfRight). Stale or
non-finite inputs give zero torque, flagged as a fallback; never NaN.
"""
import math
from dataclasses import dataclass

import numpy as np
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.control.auto_right import AutoRight, AutoRightConfig
from rhex_flip.control.controller import CONTROLLERS, make_machine
from rhex_flip.control.flip_machine import FlipConfig, FlipMachine, Measurement, Phase
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.control.quaternion import rotate
from rhex_flip.control.start_gate import StartGate, StartGateConfig
from rhex_flip.nodes.base import Diagnostics, declare_config, declare_robot, declare_scheduling, declare_surface, declare_sensor_qos, declare_sync_timeout, main_for, stream_qos
from rhex_flip.nodes.clock_utils import stamp_ns, wall_ns
from rhex_flip.nodes.local_bus import LocalBus, publisher, subscribe
from rhex_flip.nodes.stamp_sync import LastAnswer, StampedHistory, StampOrder, StampSync
from rhex_flip.spec import ParameterError, all_finite, check_field, param, validate
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, FlipState, HipTorque, ToeContact

NOMINAL_DT = 0.002  # [s] the control period the start gate's low-pass assumes
FEEDBACK_EVERY = 10  # action feedback every 10th control cycle (50 Hz) and at each phase change


@dataclass(frozen=True)
class ThrustOptimizerSettings:
    """The node's own parameters (the cores' are FlipConfig, SweepConfig and MaxThrustConfig)."""

    controller: str = param("model_based", "the thrust policy: the maximal thrust LP (model_based) or the paper's "
                            "baseline sweeps (open_loop)", choices=CONTROLLERS)
    input_timeout: float = param(0.02, "inputs older than this (node clock) give zero torque", "s", 0.001, 1.0)

    def __post_init__(self):
        validate(self)


class _PendingGoal:
    """Stands for an accepted goal until its handle reaches execute()."""

    is_cancel_requested = False

    def publish_feedback(self, feedback):
        pass


class ThrustOptimizerNode(Node):
    def __init__(self, bus: LocalBus | None = None, **node_kwargs):
        """bus: the process's LocalBus when it shares the process with the other controller nodes."""
        super().__init__("thrust_optimizer", **node_kwargs)
        self.robot = declare_robot(self)
        self.scheduling = declare_scheduling(self)
        self.surface = declare_surface(self)
        between = "applies at the next goal; refused while a flip runs"
        self.goal = None
        settings = declare_config(self, ThrustOptimizerSettings, apply=self.apply_settings,
                                  takes_effect="input_timeout applies at once; controller at the next goal")
        self.controller, self.input_timeout = settings.controller, settings.input_timeout
        self.flip_cfg = declare_config(self, FlipConfig, apply=lambda c: self.between_goals("flip_cfg", c),
                                       takes_effect=between)
        self.sweep_cfg = declare_config(self, SweepConfig, apply=lambda c: self.between_goals("sweep_cfg", c),
                                        takes_effect=between)
        self.thrust_cfg = declare_config(self, MaxThrustConfig, apply=lambda c: self.between_goals("thrust_cfg", c),
                                         takes_effect=between)
        self.running_controller = self.controller   # the machine's (a goal may name another)
        self.machine = self.make_machine(self.controller)
        self.diag = Diagnostics(self, "maximal thrust")
        self.pub_torque = publisher(self, bus, HipTorque, "rhex/hip_torque", stream_qos())
        self.pub_state = publisher(self, bus, FlipState, "rhex/flip_state", stream_qos())
        self.sync = StampSync("contact", ["att", "joints"], self.on_sample, declare_sync_timeout(self))
        put = self.sync.put
        subscribe(self, bus, ToeContact, "rhex/toe_contact", lambda m: put("contact", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        subscribe(self, bus, Attitude, "rhex/attitude", lambda m: put("att", stamp_ns(m.header.stamp), m, wall_ns()), 10)
        qos = declare_sensor_qos(self)
        subscribe(self, bus, JointState, "joint_states", lambda m: put("joints", stamp_ns(m.header.stamp), m, wall_ns()), qos)
        subscribe(self, bus, BatteryState, "battery", self.on_battery, qos)
        self.create_timer(0.01, lambda: self.sync.poll(wall_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.battery = StampedHistory()
        self.order = StampOrder()
        self.answer = LastAnswer()
        self.last = None           # the latest Measurement
        self.gate_cfg = declare_config(self, StartGateConfig, apply=self.apply_gate,
                                       takes_effect="applies at once; the rest is timed anew")
        self.gate = StartGate(self.robot, self.gate_cfg)
        self.auto = AutoRight(declare_config(self, AutoRightConfig, apply=self.apply_auto,
                                             takes_effect="applies at once"))
        self.autonomous = False   # the running attempt was started by auto_right, not by a goal
        self._fb_phase, self._fb_count = None, 0
        self._mu_t = self.surface.mu_t   # what the LP used last (rhex/flip_state of a sample without a cycle)
        self._done_future = None
        self.action = ActionServer(self, SelfRight, "self_right", execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=lambda g: CancelResponse.ACCEPT)

    # -- run-time parameters (declare_config has refused what the specs refuse) ------------
    def between_goals(self, attribute: str, new) -> str:
        if self.goal is not None:
            return "a flip is running: change it between goals"
        setattr(self, attribute, new)   # the next goal builds its machine from it
        return ""

    def apply_settings(self, new: ThrustOptimizerSettings) -> str:
        if new.controller != self.controller and self.goal is not None:
            return "a flip is running: change the controller between goals"
        self.controller, self.input_timeout = new.controller, new.input_timeout
        return ""

    def apply_auto(self, new: AutoRightConfig) -> str:
        self.auto.cfg = new
        return ""

    def apply_gate(self, new: StartGateConfig) -> str:
        self.gate_cfg, self.gate = new, StartGate(self.robot, new)
        return ""

    def make_machine(self, controller: str) -> FlipMachine:
        return make_machine(self.robot, self.surface, controller, self.flip_cfg, self.sweep_cfg, self.thrust_cfg)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_battery(self, msg: BatteryState):
        if math.isfinite(msg.voltage) and 0.0 < msg.voltage < 100.0:
            self.battery.put(stamp_ns(msg.header.stamp), float(msg.voltage))
        else:
            self.diag.error(f"battery voltage {msg.voltage} rejected", "rejected_battery")

    # -- control cycle -----------------------------------------------------------
    def measurement(self, msgs) -> Measurement | None:
        c, att, js = msgs["contact"], msgs["att"], msgs["joints"]
        if att is None or js is None:
            return None
        if len(js.position) != 6 or len(js.velocity) != 6:
            self.diag.error("joint state is not six hips", "rejected_joint_state")
            return None
        t = stamp_ns(c.header.stamp) * 1e-9
        bat = self.battery.latest_before(stamp_ns(c.header.stamp))
        v, v_t = (bat[1], bat[0] * 1e-9) if bat else (math.nan, -math.inf)
        m = Measurement(t=t, pitch=att.pitch, pitch_rate=att.pitch_rate, pitch_acceleration=att.pitch_acceleration,
                        hip_angle=np.asarray(js.position, float), hip_speed=np.asarray(js.velocity, float),
                        battery_voltage=v, in_contact=np.asarray(c.in_contact, bool), rear_toe_stuck=c.rear_toe_stuck,
                        compression=np.asarray(c.compression, float),
                        acceleration=np.array((att.acceleration.x, att.acceleration.y, att.acceleration.z)),
                        toe_speed=np.asarray(c.toe_speed, float), toe_speed_sigma=np.asarray(c.toe_speed_sigma, float),
                        velocity=np.array((att.velocity.x, att.velocity.y, att.velocity.z)),
                        velocity_sigma=att.velocity_sigma, at_rest=bool(att.at_rest))
        if not all_finite((m.pitch, m.pitch_rate, m.pitch_acceleration, m.battery_voltage), m.hip_angle, m.hip_speed):
            self.diag.error("non-finite attitude, joint state or battery: zero torque", "rejected_nonfinite")
            return None
        now = self.now()
        inputs = (("attitude", stamp_ns(att.header.stamp) * 1e-9), ("joint_states", stamp_ns(js.header.stamp) * 1e-9))
        # how old the samples are that this torque answers: the tail-down thrust's margin is measured in
        # milliseconds of it (docs/MEASUREMENTS.md, "What carpet's latency margin rests on")
        self.diag.peak("input_age_max_ms", 1e3 * (now - min(ts for _, ts in inputs)))
        stale = [n for n, ts in inputs if now - ts > self.input_timeout]
        if t - v_t > 1.0:
            stale.append("battery")
        if stale:
            self.diag.error(f"stale input(s) {', '.join(stale)}: zero torque", "rejected_stale")
            return None
        return m

    def on_sample(self, msgs, exact):
        stamp = msgs["contact"].header.stamp
        if self.answer.repeat(stamp_ns(stamp)):
            self.diag.count("repeated_samples")
            return
        if not self.order.accept(stamp_ns(stamp)):
            self.diag.error(f"sample stamped {stamp_ns(stamp)} ns not after the last: dropped", "rejected_out_of_order")
            return
        if self.order.jumped:   # a running flip aborts on the time step (FlipMachine: stale); rest is timed anew
            self.diag.error(f"sample stamps jumped to {stamp_ns(stamp)} ns: a new timeline from here",
                            "time_jumps")
            self.gate = StartGate(self.robot, self.gate_cfg)
        m = self.measurement(msgs)
        if m is None:
            if self.goal is not None:   # zero torque now; the machine aborts after stale_timeout of these
                self.machine.missed(stamp_ns(stamp) * 1e-9)
            self.publish_safe(stamp)
            if self.machine.phase in (Phase.FLIPPED, Phase.ABORTED):   # observers see the end, and why
                r = self.machine.result()
                self.publish_state(stamp, self.machine.phase, r.thrusts, r.max_pitch, self._mu_t, None)
            self.finish_if_done()
            return
        self.last = m
        o = msgs["att"].orientation
        up_z = rotate((o.w, o.x, o.y, o.z), (0.0, 0.0, 1.0))[2]  # base_link z in the world
        self.gate.update(m.t, m.pitch, m.pitch_rate, up_z, NOMINAL_DT)
        self.start_autonomously(m.t)
        out = self.machine.step(m)
        self.publish(stamp, out)
        self.end_autonomous_attempt(m.t)
        self.diag.tick()
        if self.goal is not None:
            # feedback at every phase change and otherwise at FEEDBACK_EVERY-th samples (50 Hz): one more
            # publication per 500 Hz cycle costs the loop latency; rhex/flip_state carries every cycle to whoever subscribes
            self._fb_count += 1
            if out.phase != self._fb_phase or self._fb_count >= FEEDBACK_EVERY:
                self._fb_phase, self._fb_count = out.phase, 0
                fb = SelfRight.Feedback(phase=int(out.phase), phase_name=out.phase.name, pitch=m.pitch,
                                        thrusts=out.thrust_count)
                self.goal.publish_feedback(fb)
            if self.goal.is_cancel_requested and not self.machine.done:
                self.machine.cancel(m.t, "canceled")
        self.finish_if_done()

    def publish(self, stamp, out):
        if not np.all(np.isfinite(out.motor_torque)):  # never NaN on the wire, whatever the core did
            self.diag.error("the controller produced a non-finite torque: zero torque", "rejected_nonfinite_output")
            self.publish_safe(stamp)
            return
        msg = HipTorque(motor_torque=out.motor_torque, pair_torque=out.motor_torque.reshape(3, 2).sum(1))
        msg.header.stamp = stamp
        th = out.thrust
        if th is not None:
            msg.contact_model = th.contact_model
            msg.predicted_pitch_acceleration = float(np.nan_to_num(th.predicted_pitch_acceleration))
            msg.predicted_tail_normal_force = float(np.nan_to_num(th.predicted_tail_normal_force))
            msg.active_constraints = th.active_constraints
            msg.fallback = not th.ok
            msg.status = th.status
            msg.solve_time = th.solve_time
            if not th.ok:
                self.diag.error(f"maximal thrust unavailable ({th.status}): safe hold", "lp_fallbacks")
            self.diag.values["lp_solve_time_us"] = th.solve_time * 1e6
        else:
            msg.status = "pd" if out.phase not in (Phase.IDLE, Phase.FLIPPED) else "idle"
        self.pub_torque.publish(msg)
        self.answer.keep(stamp_ns(stamp), (self.pub_torque, msg))
        self._mu_t = out.mu_t
        self.publish_state(stamp, out.phase, out.thrust_count, out.max_pitch, out.mu_t, out.friction)

    def publish_state(self, stamp, phase: Phase, thrusts: int, max_pitch: float, mu_t: float, friction) -> None:
        """rhex/flip_state; a final phase carries the attempt's outcome (the result's message)."""
        if not self.pub_state.get_subscription_count():  # a publication less per cycle when nobody records it
            return
        st = FlipState(phase=int(phase), phase_name=phase.name, thrust_count=thrusts, max_pitch=max_pitch,
                       controller=self.running_controller, autonomous=self.autonomous, mu_t=mu_t,
                       mu_t_estimate=math.nan, mu_t_sigma=math.inf)
        if friction is not None:
            st.mu_t_estimate, st.mu_t_sigma = float(friction.mu_t), float(friction.sigma)
            st.mu_t_samples = friction.samples
        if phase in (Phase.FLIPPED, Phase.ABORTED):
            st.outcome = self.machine.result().message
        st.header.stamp = stamp
        self.pub_state.publish(st)

    def publish_safe(self, stamp):
        msg = HipTorque(fallback=True, status="invalid or stale inputs")
        msg.header.stamp = stamp
        self.pub_torque.publish(msg)
        self.answer.keep(stamp_ns(stamp), (self.pub_torque, msg))

    def begin_attempt(self, controller: str, t: float, max_thrusts: int | None = None) -> None:
        """A new attempt at t, a goal's or auto_right's: a machine with the parameters as they are now."""
        self.running_controller = controller
        self.machine = self.make_machine(controller)
        self.t_goal = t
        self.machine.start(t, max_thrusts)

    # -- autonomous self-righting (control/auto_right.py) ---------------------------------
    def start_autonomously(self, t: float) -> None:
        busy = self.goal is not None or self.autonomous
        if self.auto.update(t, self.gate.on_back(), self.gate.at_rest(), busy):
            self.begin_attempt(self.controller, t)
            self.autonomous = True
            self.get_logger().info(f"auto_right: on its back at rest for {self.auto.cfg.delay} s: flipping "
                                   f"(attempt {self.auto.tried} of {self.auto.cfg.attempts})")
            self.diag.count("autonomous_starts")

    def end_autonomous_attempt(self, t: float) -> None:
        if self.autonomous and self.goal is None and self.machine.finished:
            r = self.machine.result()
            self.auto.ended(t, r.success)
            self.autonomous = False
            self.machine.release()
            self.get_logger().info(f"auto_right: attempt ended: {r.message}")
            if self.auto.exhausted:
                self.get_logger().warn(f"auto_right: {self.auto.cfg.attempts} attempts did not right the robot: "
                                       f"waiting for a goal, or for the robot off its back")

    # -- action --------------------------------------------------------------------
    def on_goal(self, goal: SelfRight.Goal):
        why = self.refusal(goal)
        if why:
            self.get_logger().warn(f"self_right goal refused: {why}")
            return GoalResponse.REJECT
        if self.autonomous:   # the goal takes over the autonomous attempt under way (it asked for nothing else)
            self.autonomous, self.t_goal = False, self.last.t
            self.goal = _PendingGoal()
            return GoalResponse.ACCEPT
        # Start now, before the acceptance is answered: the attempt begins at the
        # next sample whatever the executor's scheduling (reproducible in lockstep).
        self.begin_attempt(goal.controller or self.controller, self.last.t, goal.max_thrusts or None)
        self.goal = _PendingGoal()
        return GoalResponse.ACCEPT

    def refusal(self, goal) -> str:
        if self.goal is not None:
            return "a flip is already running"
        if self.autonomous:
            if (goal.controller or self.running_controller) != self.running_controller or goal.max_thrusts:
                return (f"an autonomous flip ({self.running_controller}) is running: a goal takes it over only as "
                        f"it is (no other controller, max_thrusts 0)")
            return ""
        if goal.controller and goal.controller not in CONTROLLERS:
            return f"unknown controller {goal.controller!r}"
        if goal.max_thrusts:
            try:
                check_field(FlipConfig, "max_thrusts", goal.max_thrusts)
            except ParameterError as exc:
                return f"goal {exc}"
        return self.gate.refusal()

    async def execute(self, goal_handle):
        self.goal = goal_handle
        self._done_future = rclpy.task.Future()
        self.finish_if_done()
        await self._done_future
        r = self.machine.result()
        res = SelfRight.Result(success=r.success, thrusts=r.thrusts, max_pitch=r.max_pitch,
                               duration=r.t_end - self.t_goal, message=r.message)   # finished: t_end is set
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif res.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        log = self.get_logger().info if res.success else self.get_logger().warn
        log(f"self_right: {r.message} ({r.thrusts} thrust(s), max pitch {r.max_pitch:.2f} rad)")
        self.goal = None
        self.auto.ended(self.last.t if self.last else 0.0, r.success)
        self.machine.release()
        return res

    def finish_if_done(self):
        if self.goal is not None and self.machine.finished and self._done_future is not None and not self._done_future.done():
            self._done_future.set_result(True)


def main(args=None):
    raise SystemExit(main_for(ThrustOptimizerNode, args))


if __name__ == "__main__":
    main()
