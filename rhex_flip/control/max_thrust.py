"""The model-based maximal-thrust policy (paper Sec. IV): each cycle, build the
planar contact model the stiction detector selects and solve the LP of
Definition 2 for the pair torques that maximise pitch acceleration within T(q).

A thrust the machine begins tail_free (its retry, once pumping stalls) spends
that constraint: the rigid model's T(q) alone, and once the rear legs push
alone, the rear pair at its motor limit (14).

T(q) keeps the tail down twice (eq. 15, F_zc >= tail_force_margin): in the
paper's rigid model, whose toe forces follow the torques at once, and in the
spring-loaded model (dynamics.spring_loaded), whose touching legs push with
what their measured compression and its rate load the springs and dampers
with. The rigid model says where the springs settle; the spring-loaded one
what they push with now, e.g. when the front legs leave the ground and the
rear legs, still compressed by Thrust I, would lift the tail on their own
(docs/CONVENTIONS.md, "Spring-loaded legs"). That row gives way by
spring_sigmas of its own error, the measured error of the legs' force
(FrictionConfig.spring_sigma) carried to F_zc: a torque is cut only for a
lift the model can tell from its error.

The sliding directions are the paper's operating-region assumptions (front
four toes backward, rear toes and body forward; Sec. III-G, V-D): RHex
measures no body velocity well enough to know them otherwise. A model that is
singular or inconsistent, or an empty T(q), is reported (ok=False) and the
state machine holds safely.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model import thrust_lp as lp
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.spec import ParameterError, param, validate

from .flip_machine import Measurement, Phase, ThrustCommand
from .flip_types import compression_rate
from .friction_estimate import FrictionConfig, FrictionEstimate, OnlineFriction

SPRING_SIGMA = FrictionConfig().spring_sigma   # [N] a pair's spring and damper force against the simulator's

# HipTorque.MODEL_* and ACTIVE_* values (rhex_flip_msgs/msg/HipTorque.msg).
MODEL_CODE = {dyn.Contact.FREE: 1, dyn.Contact.SLIDING: 2, dyn.Contact.STUCK_REAR: 3}
ACTIVE_BIT = {"tau_1>=min": 1, "tau_2>=min": 2, "tau_3>=min": 4, "tau_1<=max": 8, "tau_2<=max": 16,
              "tau_3<=max": 32, "F_zc>=0": 64, "F_1>=0": 128, "F_2>=0": 256, "F_3>=0": 512,
              "F_zc,spring>=0": 1024}


def contact_model(m: Measurement, active: np.ndarray) -> dyn.Contact:
    """The planar model the contact state selects: the rear toe stuck (and touching), or all sliding."""
    return dyn.Contact.STUCK_REAR if (m.rear_toe_stuck and active[0]) else dyn.Contact.SLIDING


@dataclass(frozen=True)
class MaxThrustConfig:
    """The thrust policy's settings (thrust_optimizer's parameters)."""

    method: str = param("geometric", "LP solver", choices=lp.METHODS, name="lp_method")
    tail_force_margin: float = param(
        0.0, "the LP keeps the tail normal force above this in the rigid and in the spring-loaded model "
        "(0: the paper's F_zc >= 0); too high and no thrust can flip", "N", 0.0, 80.0)
    spring_aware: bool = param(
        True, "keep the tail down also with the legs' measured spring forces (false: the paper's rigid model "
        "alone, whose tail constraint the compliant legs defeat)")
    spring_sigmas: float = param(
        3.0, "the spring-loaded tail row gives way by this many sigma of its error, from each touching pair's "
        "measured spring-force error (FrictionConfig.spring_sigma): within it the model cannot tell a lifting "
        "tail from a loaded one (0: the row taken as exact)", "", 0.0, 10.0)
    estimate_friction: bool = param(
        False, "fit the toe friction mu_t online during Thrust I (control/friction_estimate.py) and use it in "
        "the LP, instead of the surface file's, once the fit is confident")
    friction_mass_sigma: float = param(
        FrictionConfig().mass_sigma, "relative 1-sigma of config/robot.yaml's mass, which the friction fit's "
        "sigma accounts for (default: the unknown-plant sweep's +-10 % as uniform)", "-", 0.0, 1.0)
    friction_resistance_sigma: float = param(
        FrictionConfig().resistance_sigma, "relative 1-sigma of the motors' armature resistance r_a (winding "
        "temperature), which the friction fit's sigma accounts for (default: the sweep's +-20 % as uniform)",
        "-", 0.0, 1.0)
    friction_stiffness_sigma: float = param(
        FrictionConfig().stiffness_sigma, "relative 1-sigma of the legs' radial stiffness, which the friction "
        "fit's sigma accounts for (default: the sweep's +-30 % as uniform)", "-", 0.0, 1.0)

    def __post_init__(self):
        validate(self)


class MaxThrust:
    """ThrustPolicy: tau* = argmax alpha_dd over T(q), by lp.solve(config.method)."""

    tail_constrained = True

    def __init__(self, robot: RobotParams, surface: SurfaceParams, config: MaxThrustConfig = MaxThrustConfig()):
        self.robot, self.surface, self.cfg = robot, surface, config
        self.file_surface = surface
        known = FrictionConfig(mass_sigma=config.friction_mass_sigma, resistance_sigma=config.friction_resistance_sigma,
                               stiffness_sigma=config.friction_stiffness_sigma)
        self.online = OnlineFriction(robot, surface, known) if config.estimate_friction else None
        self.tail_free = False
        self.before: Measurement | None = None   # the last cycle's measurement (the compression's rate)

    def begin(self, m: Measurement, phase: Phase, tail_free: bool = False) -> None:
        self.tail_free = tail_free

    def commanded(self, m: Measurement, phase: Phase, motor_torque: np.ndarray) -> None:
        """Feed the online friction fit; once it is confident the LP takes its mu_t."""
        self.before = m
        if self.online is None:
            return
        self.online.record(m, phase, motor_torque)
        estimate = self.online.estimate()
        if estimate.confident:
            self.surface = replace(self.file_surface, mu_t=float(estimate.mu_t))

    def friction(self) -> tuple[float, FrictionEstimate | None]:
        return self.surface.mu_t, (self.online.estimate() if self.online is not None else None)

    def thrust(self, m: Measurement, active: np.ndarray, phase: Phase) -> ThrustCommand:
        active = np.asarray(active, dtype=bool)
        contact = contact_model(m, active)
        try:
            if self.tail_free and active[0] and not active[1:].any():
                # The rear legs alone, the tail free to rise: as much nose-up torque as the motors give (14).
                lo, _ = lp.torque_box(self.robot, self.surface, m.pair_speed(), m.battery_voltage)
                return ThrustCommand(np.array([lo[0], 0.0, 0.0]), ok=True, status="tail_free",
                                     contact_model=MODEL_CODE[contact])
            problem = self.problem(m, active, contact)
            if isinstance(problem, str):
                return ThrustCommand(np.zeros(3), ok=False, status=problem, contact_model=MODEL_CODE[contact])
            res = lp.solve(problem, self.cfg.method)
        except ParameterError as exc:
            return ThrustCommand(np.zeros(3), ok=False, status=f"bad input: {exc}", contact_model=MODEL_CODE[contact])
        if not res.ok:
            return ThrustCommand(np.zeros(3), ok=False, status=res.status.value, contact_model=MODEL_CODE[contact],
                                 solve_time=res.solve_time)
        bits = sum(ACTIVE_BIT.get(name, 0) for name in res.active)
        return ThrustCommand(np.asarray(res.tau, dtype=float), ok=True, status=res.status.value,
                             contact_model=MODEL_CODE[contact], predicted_pitch_acceleration=float(res.alpha_dd),
                             predicted_tail_normal_force=float(res.forces.get("F_zc", np.nan)),
                             active_constraints=bits, solve_time=res.solve_time)

    def problem(self, m: Measurement, active: np.ndarray, contact: dyn.Contact) -> lp.ThrustProblem | str:
        """The LP of Definition 2 for this measurement: T(q) and the objective; or why the model refuses."""
        gamma = kin.toe_angles(m.pitch, m.pair_angle())
        model = dyn.build(self.robot, self.surface, contact, m.pitch, m.pitch_rate, gamma, active)
        if not model.ok:
            return model.status.value
        lo, hi = lp.torque_box(self.robot, self.surface, m.pair_speed(), m.battery_voltage)
        return self._tail_constraints(lp.thrust_problem(model, lo, hi), m, gamma, active, contact)

    def _tail_constraints(self, problem: lp.ThrustProblem, m: Measurement, gamma, active, contact) -> lp.ThrustProblem:
        """F_zc >= margin in the rigid model and, with the tail down, in the spring-loaded one, the latter less
        spring_sigmas times its 1-sigma: SPRING_SIGMA per touching pair through dF_zc/dC_i."""
        if "F_zc>=0" not in problem.names:
            return problem
        g0 = problem.g0.copy()
        g0[problem.names.index("F_zc>=0")] -= self.cfg.tail_force_margin
        if not self.cfg.spring_aware or self.tail_free or m.compression is None:
            return replace(problem, g0=g0)
        touching = np.asarray(m.in_contact, dtype=bool) | active
        legs = dyn.spring_legs(self.robot, self.surface, m.pitch, m.pitch_rate, gamma, touching,
                               np.nan_to_num(m.compression), contact is dyn.Contact.STUCK_REAR)
        offset, gain = legs.loaded(compression_rate(m, self.before)).row("F_zc")
        gain = np.where(problem.fixed, 0.0, gain)   # torques fixed at 0 (legs in flight, passive legs) add nothing
        sigmas = self.cfg.spring_sigmas
        give = sigmas * SPRING_SIGMA * float(np.linalg.norm(legs.tail_force_per_spring())) if sigmas else 0.0
        return replace(problem, G=np.vstack((problem.G, gain)),
                       g0=np.append(g0, offset + give - self.cfg.tail_force_margin),
                       names=problem.names + ("F_zc,spring>=0",))
