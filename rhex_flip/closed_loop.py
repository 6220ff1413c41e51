"""The controller cores against the simulated plant with no ROS, sample for sample as the node graph.

Each control period: the plant's sample -> attitude estimator -> contact
detector -> start gate, state machine (+ thrust policy) -> duty mapper -> the
plant, whose motor drivers (sim.duty_latch, as rhex_sim's) apply the duty one
period later (the real loop's actuation delay). Faults are rhex_sim's fault.*
parameters: plant faults wrap the simulator (sim.faults), message faults
(sensor latency, lost IMU samples) hold samples back or drop them
(sim.message_faults), as the node does in lockstep. The controller is wired
by rhex_flip.control.controller, as in the thrust_optimizer node, so this is
the fast way to study a controller, and the reference the ROS tests are
compared with. It sits above both control/ and
sim/ (docs/ARCHITECTURE.md): the plant knows nothing of the controller.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from rhex_flip import suite
from rhex_flip.control.attitude import AttitudeEstimator
from rhex_flip.control.contact_state import ContactConfig, ToeContactDetector
from rhex_flip.control.controller import make_machine
from rhex_flip.control.duty_map import DutyMapper
from rhex_flip.control.flip_machine import FlipConfig, Measurement, Phase
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.control.quaternion import rotate
from rhex_flip.control.start_gate import StartGate, StartGateConfig
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.sim.duty_latch import DutyLatch
from rhex_flip.sim.faults import FaultySimulator, PlantFaults
from rhex_flip.sim.message_faults import IMU_DROP_RATE, SENSOR_LATENCY, SensorMessageFaults
from rhex_flip.sim.model_plant import ModelPlant
from rhex_flip.sim.sim_params import SimParams
from rhex_flip.sim.simulator import Pose, Simulator


CORE_TIMES = ("attitude estimator", "contact detector", "flip machine + policy", "duty mapper")
MESSAGE_FAULTS = {SENSOR_LATENCY: 0.0, IMU_DROP_RATE: 0.0}   # rhex_sim's, off


def split_faults(faults: dict | None) -> tuple[PlantFaults, float, float]:
    """rhex_sim fault.* parameters (e.g. a sweep preset) -> (plant faults, sensor latency [s], IMU drop rate)."""
    values = dict(faults or {})
    message = {k: float(values.pop(k, v)) for k, v in MESSAGE_FAULTS.items()}
    plant = {}
    for name, value in values.items():
        if not name.startswith(PlantFaults.PREFIX):
            raise ValueError(f"fault parameter {name!r} must start with {PlantFaults.PREFIX!r}")
        plant[name[len(PlantFaults.PREFIX):]] = tuple(value) if isinstance(value, (list, tuple)) else value
    return PlantFaults.from_dict(plant), message[SENSOR_LATENCY], message[IMU_DROP_RATE]


@dataclass
class TrialLog:
    """Per-cycle arrays of one closed-loop run and its outcome."""

    columns: dict = field(default_factory=dict)
    success: bool = False     # the machine reported FLIPPED and the robot ends upright (the ROS trial's verdict;
    #                           on the model plant, which stops at the tip-over, FLIPPED alone)
    flipped: bool = False     # the machine reported FLIPPED
    upright: bool = False     # ground truth at the end: |alpha| > pi - suite.UPRIGHT_TOLERANCE (on its belly)
    end_pitch: float = math.nan  # [rad] ground-truth alpha at the end of the run
    thrusts: int = 0
    max_pitch: float = 0.0
    flip_time: float = math.nan
    message: str = ""
    mu_t_estimate: float = math.nan   # the online toe friction fit at the end (thrust estimate_friction), or nan
    mu_t_sigma: float = math.nan
    mu_t_samples: int = 0
    friction_samples: list = field(default_factory=list)   # the online fit's ForceSamples (estimate_friction)

    def add(self, **values):
        for k, v in values.items():
            self.columns.setdefault(k, []).append(v)

    def array(self, name: str) -> np.ndarray:
        return np.asarray(self.columns[name])


def run_flip(robot: RobotParams, surface: SurfaceParams, sim_params: SimParams, controller: str = "model_based",
             seed: int = 1, t_max: float = 8.0, rest_time: float = 0.5, flip_config: FlipConfig = FlipConfig(),
             max_thrusts: int | None = None, settle_after_flip: float = 1.5,
             thrust_config: MaxThrustConfig = MaxThrustConfig(), contact_config: ContactConfig = ContactConfig(),
             sweep_config: SweepConfig | None = None, start_pose: Pose | None = None,
             plant: str = "mujoco", gate_config: StartGateConfig = StartGateConfig(),
             faults: dict | None = None) -> TrialLog:
    """One simulated self-righting attempt from rest upside down; returns the log.

    start_pose: where the robot starts before settling (default: the start
    pose; e.g. legs left wherever a fall put them).

    The attempt starts at the first sample from rest_time on that the start
    gate allows (upside down, flat, at rest), as a self_right goal would.
    The run ends settle_after_flip after the machine finishes (FLIPPED or
    ABORTED), even past t_max, so that the landing is seen: success needs the
    robot upright (on its belly) at the end, as in the ROS trial.

    faults: rhex_sim fault.* parameters (trial.sweep_scenarios.FAULTS), MuJoCo plant only. Their times are
    sim time: a preset timed for the ROS trial's goal at 1 s wants rest_time 1.0.
    """
    plant_faults, latency, drop_rate = split_faults(faults)
    if plant != "mujoco" and (plant_faults != PlantFaults() or latency or drop_rate):
        raise ValueError("faults act on the MuJoCo plant only")
    if plant == "model":
        # The paper's model simulation (Sec. VI-D): its rigid point-toe model as the plant, the same
        # controller cores on point toes, the stick read from the true toe velocity, and the paper's state
        # machine: the plant's tail cannot lift, so there is no tail constraint for a retry to spend.
        robot = dataclasses.replace(robot, toe_radius=0.0)
        flip_config = dataclasses.replace(flip_config, tail_free_retry=False)
        sim = ModelPlant(robot, sim_params, surface, seed=seed)
    elif plant == "mujoco":
        sim = Simulator(robot, sim_params, surface, seed=seed)
        if plant_faults != PlantFaults():
            sim = FaultySimulator(sim, plant_faults)
    else:
        raise ValueError(f"plant {plant!r} must be 'mujoco' or 'model'")
    if start_pose is not None:
        sim.reset(start_pose)
    est = AttitudeEstimator(robot=robot)
    det = ToeContactDetector(robot, contact_config)
    machine = make_machine(robot, surface, controller, flip_config, sweep_config or SweepConfig(), thrust_config)
    gate = StartGate(robot, gate_config)
    mapper = DutyMapper(robot)
    log = TrialLog()
    drivers = DutyLatch()
    messages = SensorMessageFaults(latency, drop_rate, seed)
    z_rest = float(sim.sample().truth.position[2])
    started = False
    t_end = t_max
    finished = False
    last_t = None   # the last sample the controller got
    clock = time.perf_counter
    while True:
        now = sim.sample()
        messages.push(now.t, 0, now, None if messages.drop_imu() else now)
        # an IMU sample starts the controller's cycle, as imu/data_raw does the node graph's
        s = next((imu for _, _, imu in messages.due(now.t) if imu is not None), None)
        if s is None:   # none this period (held back, or lost): the drivers hold the last duty
            if now.t >= t_end:
                break
            sim.step(drivers.for_next_step(now.t))
            continue
        # whole periods since the last IMU sample, as the nodes' integer-ns stamps give them
        dt = sim_params.control_period * (max(1, round((s.t - last_t) / sim_params.control_period))
                                          if last_t is not None else 1)
        last_t = s.t
        t0 = clock()
        e = est.update(s.gyro, s.accel, dt, kin.pitch_from_legs(robot, s.hip_angle))
        t1 = clock()
        c = det.update(e.pitch, e.pitch_rate, e.pitch_acceleration, e.velocity, e.velocity_sigma, s.hip_angle,
                       s.hip_velocity, dt)
        t2 = clock()
        stuck = bool(s.truth.pair_stuck[0]) if plant == "model" else c.rear_toe_stuck
        m = Measurement(s.t, e.pitch, e.pitch_rate, e.pitch_acceleration, s.hip_angle, s.hip_velocity,
                        s.battery_voltage, c.in_contact, stuck, c.compression, e.acceleration, c.toe_speed,
                        c.toe_speed_sigma, e.velocity, e.velocity_sigma, e.at_rest)
        gate.update(s.t, e.pitch, e.pitch_rate, rotate(e.q, (0.0, 0.0, 1.0))[2], dt)
        if not started and s.t >= rest_time and not gate.refusal():
            machine.start(s.t, max_thrusts)
            started = True
        t3 = clock()
        out = machine.step(m)
        t4 = clock()
        mapper.set_torque(out.motor_torque, now.t)
        mapper.set_hip_speeds(s.hip_velocity, now.t)
        mapper.set_battery(s.battery_voltage, now.t)
        duty = mapper.duty(now.t)
        t5 = clock()
        g = s.truth
        th = out.thrust
        log.add(t=s.t, pitch=g.alpha, pitch_rate=g.alpha_dot, est_pitch=e.pitch, est_rate=e.pitch_rate,
                est_acc=e.pitch_acceleration, phase=int(out.phase), thrusts=out.thrust_count,
                torque=out.motor_torque.copy(), duty=duty.copy(), tail_force=g.tail_normal_force,
                tail_contact=g.tail_normal_force > 0.0, tail_force_x=g.tail_tangential_force,
                toe_force=np.stack((g.toe_normal_force, g.toe_tangential_force), axis=1),
                pair_contact=g.pair_contact.copy(),
                pair_stuck=g.pair_stuck.copy(), est_contact=c.in_contact.copy(), est_stuck=stuck,
                evidence=c.evidence, energy=g.body_energy(robot, z_rest), x=g.position[0], z=g.position[2],
                toe_speed=c.toe_speed.copy(), toe_speed_sigma=c.toe_speed_sigma.copy(),
                compression=c.compression.copy(), true_compression=g.pair_compression(),
                true_toe_speed=g.toe_slip_velocity.reshape(3, 2).mean(1),
                hip_speed=s.hip_velocity.copy(), battery=s.battery_voltage,
                velocity=np.asarray(g.velocity, dtype=float).copy(), est_velocity=np.asarray(e.velocity, dtype=float).copy(),
                est_velocity_sigma=e.velocity_sigma,
                lp_ok=(th.ok if th is not None else True),
                predicted_acc=(th.predicted_pitch_acceleration if th is not None else math.nan),
                predicted_tail_force=(th.predicted_tail_normal_force if th is not None else math.nan),
                contact_model=(th.contact_model if th is not None else 0),
                mu_t=out.mu_t, mu_t_estimate=(out.friction.mu_t if out.friction is not None else math.nan),
                mu_t_sigma=(out.friction.sigma if out.friction is not None else math.nan),
                core_time=(t1 - t0, t2 - t1, t4 - t3, t5 - t4))   # [s] CORE_TIMES, this sample
        if started and not finished and machine.done and machine.phase != Phase.IDLE:
            finished = True
            t_end = s.t + settle_after_flip
            if machine.phase == Phase.FLIPPED:
                log.flip_time = s.t - rest_time
        if now.t >= t_end:
            break
        drivers.receive(duty, now.t)
        sim.step(drivers.for_next_step(now.t))   # the duty computed from the previous sample acts now
    log.flipped = machine.phase == Phase.FLIPPED
    log.end_pitch = float(now.truth.alpha)
    log.upright = abs(log.end_pitch) > math.pi - suite.UPRIGHT_TOLERANCE
    # The model plant stops at the tip-over (its landing is not the paper's model): FLIPPED is the flip.
    log.success = log.flipped and (log.upright or plant == "model")
    r = machine.result()
    log.thrusts, log.max_pitch, log.message = r.thrusts, r.max_pitch, r.message
    if out.friction is not None:
        log.mu_t_estimate, log.mu_t_sigma, log.mu_t_samples = out.friction.mu_t, out.friction.sigma, out.friction.samples
        log.friction_samples = list(machine.policy.online.fit.used)
    if not started:
        log.message = f"never started: {gate.refusal()}"
    return log
