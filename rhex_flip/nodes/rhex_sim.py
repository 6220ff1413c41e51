"""rhex_sim: the simulated RHex 1.5 hardware (rhex_flip.sim on MuJoCo) as a ROS node.

Publishes imu/data_raw (REP-145), joint_states, battery, rhex/ground_truth and
/clock; subscribes motor/duty. clock_mode 'lockstep' publishes a sample,
waits for the duty that answers it (same stamp), then steps: deterministic on
a loaded machine. 'realtime' keeps the physics on the wall clock: each 2 ms
tick steps it up to the node clock and publishes the newest sample, stamped
with its physics time (as a hardware-stamped IMU), so that stamps and physics
never part when a tick comes late.
Either way a duty older than watchdog_timeout (node clock) acts as zero, and
the duty computed from a sample acts one period later, as on the robot.

Fault injection (parameters fault.*, all off by default): plant faults (gyro
bias step, battery sag, toe friction along the ground) wrap the simulator
(rhex_flip.sim.faults); message faults (fault.imu_drop_rate,
fault.sensor_latency) act on the messages (rhex_flip.sim.message_faults). In
lockstep (rhex_flip.sim.lockstep) the simulator waits for the answer to the
sample it has just released, so the loop stays deterministic with latency +
one period of actuation delay; it never waits for an answer to a sample whose
IMU message was dropped (none will come) and steps on.
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy  # noqa: F401
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState, Imu, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from rhex_flip import suite
from rhex_flip.model.params import config_dir, read_ros_parameters
from rhex_flip.nodes.base import (Diagnostics, StartupError, declare_config, declare_robot, declare_scheduling, declare_surface, main_for,
                                  stream_qos)
from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.sim.duty_latch import DutyLatch
from rhex_flip.sim.faults import FaultySimulator, PlantFaults
from rhex_flip.sim.lockstep import Action, Lockstep
from rhex_flip.sim.message_faults import IMU_DROP_RATE, SENSOR_LATENCY, SensorMessageFaults
from rhex_flip.sim.sim_params import SimParams
from rhex_flip.sim.simulator import Pose, Simulator
from rhex_flip.spec import ParameterError, param, required, validate
from rhex_flip_msgs.msg import BodyState, MotorDuty
from rhex_flip_msgs.srv import ResetSim



@dataclass(frozen=True)
class RhexSimSettings:
    """The node's own parameters (the simulator's are SimParams, the plant faults' PlantFaults)."""

    sim_params_file: str = required("YAML (ros__parameters, section sim:) with the sim's settings and plant "
                                    "overrides (default: the installed config/sim.yaml)")
    seed: int = param(1, "seed of every noise stream (same seed: identical run)", "", 0, 2**31 - 1)
    clock_mode: str = param("lockstep", "lockstep: sim time, waits for each answer; realtime: the wall clock",
                            choices=("lockstep", "realtime"))
    watchdog_timeout: float = param(0.02, "a duty older than this acts as zero", "s", 0.001, 1.0)
    lockstep_answer_timeout: float = param(0.2, "wall time to wait for an answer before stepping without one", "s",
                                           0.001, 10.0)
    follower_window: float = param(0.0, "lockstep: stay at most this far ahead of the newest stamp on "
                                   "rhex_sim/follower (a recorder that must miss nothing); 0: no follower", "s",
                                   0.0, 10.0)
    max_catch_up: float = param(0.1, "realtime: after a late tick the physics steps up to the wall clock, the "
                                "periods in between unpublished (late_ticks), by at most this much; beyond it the "
                                "world waits (lost_periods)", "s", 0.002, 1.0, name="realtime_max_catch_up")
    battery_period: float = param(0.02, "battery state publication period", "s", 0.002, 10.0)
    world_frame: str = param("odom", "frame of the ground truth")
    pause_at: float = param(0.0, "sim time at which to pause (lockstep) until rhex_sim/start; 0: never. A trial "
                            "pauses to send its goal at a reproducible sample", "s", 0.0, 1e6)
    autostart: bool = param(True, "step from the start; false: wait for the rhex_sim/start service (a recorder "
                            "or test can then subscribe first and miss nothing)")
    imu_frame: str = param("imu_link", "frame of the IMU samples (aligned with base_link)")
    imu_drop_rate: float = param(0.0, "probability that an IMU message is dropped (seeded by 'seed')", "-",
                                 0.0, 1.0, name=IMU_DROP_RATE)
    sensor_latency: float = param(0.0, "IMU and joint-state messages are published this much later (node clock, "
                                  "rounded up to whole periods)", "s", 0.0, 0.1, name=SENSOR_LATENCY)

    def __post_init__(self):
        validate(self)


