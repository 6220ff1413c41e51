"""The simulated RHex 1.5 on MuJoCo: duty in, sensor samples and ground truth out.

Usage (what a ROS node wraps)::

    sim = Simulator(load_robot(), load_sim_params(), load_surface("linoleum"), seed=1)
    sim.reset()                       # at rest upside down, legs in the start pose
    while ...:
        sim.step(duty6)               # hold duty (6,) for one control period (2 ms)
        s = sim.sample()              # Sample at the new time: sensors + ground truth

Per motor the amplifier and motor of Fig. 6 are rhex_flip.model.motor's
torque_from_duty, applied by a MuJoCo actuator every physics step from the
actual hip speed (physical.motor_coefficients). Signs, frames and hip order:
docs/CONVENTIONS.md. No ROS here.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import ParameterError, RobotParams, SurfaceParams

from . import physical
from .ground_truth import GroundTruth
from .mjcf import build_mjcf
from .sensors import HipEncoders, InertialAxis3
from .sim_params import SimParams

N_HIPS = 6
_MOTOR_BITS = 1 << np.arange(N_HIPS)  # motor k is in actuator group k (mjOption.disableactuator bit k)
_ALL_OFF = int(_MOTOR_BITS.sum())
_Z_X = [5, 3]   # cfrc_ext columns of the world z and x force


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, |angle| < pi) of the rotation matrix r."""
    skew = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s, c = float(np.linalg.norm(skew)), 0.5 * (float(np.trace(r)) - 1.0)
    angle = math.atan2(s, c)
    return skew * (angle / s) if s > 1e-12 else skew


@dataclass(frozen=True)
class Pose:
    """Initial state for reset(). Angles [rad], positions [m], rates [rad/s, m/s].

    hip_angles: phi (6,) per CONVENTIONS; None = the start pose
    (physical.default_hip_angles: toes ahead of the hips, just touching).
    alpha: the paper's pitch, the robot upside down (rolled pi about x).
    z: height of base_link's origin (the COM); None = lowered until the lowest
    point of body or toes is on the ground.
    """

    hip_angles: Sequence[float] | None = None
    alpha: float = 0.0
    x: float = 0.0
    z: float | None = None
    alpha_dot: float = 0.0
    x_dot: float = 0.0
    z_dot: float = 0.0


@dataclass(frozen=True)
class Sample:
    """One sensor sample (what the robot measures) and the ground truth at time t [s].

    gyro [rad/s], accel [m/s^2]: 3-axis, base_link frame, REP-145 raw (accel
    is specific force: +9.81 along base_link z when upright at rest, -9.81
    upside down); hip_angle [rad] wrapped to (-pi, pi] and hip_velocity
    [rad/s] from the encoders; hip_torque: torque each motor delivers to its
    leg [N m]; battery_voltage: measured v_s [V].
    """

    t: float
    gyro: np.ndarray
    accel: np.ndarray
    hip_angle: np.ndarray
    hip_velocity: np.ndarray
    hip_torque: np.ndarray
    battery_voltage: float
    truth: GroundTruth


@dataclass
class DutyRejections:
    """Counts of rejected duty commands since construction (never integrated).

    nonfinite[k], out_of_range[k]: commands whose motor-k entry was NaN/Inf or
    |d| > 1 (that motor gave zero torque for that step); wrong_size: commands
    that were not a 6-vector of numbers (all motors gave zero torque).
    """

    nonfinite: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(N_HIPS, dtype=int))
    out_of_range: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(N_HIPS, dtype=int))
    wrong_size: int = 0

    @property
    def total(self) -> int:
        """Rejected motor commands in all (a wrong-size command counts six)."""
        return int(self.nonfinite.sum() + self.out_of_range.sum()) + N_HIPS * self.wrong_size


