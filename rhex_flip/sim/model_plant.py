"""The paper's own model as a plant (Sec. VI-D, Fig. 10): a rigid planar RHex under eq. (3).

Massless rigid legs with point toes (robot.toe_radius is taken as 0 here:
the paper's model has none), one per leg pair, the body a box whose tail
corner slides on the ground with mu_b, Coulomb toes with mu_t, the motors of
eq. (14) at 23.5 V (sim.battery_voltage). Each physics step builds the
contact configuration the paper's model has for the state (dynamics: free
body, sliding toes, stuck rear toe), solves it at the motors' torques and
integrates it; the transitions are the model's own:

- a touching toe lifts off when it would have to pull (F_i < 0), the tail
  corner when F_zc < 0; a leg touches down when its rigid toe reaches the
  ground (massless: no impulse), the tail corner plastically;
- the rear toe sticks when its sliding velocity reaches zero and slides
  again when its stiction leaves the friction cone (|F_y1| > mu_t F_1);
- lying flat, the body's face holds it until the legs lift the nose;
- the front legs' impact while falling is the paper's collision law (16),
  alpha_dot+ = -k_r alpha_dot-, with the tail at rest (the vertical,
  passive front leg is a singular strut in the rigid model).

A leg in flight turns with its rotor inertia (J alpha_leg = tau). The plant
stops integrating once the body has tipped over its tail corner (the landing
is not the paper's model): the sample holds from then on. It offers the
Simulator's interface (reset, step, sample, Sample and GroundTruth), with the
same seeded sensor models, so the same controller cores run against it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.motor import leg_inertia, torque_from_duty
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.spec import ParameterError

from .sensors import HipEncoders, InertialAxis3
from .sim_params import SimParams
from .ground_truth import GroundTruth
from .simulator import N_HIPS, DutyRejections, Pose, Sample

TIP_OVER_MARGIN = 0.3   # [rad] past the tail-corner tip-over the plant stops: the flip is done
MAX_REBUILDS = 6        # configuration changes tried per physics step


@dataclasses.dataclass
class _State:
    y: float = 0.0        # COM (world x) [m]
    z: float = 0.0        # COM height [m]
    a: float = 0.0        # pitch alpha [rad]
    vy: float = 0.0
    vz: float = 0.0
    w: float = 0.0        # alpha_dot
    phi: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))    # pair hip angles
    phid: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    contact: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3, dtype=bool))
    tail_down: bool = True
    stuck: bool = False   # the rear toe sticks
    toe_y: float = 0.0    # [m] the stuck rear toe's position
    forces: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    f_zc: float = 0.0
    done: bool = False


class ModelPlant:
    """The rigid planar model of the paper as a plant; duty in, samples and ground truth out."""

    def __init__(self, robot: RobotParams, sim_params: SimParams, surface: SurfaceParams, seed: int = 0):
        self.sim_params = sim_params
        plant_robot, self.plant_surface = sim_params.plant(robot, surface)
        self.plant_robot = dataclasses.replace(plant_robot, toe_radius=0.0)
        p = self.plant_robot
        self.rotor = p.motors_per_pair * leg_inertia(p)
        self.tip_over = math.pi / 2 - math.atan2(p.h, p.d)
        streams = np.random.SeedSequence(seed).spawn(4)
        rng = [np.random.Generator(np.random.PCG64(s)) for s in streams]
        self._gyro = InertialAxis3(p.gyro_noise_density, p.gyro_bias_sigma, p.gyro_bias_walk, rng[0])
        self._accel = InertialAxis3(p.accel_noise_density, p.accel_bias_sigma, p.accel_bias_walk, rng[1])
        self._battery_rng = rng[2]
        self._encoders = HipEncoders(p.encoder_resolution)
        self.rejections = DutyRejections()
        self.supply_voltage = sim_params.battery_voltage
        self.time = 0.0
        self.s = _State()
        self._sample: Sample | None = None
        self.reset()

    # --- the Simulator's interface ---------------------------------------------------------------
    def reset(self, pose: Pose | None = None, settle: bool = True) -> Sample:
        """Upside down at rest on the tail corner, pitch pose.alpha (default 0), legs touching the ground."""
        pose = pose or Pose()
        p, st = self.plant_robot, _State()
        st.a, st.w = pose.alpha, 0.0
        st.y, st.z = pose.x, kin.com_from_tail(p, pose.alpha)[1]
        if pose.hip_angles is not None:
            st.phi = kin.pair_angles(pose.hip_angles)
        else:
            hip_z = st.z + np.asarray(p.leg_offsets) * math.sin(st.a)
            st.phi = kin.hip_angles(st.a, kin.touch_angle(p, np.clip(hip_z, 0.0, p.l)))
        st.contact = self._touching(st)
        self.s, self.time = st, 0.0
        self._gyro.reset()
        self._accel.reset()
        self._encoders.reset(np.repeat(st.phi, 2))
        self._v_prev = np.zeros(3)
        self._sample = self._build_sample(self.sim_params.control_period, np.zeros(3))
        return self._sample

    def step(self, duty6, dt: float | None = None) -> None:
        """Hold the duty for dt [s] (default one control period), integrating at sim.timestep."""
        sp = self.sim_params
        dt = sp.control_period if dt is None else float(dt)
        n = max(1, int(round(dt / sp.timestep)))
        duty = self._validate(duty6)
        v0 = np.array([self.s.vy, 0.0, self.s.vz])
        for _ in range(n):
            if not self.s.done:
                self._advance(duty, sp.timestep)
            self.time += sp.timestep
        acc = (np.array([self.s.vy, 0.0, self.s.vz]) - v0) / dt
        self._sample = self._build_sample(dt, acc)

    def sample(self) -> Sample:
        return self._sample

    def set_battery_emf(self, emf: float) -> None:
        self.sim_params = self.sim_params.replace(battery_voltage=float(emf))
        self.supply_voltage = float(emf)

    # --- the model ------------------------------------------------------------------------------
    def _validate(self, duty6) -> np.ndarray:
        a = np.asarray(duty6, dtype=float)
        if a.shape != (N_HIPS,):
            self.rejections.wrong_size += 1
            return np.zeros(N_HIPS)
        ok = np.abs(a) <= 1.0
        self.rejections.nonfinite += ~np.isfinite(a)
        self.rejections.out_of_range += np.isfinite(a) & ~ok
        return np.where(ok, a, 0.0)

    def _pair_torque(self, duty, phid) -> np.ndarray:
        motors = torque_from_duty(self.plant_robot, duty, np.repeat(phid, 2), self.supply_voltage)
        return np.asarray(motors).reshape(3, 2).sum(1)

    def _touching(self, st: _State) -> np.ndarray:
        """Legs whose rigid toe is at or below the ground with the hip within reach (eq. 2)."""
        p = self.plant_robot
        gamma = kin.toe_angles(st.a, st.phi)
        reach = kin.legs_reach(p, st.a, st.z)
        return reach & (kin.toe_heights(p, st.a, st.z, gamma) <= 1e-9) & (gamma > 0.0) & (gamma < math.pi)

    def _model(self, st: _State, gamma) -> dyn.FlipModel:
        p, s = self.plant_robot, self.plant_surface
        if st.tail_down:
            kind = dyn.Contact.STUCK_REAR if (st.stuck and st.contact[0]) else dyn.Contact.SLIDING
        else:
            kind = dyn.Contact.FREE
        return dyn.build(p, s, kind, st.a, st.w, gamma, st.contact.copy())

    def _solve(self, st: _State, tau) -> tuple[dyn.FlipModel, np.ndarray] | None:
        """The configuration consistent with the state and tau, and its v; changes st's contact flags."""
        gamma = kin.toe_angles(st.a, st.phi)
        for _ in range(MAX_REBUILDS):
            try:
                model = self._model(st, gamma)
            except ParameterError:
                model = None
            if model is None or not model.ok:
                if st.stuck:
                    st.stuck = False
                elif st.contact.any():
                    st.contact[np.flatnonzero(st.contact)[-1]] = False
                elif st.tail_down:
                    st.tail_down = False
                else:
                    return None
                continue
            v = dict(zip(model.v.names, model.v(np.where(st.contact, tau, 0.0))))
            pulling = [i for i in range(3) if st.contact[i] and v[f"F_{i + 1}"] < 0.0]
            if pulling:
                st.contact[pulling] = False
                if 0 in pulling:
                    st.stuck = False
                continue
            if model.tail_contact and v["F_zc"] < 0.0:
                st.tail_down, st.stuck = False, False
                continue
            if model.contact is dyn.Contact.STUCK_REAR and abs(v["F_y1"]) > self.plant_surface.mu_t * v["F_1"]:
                st.stuck = False
                continue
            return model, np.array([v[n] for n in model.v.names])
        return None

    def _advance(self, duty, h: float) -> None:
        p, st = self.plant_robot, self.s
        tau = self._pair_torque(duty, st.phid)
        solved = self._solve(st, tau)
        free_legs = ~st.contact
        st.phid = np.where(free_legs, st.phid + h * np.where(free_legs, tau, 0.0) / self.rotor, st.phid)
        if solved is None:                     # no configuration: ballistic body
            alpha_dd, y_dd, z_dd = 0.0, 0.0, -GRAVITY
            st.forces[:], st.f_zc = 0.0, 0.0
        else:
            model, v = solved
            names = model.v.names
            alpha_dd = v[names.index("alpha_dd")]
            y_dd, z_dd = model.body_acc(np.where(st.contact, tau, 0.0))
            st.forces = np.where(st.contact, v[:3], 0.0)
            st.f_zc = v[names.index("F_zc")] if model.tail_contact else 0.0
        if st.tail_down and st.a <= 0.0 and st.w <= 0.0 and alpha_dd <= 0.0:
            # Lying flat: the whole face, not the tail corner alone, is on the ground. It holds the body
            # until the legs lift the nose (the paper's model starts the thrust from there, Pose II).
            alpha_dd, y_dd, st.w, st.vy = 0.0, 0.0, 0.0, 0.0
        a0, y0 = st.a, st.y
        st.w += alpha_dd * h
        st.a += st.w * h
        if st.tail_down and st.a < 0.0:        # the body's face on the ground holds the nose up
            st.a, st.w = 0.0, max(st.w, 0.0)
        if st.tail_down and st.stuck and st.contact[0]:
            self._place_on_stuck_rear(h, y0)
        elif st.tail_down:
            st.vy += y_dd * h
            st.y += st.vy * h
            e_y, e_z = kin.com_from_tail(p, st.a)
            st.z, st.vz = e_z, st.w * e_y
        else:
            st.vy += y_dd * h
            st.vz += z_dd * h
            st.y += st.vy * h
            st.z += st.vz * h
        self._legs(h, a0)
        self._transitions()
        if st.a > self.tip_over + TIP_OVER_MARGIN:
            st.done = True

    def _place_on_stuck_rear(self, h: float, y0: float) -> None:
        """One DOF: the rear leg is a link from its fixed toe to the hip, the tail corner on the ground."""
        p, st = self.plant_robot, self.s
        e_y, e_z = kin.com_from_tail(p, st.a)
        hip_z = e_z + p.leg_offsets[0] * math.sin(st.a)
        s = min(max(hip_z / p.l, -1.0), 1.0)
        g_old = float(kin.toe_angles(st.a, st.phi[:1])[0])
        g = math.asin(s) if g_old <= math.pi / 2 else math.pi - math.asin(s)
        hip_y = st.toe_y - p.l * math.cos(g)
        st.y = hip_y - p.leg_offsets[0] * math.cos(st.a)
        st.vy, st.z, st.vz = (st.y - y0) / h, e_z, st.w * e_y

    def _legs(self, h: float, a0: float) -> None:
        """Touching legs follow the ground (sin g = hip height / l, on their branch); the others turn freely."""
        p, st = self.plant_robot, self.s
        hip_z = st.z + np.asarray(p.leg_offsets) * math.sin(st.a)
        g_old = kin.toe_angles(a0, st.phi)
        st.contact &= (hip_z > 0.0) & (hip_z < p.l)     # a hip out of a leg's reach lifts it off (eq. 2)
        if not st.contact[0]:
            st.stuck = False
        for i in np.flatnonzero(st.contact):
            s = hip_z[i] / p.l
            g = math.asin(s) if g_old[i] <= math.pi / 2 else math.pi - math.asin(s)
            phi = float(kin.hip_angles(st.a, g))
            st.phid[i] = float(kin.wrap(phi - st.phi[i])) / h
            st.phi[i] = phi
        free = ~st.contact
        st.phi = np.where(free, kin.wrap(st.phi + st.phid * h), st.phi)

    def _transitions(self) -> None:
        p, st = self.plant_robot, self.s
        gamma = kin.toe_angles(st.a, st.phi)
        # the rear toe sticks when its sliding velocity reaches zero
        if st.tail_down and st.contact[0] and not st.stuck:
            gd = -st.w - st.phid
            y_t_dot = st.vy + st.w * kin.com_from_tail(p, st.a)[1]
            if kin.toe_velocities(p, st.a, st.w, gamma, gd, y_t_dot)[0] <= 0.0:
                st.stuck = True
                st.toe_y = float(kin.toe_positions(p, st.a, st.y, st.z, gamma)[0, 0])
        # the tail corner lands (plastic: its vertical velocity vanishes)
        if not st.tail_down and kin.tail_corner(p, st.a, st.y, st.z)[1] <= 0.0 and 0.0 <= st.a <= self.tip_over:
            e_y, e_z = kin.com_from_tail(p, st.a)
            st.tail_down, st.z, st.vz = True, e_z, st.w * e_y
        # legs touch down; the front legs' impact while falling is the collision law (16)
        landing = self._touching(st) & ~st.contact
        if landing[2] and st.w < 0.0 and st.tail_down:
            st.w = -self.plant_surface.k_r * st.w
            e_y, e_z = kin.com_from_tail(p, st.a)
            st.vy, st.vz = -st.w * e_z, st.w * e_y      # the tail corner at rest after the impact
            landing[2] = False
        st.contact |= landing

    # --- sensors and ground truth ----------------------------------------------------------------
    def _rotation(self) -> np.ndarray:
        """base_link -> world, upside down (rolled pi about x) and pitched alpha about base_link y."""
        c, s = math.cos(self.s.a), math.sin(self.s.a)
        return np.array([[c, 0.0, s], [0.0, -1.0, 0.0], [s, 0.0, -c]])

    def _build_sample(self, dt: float, acc_world) -> Sample:
        p, st = self.plant_robot, self.s
        rot = self._rotation()
        gyro = self._gyro.measure(np.array([0.0, st.w, 0.0]), dt)
        specific = rot.T @ (np.asarray(acc_world) + np.array([0.0, 0.0, GRAVITY]))
        accel = np.clip(self._accel.measure(specific, dt), -p.accel_range, p.accel_range)
        angle, velocity = self._encoders.measure(np.repeat(st.phi, 2), dt)
        v_meas = self.supply_voltage + p.battery_noise * self._battery_rng.standard_normal()
        return Sample(t=self.time, gyro=gyro, accel=accel, hip_angle=angle, hip_velocity=velocity,
                      hip_torque=np.zeros(N_HIPS), battery_voltage=float(v_meas), truth=self._truth(rot))

    def _truth(self, rot) -> GroundTruth:
        p, st = self.plant_robot, self.s
        gamma = kin.toe_angles(st.a, st.phi)
        y_t_dot = st.vy + st.w * kin.com_from_tail(p, st.a)[1]
        toe_v = np.where(st.contact, kin.toe_velocities(p, st.a, st.w, gamma, -st.w - st.phid, y_t_dot), 0.0)
        stuck_pairs = st.contact & np.array([st.stuck, False, False])
        toe_v = np.where(stuck_pairs, 0.0, toe_v)
        q = np.array([0.0, math.cos(st.a / 2), 0.0, math.sin(st.a / 2)])  # (0, 1, 0, 0) * (cos a/2, 0, sin a/2, 0)
        two = np.repeat
        return GroundTruth(
            alpha=st.a, alpha_dot=st.w, position=np.array([st.y, 0.0, st.z]), velocity=np.array([st.vy, 0.0, st.vz]),
            orientation=q, angular_velocity=np.array([0.0, st.w, 0.0]),
            hip_angle=kin.wrap(two(st.phi, 2)), hip_velocity=two(st.phid, 2),
            leg_compression=np.zeros(N_HIPS), tail_normal_force=float(st.f_zc),
            toe_normal_force=two(st.forces / 2.0, 2), toe_slip_speed=two(np.abs(toe_v), 2),
            toe_slip_velocity=two(toe_v, 2), toe_contact=two(st.contact, 2), toe_stuck=two(stuck_pairs, 2),
            pair_contact=st.contact.copy(), pair_stuck=stuck_pairs, supply_voltage=float(self.supply_voltage))