def declare_sim_params(node: Node, path: str) -> SimParams:
    """sim.* from the sim parameter file, each overridable as a node parameter."""
    try:
        defaults = SimParams.file_values(read_ros_parameters(Path(path), "sim"))
    except ParameterError as exc:
        raise StartupError(str(exc)) from None
    return declare_config(node, SimParams, defaults=defaults)


class RhexSimNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("rhex_sim", **node_kwargs)
        robot = declare_robot(self)
        self.scheduling = declare_scheduling(self)
        surface = declare_surface(self)
        settings = declare_config(self, RhexSimSettings, defaults={"sim_params_file": str(config_dir() / "sim.yaml")})
        sim_params = declare_sim_params(self, settings.sim_params_file)
        self.seed, self.mode, timeout = settings.seed, settings.clock_mode, settings.watchdog_timeout
        self.answer_timeout, self.follower_window = settings.lockstep_answer_timeout, settings.follower_window
        self.battery_period, self.frame = settings.battery_period, settings.world_frame
        self.max_catch_up = settings.max_catch_up
        pause_at, autostart, self.imu_frame = settings.pause_at, settings.autostart, settings.imu_frame
        self.plant_faults = declare_config(self, PlantFaults)
        imu_drop_rate, latency = settings.imu_drop_rate, settings.sensor_latency
        self._args = (robot, sim_params, surface)
        try:
            self.sim = self.make_sim(self.seed)
        except (ParameterError, ValueError) as exc:
            raise StartupError(str(exc)) from None
        self.faults = SensorMessageFaults(latency, imu_drop_rate, self.seed)
        self.lock = Lockstep(self.answer_timeout, self.follower_window, pause_at, autostart)
        self._last_out = None      # (JointState, Imu or None) last released: offered again while nobody answers
        self.period = sim_params.control_period
        self.z_rest = float(self.sim.sample().truth.position[2])
        self.latch = DutyLatch(timeout, delay_steps=1 if self.mode == "lockstep" else 0)
        self.diag = Diagnostics(self, "simulated hardware")
        if self.mode == "lockstep":
            self.diag.report = lambda: {"lockstep": self.lock.describe(self.sim.time, self.wall_s())}
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        out = stream_qos()
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", out)
        self.pub_imu = self.create_publisher(Imu, "imu/data_raw", out)
        self.pub_js = self.create_publisher(JointState, "joint_states", out)
        self.pub_bat = self.create_publisher(BatteryState, "battery", out)
        self.pub_truth = self.create_publisher(BodyState, "rhex/ground_truth", out)
        self.create_subscription(MotorDuty, "motor/duty", self.on_duty, qos)
        self.create_service(ResetSim, "rhex_sim/reset", self.on_reset)
        if self.follower_window > 0.0:
            self.create_subscription(Header, "rhex_sim/follower", self.on_follower, qos)
        self.create_service(Trigger, "rhex_sim/start", self.on_start)
        self._t0_ns = self.get_clock().now().nanoseconds if self.mode == "realtime" else 0
        self._last_battery = -float("inf")
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "lockstep":
            self.create_timer(0.01, self.on_lockstep_timeout, clock=self._wall)
            if self.lock.running:
                self.publish_sample()
        else:
            self.create_timer(self.period, self.on_realtime_tick, clock=self._wall)

    def make_sim(self, seed: int):
        sim = Simulator(*self._args, seed=seed)
        return FaultySimulator(sim, self.plant_faults) if self.plant_faults != PlantFaults() else sim

    # -- time ------------------------------------------------------------------
    def stamp_of(self, t_sim: float) -> int:
        return self._t0_ns + int(round(t_sim * 1e9))

    def now_s(self) -> float:
        """The node's clock in sim seconds (lockstep: sim time; realtime: wall time since start)."""
        if self.mode == "lockstep":
            return self.sim.time
        return (self.get_clock().now().nanoseconds - self._t0_ns) * 1e-9

    def driver_s(self) -> float:
        """The motor drivers' clock, which the watchdog times commands on: sim time in lockstep; in real time the
        steady wall clock, not now_s(), which steps back when the world waits (lost periods) and would keep a
        stale command alive that much longer."""
        return self.sim.time if self.mode == "lockstep" else self.wall_s()

    # -- duty in -----------------------------------------------------------------
    def on_duty(self, msg: MotorDuty):
        duty = np.asarray(msg.duty, dtype=float)
        bad = ~(np.abs(duty) <= 1.0) if duty.shape == (6,) else np.ones(6, bool)
        if bad.any():
            self.diag.error(f"duty {list(np.round(duty, 3))} has NaN, Inf or |d| > 1: those motors get zero torque",
                            "rejected_duty")
        self.latch.receive(duty, self.driver_s())
        if self.mode == "lockstep" and self.lock.answer(stamp_ns(msg.header.stamp)):
            self.advance()

    def wall_s(self) -> float:
        return self._wall.now().nanoseconds * 1e-9

    def on_start(self, req, res):
        if self.mode == "realtime":
            if not self.lock.running:
                self.lock.running = True
                self._t0_ns = self.get_clock().now().nanoseconds - int(round(self.sim.time * 1e9))
        else:
            action = self.lock.start()
            if action is Action.STEP:   # paused after an answer: step on
                self.advance()
            elif action is Action.PUBLISH and not self.publish_sample():  # nothing to answer (latency): step on
                self.advance()
        res.success, res.message = True, "running"
        return res

    def on_follower(self, msg: Header):
        if self.lock.follower((stamp_ns(msg.stamp) - self._t0_ns) * 1e-9, self.sim.time) is Action.STEP:
            self.advance()

    def on_lockstep_timeout(self):
        action = self.lock.timeout(self.wall_s())
        if action is Action.REPUBLISH:  # the controller graph is not up yet: offer the sample again
            self.republish()
        elif action is Action.STEP:
            self.diag.count("unanswered_samples")
            self.advance()

    def on_realtime_tick(self):
        """Step the physics up to the node clock and publish the newest sample. Periods stepped unpublished after
        a late tick count as late_ticks; beyond max_catch_up the world waits (t0 moves on: lost_periods), so
        published samples + late_ticks account for the wall time and stamps always carry physics time."""
        if not self.lock.running:
            return
        due = int(round((self.now_s() - self.sim.time) / self.period))   # whole periods the physics is behind
        if due <= 0:
            return
        steps = min(due, max(1, int(round(self.max_catch_up / self.period))))
        if due > steps:
            self._t0_ns += int(round((due - steps) * self.period * 1e9))
            self.diag.count("lost_periods", due - steps)
        if due > 1:
            self.diag.count("late_ticks", due - 1)
        for k in range(steps):
            self.advance(publish=k == steps - 1)

    # -- physics -------------------------------------------------------------------
    def advance(self, publish: bool = True):
        """Step once (realtime; publish: the sample too) or, in lockstep, until a released sample awaits its
        answer."""
        while True:
            if self.mode == "lockstep" and self.lock.before_step(self.sim.time) is not Action.STEP:
                return   # paused until rhex_sim/start, or held until the follower catches up
            duty = self.latch.for_next_step(self.driver_s())
            self.sim.step(duty)
            self.diag.counters["watchdog_trips"] = self.latch.watchdog_trips
            self.diag.counters["rejected_motor_commands"] = self.sim.rejections.total
            if self.mode != "lockstep":
                if publish:
                    self.publish_sample()
                return
            if self.publish_sample():
                return

    def publish_sample(self) -> bool:
        """Publish the sample just taken (IMU and joint states through the fault delay line).

        Returns whether an answer is now awaited: a sample with its IMU message was released.
        """
        s = self.sim.sample()
        ns = self.stamp_of(s.t)
        stamp = rclpy.time.Time(nanoseconds=ns).to_msg()
        if self.mode == "lockstep":
            self.pub_clock.publish(ClockMsg(clock=stamp))
        js = JointState(name=list(suite.HIP_JOINTS), position=s.hip_angle.tolist(), velocity=s.hip_velocity.tolist(),
                        effort=s.hip_torque.tolist())
        js.header.stamp = stamp
        imu = self.imu_message(s, stamp)
        if self.faults.drop_imu():
            imu = None
            self.diag.count("dropped_imu")
        if s.t - self._last_battery >= self.battery_period - 1e-9 or s.t < self._last_battery:
            self._last_battery = s.t
            bat = BatteryState(voltage=float(s.battery_voltage), present=True,
                               power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_NIMH)
            bat.header.stamp = stamp
            self.pub_bat.publish(bat)
        if self.pub_truth.get_subscription_count():  # ground truth only for whoever listens (trials, tests)
            self.pub_truth.publish(self.body_state(s, stamp))
        now = self.now_s()
        self.faults.push(now, ns, js, imu)
        awaited, released_t = None, None
        for ns_k, js_k, imu_k in self.faults.due(now):
            self._last_out = (js_k, imu_k)
            released_t = (ns_k - self._t0_ns) * 1e-9
            self.pub_js.publish(js_k)
            if imu_k is not None:
                self.pub_imu.publish(imu_k)
                awaited = ns_k
        self.diag.tick()
        return self.lock.released(released_t, awaited, self.wall_s())

    def republish(self):
        """Offer the last released sample again (the graph was not up when it went out)."""
        if self._last_out is not None:
            js, imu = self._last_out
            self.pub_clock.publish(ClockMsg(clock=js.header.stamp))
            self.pub_js.publish(js)
            if imu is not None:
                self.pub_imu.publish(imu)
        self.lock.offered_again(self.wall_s())

    def imu_message(self, s, stamp) -> Imu:
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, self.imu_frame
        imu.orientation_covariance[0] = -1.0  # REP-145: no orientation in a raw IMU message
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (float(v) for v in s.gyro)
        imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (float(v) for v in s.accel)
        pr = self.sim.plant_robot
        gv, av = pr.gyro_noise_density ** 2 / (2 * self.period), pr.accel_noise_density ** 2 / (2 * self.period)
        imu.angular_velocity_covariance = [gv, 0.0, 0.0, 0.0, gv, 0.0, 0.0, 0.0, gv]
        imu.linear_acceleration_covariance = [av, 0.0, 0.0, 0.0, av, 0.0, 0.0, 0.0, av]
        return imu

    def body_state(self, s, stamp) -> BodyState:
        g = s.truth
        msg = BodyState(pitch=float(g.alpha), pitch_rate=float(g.alpha_dot),
                        tail_normal_force=float(g.tail_normal_force), tail_contact=bool(g.tail_normal_force > 0.0),
                        toe_contact=[bool(v) for v in g.pair_contact], toe_stuck=[bool(v) for v in g.pair_stuck],
                        energy=g.body_energy(self.sim.plant_robot, self.z_rest))
        msg.header.stamp, msg.header.frame_id = stamp, self.frame
        msg.position.x, msg.position.y, msg.position.z = (float(v) for v in g.position)
        msg.velocity.x, msg.velocity.y, msg.velocity.z = (float(v) for v in g.velocity)
        w = g.angular_velocity
        msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in w)
        msg.toe_slip_velocity = g.pair_slip_velocity()
        msg.leg_compression = [float(v) for v in g.pair_compression()]
        return msg

    # -- reset service -----------------------------------------------------------------
    def on_reset(self, req: ResetSim.Request, res: ResetSim.Response):
        self._last_stamp_ns = self.stamp_of(self.sim.time)
        try:
            if req.seed:
                self.sim = self.make_sim(int(req.seed))
            hips = list(req.hip_angles) or None
            self.sim.reset(Pose(hip_angles=hips, alpha=req.pitch, x=req.x), settle=not req.no_settle)
        except (ValueError, ParameterError) as exc:
            res.success, res.message = False, str(exc)
            return res
        self.latch.clear()
        self.faults.clear()
        self.lock.reset()
        self.z_rest = float(self.sim.sample().truth.position[2])
        # Stamps stay monotonic across resets: sim time restarts at 0 after this offset.
        self._t0_ns = (self.get_clock().now().nanoseconds - int(round(self.sim.time * 1e9)) if self.mode == "realtime"
                       else self._last_stamp_ns + int(round(self.period * 1e9)))
        self._last_battery = -float("inf")
        if not self.publish_sample() and self.mode == "lockstep" and self.lock.running:
            self.advance()
        res.success, res.message, res.time = True, "reset", self.sim.time
        return res


def main(args=None):
    raise SystemExit(main_for(RhexSimNode, args))


if __name__ == "__main__":
    main()