class Simulator:
    """RHex 1.5 on MuJoCo, planar or 3D (sim.dimension).

    robot, surface: the controller's constants; sim: sim.yaml settings, whose
    ``override`` section may change the simulated plant's constants
    (``plant_robot``/``plant_surface`` hold what is simulated). seed seeds every
    random stream (sensor noise, torque error).
    """

    def __init__(self, robot: RobotParams, sim_params: SimParams, surface: SurfaceParams, seed: int = 0):
        self.sim_params = sim_params
        self.plant_robot, self.plant_surface = sim_params.plant(robot, surface)
        p = self.plant_robot
        if p.toe_radius <= 0.0:
            raise ParameterError("parameter 'robot.toe_radius' = 0: the simulated toe is a sphere, give it a radius")
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(p, self.plant_surface, sim_params))
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
        self._hip_q = np.array([m.jnt_qposadr[jid(f"hip_{n}")] for n in physical.HIP_NAMES])
        self._hip_v = np.array([m.jnt_dofadr[jid(f"hip_{n}")] for n in physical.HIP_NAMES])
        self._leg_q = np.array([m.jnt_qposadr[jid(f"leg_{n}")] for n in physical.HIP_NAMES])
        self._base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base_link")
        self._body_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "body")
        self._toe_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"toe_{n}")
                                    for n in physical.HIP_NAMES])
        # base_link, then the six toe bodies: whose ground contact forces are reported
        self._contact_bodies = np.concatenate(([self._base], m.geom_bodyid[self._toe_geoms]))
        self._contact_impulse = np.zeros((1 + N_HIPS, 2))   # per contact body: period-mean (z, x) world force
        self._gyro_adr = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "gyro")]
        self._accel_adr = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "accel")]
        self._imu_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "imu")
        self._imu_motion: tuple | None = None  # (world velocity, rotation) of the IMU site at the last sample
        self._imu_rotation: np.ndarray | None = None  # the IMU site's rotation at the last gyro sample
        # sensordata indices of the toes' (v_x, v_y, w_x, w_y), (6, 4)
        adr = {q: np.array([m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"toe_{q}_{n}")]
                            for n in physical.HIP_NAMES]) for q in ("v", "w")}
        self._toe_vel_idx = np.stack((adr["v"], adr["v"] + 1, adr["w"], adr["w"] + 1), axis=1)
        self._bias0 = m.actuator_biasprm[:, 2].copy()

        streams = np.random.SeedSequence(seed).spawn(4)
        rng = [np.random.Generator(np.random.PCG64(s)) for s in streams]
        sp = sim_params
        self._gyro = InertialAxis3(p.gyro_noise_density, p.gyro_bias_sigma, p.gyro_bias_walk, rng[0])
        self._accel = InertialAxis3(p.accel_noise_density, p.accel_bias_sigma, p.accel_bias_walk, rng[1])
        self._battery_rng = rng[2]
        self._torque_rng = rng[3]
        self._encoders = HipEncoders(p.encoder_resolution)
        self.rejections = DutyRejections()
        self.torque_error = np.zeros(N_HIPS)
        self.supply_voltage = sp.battery_voltage
        self._sample: Sample | None = None
        self._sensed: tuple | None = None
        self.reset()

    # --- public API ---------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the end of reset() [s]."""
        return float(self.data.time)

    def reset(self, pose: Pose | None = None, settle: bool = True) -> Sample:
        """Place the robot (default: upside down at rest in the start pose) and return its first Sample.

        With settle, the robot is first left to come to rest passively (zero
        duty, i.e. motors short-circuited through the amplifier) for up to
        sim.settle_time, until all joint speeds are below sim.settle_speed.
        The clock then restarts at t = 0, a new torque error and new sensor
        biases are drawn.
        """
        pose = pose or Pose()
        m, d, p, sp = self.model, self.data, self.plant_robot, self.sim_params
        mujoco.mj_resetData(m, d)
        hips = physical.default_hip_angles(p) if pose.hip_angles is None else pose.hip_angles
        hips = np.asarray(hips, dtype=float)
        if hips.shape != (N_HIPS,) or not np.all(np.isfinite(hips)):
            raise ValueError(f"Pose.hip_angles must be 6 finite angles, got {pose.hip_angles!r}")
        d.qpos[self._hip_q] = hips
        self._set_root(pose.x, 0.0, pose.alpha, pose.x_dot, pose.z_dot, pose.alpha_dot)
        mujoco.mj_kinematics(m, d)
        z = -self._lowest_point() if pose.z is None else pose.z
        self._set_root(pose.x, z, pose.alpha, pose.x_dot, pose.z_dot, pose.alpha_dot)

        err = sp.torque_error_rms * self._torque_rng.standard_normal(N_HIPS)
        self.torque_error = err
        m.actuator_biasprm[:, 2] = self._bias0 * (1.0 + err)
        self._set_supply(sp.battery_voltage)
        m.opt.disableactuator = 0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        if settle:
            self._settle()
        d.time = 0.0
        self._gyro.reset()
        self._accel.reset()
        self._encoders.reset(d.qpos[self._hip_q])
        self._contact_impulse[:] = d.cfrc_ext[self._contact_bodies][:, _Z_X]
        self._imu_motion = None
        self._imu_rotation = None
        self._sense(sp.control_period)
        return self.sample()

    def step(self, duty6, dt: float | None = None) -> None:
        """Hold the duty command for dt [s] (default sim.control_period), then sample the sensors.

        duty6: 6 duty factors in [-1, 1], CONVENTIONS hip order. A motor whose
        entry is NaN/Inf or |d| > 1, or every motor if duty6 is not 6 numbers,
        is switched off (zero torque) for this step and counted in
        self.rejections; a bad entry is never integrated. dt must be a whole
        number of physics steps.
        """
        sp = self.sim_params
        if dt is None:
            dt, n = sp.control_period, sp.substeps
        else:
            dt = float(dt)
            n = int(round(dt / sp.timestep))
            if n < 1 or not math.isclose(n * sp.timestep, dt, rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(f"dt = {dt} is not a positive multiple of sim.timestep = {sp.timestep}")
        duty, off = self._validate(duty6)
        m, d = self.model, self.data
        m.opt.disableactuator = off
        d.ctrl[:] = duty
        if sp.battery_resistance > 0.0:
            self._set_supply(physical.supply_voltage(self.plant_robot, sp.battery_voltage, sp.battery_resistance,
                                                     duty, d.qvel[self._hip_v]))
        self._advance(n)
        self._sense(dt)

    def sample(self) -> Sample:
        """The Sample taken at the end of the last step() (or reset())."""
        if self._sample is None:
            self._sample = self._build_sample()
        return self._sample

    # --- internals ------------------------------------------------------------
    def _validate(self, duty6) -> tuple[np.ndarray, int]:
        """(duty to apply, disableactuator bits of the rejected motors); counts rejections."""
        try:
            a = np.asarray(duty6, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (N_HIPS,):
            self.rejections.wrong_size += 1
            return np.zeros(N_HIPS), _ALL_OFF
        ok = np.abs(a) <= 1.0  # False for NaN, +-Inf and |d| > 1
        if ok.all():
            return a, 0
        finite = np.isfinite(a)
        self.rejections.nonfinite += ~finite
        self.rejections.out_of_range += finite & ~ok
        return np.where(ok, a, 0.0), int(np.dot(~ok, _MOTOR_BITS))

    def _advance(self, n: int) -> None:
        """n physics steps, accumulating the contact forces (impulse averages for the ground truth).

        The ground is the plane z = 0, so the normal force on a body is the z
        component of MuJoCo's contact force on it (cfrc_ext, world frame), the
        tangential one (in the sagittal plane) its x component. They are
        averaged over the period because MuJoCo's sliding contacts chatter at
        the physics-step scale (its convex friction model lifts a sliding
        contact by ~ mu * slip per step): the instantaneous force is spiky,
        its impulse per period is the physical one.
        """
        m, d, acc = self.model, self.data, self._contact_impulse
        acc[:] = 0.0
        for _ in range(n):
            mujoco.mj_step(m, d)
            acc += d.cfrc_ext[self._contact_bodies][:, _Z_X]
        acc /= n

    def set_battery_emf(self, emf: float) -> None:
        """Change the pack's EMF [V] from now on (a battery sag); the supply follows at once.

        With battery_resistance > 0 the supply is recomputed from the EMF every step anyway.
        """
        self.sim_params = self.sim_params.replace(battery_voltage=float(emf))
        self._set_supply(float(emf))

    def _set_supply(self, v_s: float) -> None:
        gain, _ = physical.motor_coefficients(self.plant_robot, v_s)
        self.model.actuator_gainprm[:, 0] = gain * (1.0 + self.torque_error)
        self.supply_voltage = v_s

    def _set_root(self, x, z, alpha, x_dot, z_dot, alpha_dot) -> None:
        d = self.data
        if self.sim_params.dimension == "planar":
            # slide x, slide z (world up), hinge about base_link y (= alpha upside down)
            d.qpos[0:3] = (x, z - self.plant_robot.h, alpha)
            d.qvel[0:3] = (x_dot, z_dot, alpha_dot)
        else:
            quat = np.zeros(4)
            mujoco.mju_mulQuat(quat, np.array([0.0, 1.0, 0.0, 0.0]),
                               np.array([math.cos(alpha / 2), 0.0, math.sin(alpha / 2), 0.0]))
            d.qpos[0:7] = (x, 0.0, z, *quat)
            d.qvel[0:6] = (x_dot, 0.0, z_dot, 0.0, alpha_dot, 0.0)  # linear: world; angular: base_link

    def _lowest_point(self) -> float:
        d, p = self.data, self.plant_robot
        corners = np.array([[sx * p.d, sy * p.width / 2, sz * p.h]
                            for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        g = self._body_geom
        z_body = (d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T)[:, 2].min()
        z_toes = (d.geom_xpos[self._toe_geoms, 2] - self.plant_robot.toe_radius).min()
        return float(min(z_body, z_toes))

    def _settle(self) -> None:
        m, d, sp = self.model, self.data, self.sim_params
        n = max(1, int(round(0.05 / sp.timestep)))  # check every 50 ms
        for _ in range(int(math.ceil(sp.settle_time / (n * sp.timestep)))):
            mujoco.mj_step(m, d, nstep=n)
            if np.abs(d.qvel).max() < sp.settle_speed:
                break
        mujoco.mj_forward(m, d)

    def _specific_force(self, dt: float) -> np.ndarray:
        """The accelerometer's true reading: specific force at the IMU site in base_link, averaged over
        the sample period (the range limit, robot.accel_range, applies to the noisy reading).

        A MEMS accelerometer's anti-alias (or sigma-delta decimation) filter
        averages its input over the output period; the instantaneous contact
        force of the 0.5 ms physics step chatters, so a point sample aliases.
        The average is exact from the site's velocity change over the period:
        mean(a) = (v1 - v0) / dt, expressed in the mean of the two attitudes.
        On the first sample after reset() the instantaneous reading stands in.
        """
        m, d = self.model, self.data
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._imu_site, vel, 0)
        rot = d.site_xmat[self._imu_site].reshape(3, 3).copy()
        v1 = vel[3:].copy()
        if self._imu_motion is None:
            f = d.sensordata[self._accel_adr:self._accel_adr + 3].copy()
        else:
            v0, rot0 = self._imu_motion
            a = (v1 - v0) / dt - m.opt.gravity
            f = 0.5 * (rot0 + rot).T @ a
        self._imu_motion = (v1, rot)
        return f

    def _body_rate(self, dt: float) -> np.ndarray:
        """The gyro's true reading: the IMU site's angular velocity in base_link, averaged over the sample
        period like the accelerometer's (the same MEMS IMU, the same anti-alias filter).

        The average is exact for a rotation about a fixed body axis: the rotation vector of R0^T R1 over
        dt. On the first sample after reset() the instantaneous reading stands in.
        """
        m, d = self.model, self.data
        rot = d.site_xmat[self._imu_site].reshape(3, 3).copy()
        if self._imu_rotation is None:
            w = d.sensordata[self._gyro_adr:self._gyro_adr + 3].copy()
        else:
            w = rotation_vector(self._imu_rotation.T @ rot) / dt
        self._imu_rotation = rot
        return w

    def _sense(self, dt: float) -> None:
        """Sample the sensors at the current state (noise streams advance once per call)."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        gyro = self._gyro.measure(self._body_rate(dt), dt)
        lim = self.plant_robot.accel_range
        accel = np.clip(self._accel.measure(self._specific_force(dt), dt), -lim, lim)
        angle, velocity = self._encoders.measure(d.qpos[self._hip_q], dt)
        v_meas = self.supply_voltage + self.plant_robot.battery_noise * self._battery_rng.standard_normal()
        self._sensed = (float(d.time), gyro, accel, angle, velocity, d.qfrc_actuator[self._hip_v].copy(), v_meas)
        self._sample = None

    def _build_sample(self) -> Sample:
        t, gyro, accel, angle, velocity, torque, v_meas = self._sensed
        return Sample(t=t, gyro=gyro, accel=accel, hip_angle=angle, hip_velocity=velocity,
                      hip_torque=torque, battery_voltage=float(v_meas), truth=self._ground_truth())

    def _toe_slip(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) velocity (6,), (6,) of each toe sphere's lowest point, on the ground plane z = 0.

        From the sphere centre's world velocity v and the leg's angular
        velocity w: the material point at -r z has velocity v + w x (-r z),
        whose x-y part is (v_x - r w_y, v_y + r w_x).
        """
        vw = self.data.sensordata[self._toe_vel_idx]
        r = self.plant_robot.toe_radius
        return vw[:, 0] - r * vw[:, 3], vw[:, 1] + r * vw[:, 2]

    def _ground_truth(self) -> GroundTruth:
        d, sp, b = self.data, self.sim_params, self._base
        rot = d.xmat[b].reshape(3, 3)
        cvel = d.cvel[b]
        base_pos = d.xpos[b].copy()
        wx, wy, wz, vx, vy, vz = cvel.tolist()
        rx, ry, rz = (base_pos - d.subtree_com[b]).tolist()
        v_base = np.array((vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx))
        nx, ny, nz = rot[:, 0].tolist()  # nose direction n = base_link x in the world
        ndx = wy * nz - wz * ny  # (omega x n)_x
        ndz = wx * ny - wy * nx  # (omega x n)_z
        alpha_dot = (nx * ndz - nz * ndx) / (nx * nx + nz * nz)

        toe_fn = self._contact_impulse[1:, 0].copy()
        contact = toe_fn > 0.0
        slip_x, slip_y = self._toe_slip()
        slip_x[~contact] = 0.0
        slip_y[~contact] = 0.0
        slip = np.hypot(slip_x, slip_y)
        stuck = contact & (slip < sp.stuck_speed)
        c2, s2 = contact.reshape(3, 2), stuck.reshape(3, 2)
        pair_contact = c2[:, 0] | c2[:, 1]
        pair_stuck = pair_contact & (s2[:, 0] | ~c2[:, 0]) & (s2[:, 1] | ~c2[:, 1])
        return GroundTruth(
            alpha=math.atan2(nz, nx), alpha_dot=alpha_dot,
            position=base_pos, velocity=v_base,
            orientation=d.xquat[b].copy(), angular_velocity=cvel[:3] @ rot,
            hip_angle=kin.wrap(d.qpos[self._hip_q]), hip_velocity=d.qvel[self._hip_v],
            leg_compression=d.qpos[self._leg_q],
            tail_normal_force=float(self._contact_impulse[0, 0]), toe_normal_force=toe_fn,
            toe_slip_speed=slip, toe_slip_velocity=slip_x,
            toe_contact=contact, toe_stuck=stuck, pair_contact=pair_contact, pair_stuck=pair_stuck,
            supply_voltage=float(self.supply_voltage), toe_tangential_force=self._contact_impulse[1:, 1].copy(),
            tail_tangential_force=float(self._contact_impulse[0, 1]))
