"""One control cycle of the maximal-thrust controller (paper Sec. IV): state in, torques and duties out.

From the measured pitch, pitch rate, pair hip angles and speeds, battery
voltage and the estimated contact configuration: toe angles and contacts
(kinematics), A(c) v = b + D tau (dynamics), T(q) and tau* (thrust_lp), and
the duty of every motor (eq. 17). The controller node calls ``maximal_thrust``
every 2 ms; a state the model cannot handle is refused (``ok`` False, with
the reason), never answered with NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rhex_flip.spec import ParameterError, check, vector

from . import kinematics as kin
from .dynamics import OPERATING_REGION, Contact, FlipModel, ModelStatus, Sliding, build, check_sliding
from .motor import duty_from_torque
from .params import RobotParams, SurfaceParams, check_params
from .thrust_lp import METHODS, LPStatus, ThrustProblem, ThrustResult, solve, thrust_problem, torque_box


@dataclass(frozen=True)
class MeasuredState:
    """What the robot measures, per leg pair (rear, middle, front); SI units, docs/CONVENTIONS.md."""

    alpha: float                 # [rad] pitch, nose-up positive
    alpha_dot: float             # [rad/s]
    phi: np.ndarray              # (3,) [rad] pair hip angles (JointState convention)
    phi_dot: np.ndarray          # (3,) [rad/s] pair hip speeds
    v_s: float                   # [V] battery voltage
    z_b: float | None = None     # [m] COM height; needed only with Contact.FREE
    y_t_dot: float | None = None  # [m/s] tail corner speed if known (simulator), to check sliding


@dataclass(frozen=True)
class CycleResult:
    ok: bool
    detail: str                     # why the state was refused ("" when ok)
    model: FlipModel
    problem: ThrustProblem | None   # T(q) and the objective; None when the model was refused
    thrust: ThrustResult | None     # None when the model was refused
    tau: np.ndarray | None          # (3,) pair torques tau* [N m]
    duty: np.ndarray | None         # (6,) motor duties, eq. (17), clipped to [-1, 1]
    violations: tuple[str, ...]     # model assumptions tau* breaks (e.g. stiction outside the cone)

    @property
    def model_status(self) -> ModelStatus:
        return self.model.status

    @property
    def lp_status(self) -> LPStatus | None:
        return self.thrust.status if self.thrust else None


def _state(state) -> tuple:
    if not isinstance(state, MeasuredState):
        raise ParameterError(f"input 'state' must be a MeasuredState, got {type(state).__name__}")
    return (check("alpha", state.alpha, -math.pi, math.pi), check("alpha_dot", state.alpha_dot, -200.0, 200.0),
            vector("phi", state.phi, 3, -4.0 * math.pi, 4.0 * math.pi),
            vector("phi_dot", state.phi_dot, 3, -1000.0, 1000.0), check("v_s", state.v_s, 1e-3, 100.0))


def _com_height(robot: RobotParams, contact: Contact, alpha: float, z_b, tol: float) -> float:
    if contact is not Contact.FREE:
        return kin.com_from_tail(robot, alpha)[1]
    if z_b is None:
        raise ParameterError("input 'z_b' is required with Contact.FREE (the tail is off the ground)")
    z_b = check("z_b", z_b, -10.0, 10.0)
    if kin.body_clearance(robot, alpha, z_b) < -tol:
        raise ParameterError(f"input 'z_b' = {z_b} puts the body below the ground at alpha = {alpha} (eq. 1)")
    return z_b


def stiction_violation(model: FlipModel, forces: dict, mu_t: float) -> tuple[str, ...]:
    """With the rear toe stuck, |F_y1| <= mu_t F_1 must hold at tau*, else the toe slips."""
    if model.contact is not Contact.STUCK_REAR:
        return ()
    f1, fy1 = forces["F_1"], forces["F_y1"]
    if abs(fy1) <= mu_t * f1 + 1e-9 * (1.0 + abs(f1)):
        return ()
    return (f"rear toe stiction force F_y1 = {fy1:.4g} N outside the friction cone mu_t F_1 = {mu_t * f1:.4g} N",)


def maximal_thrust(robot: RobotParams, surface: SurfaceParams, state: MeasuredState, contact: Contact,
                   sliding: Sliding = OPERATING_REGION, method: str = "geometric",
                   contact_tol: float = 0.005) -> CycleResult:
    """tau* (Definition 2) and motor duties for one measured state in configuration ``contact``.

    contact_tol [m]: a rigid toe computed within this height of the ground
    counts as touching (leg compliance, encoder noise).
    """
    check_params(robot, surface)
    alpha, alpha_dot, phi, phi_dot, v_s = _state(state)
    if not isinstance(contact, Contact):
        raise ParameterError(f"input 'contact' = {contact!r} must be a Contact")
    if method not in METHODS:
        raise ParameterError(f"input 'method' = {method!r} must be one of {', '.join(METHODS)}")
    gamma = kin.toe_angles(alpha, phi)
    gamma_dot = -alpha_dot - phi_dot
    z_b = _com_height(robot, contact, alpha, state.z_b, contact_tol)
    in_contact = kin.legs_in_contact(robot, alpha, z_b, gamma, contact_tol)
    model = build(robot, surface, contact, alpha, alpha_dot, gamma, in_contact, sliding)
    model = check_sliding(robot, model, alpha, alpha_dot, gamma, gamma_dot, sliding, state.y_t_dot)
    if not model.ok:
        return CycleResult(False, f"{model.status.value}: {model.detail}", model, None, None, None, None, ())
    lo, hi = torque_box(robot, surface, phi_dot, v_s)
    problem = thrust_problem(model, lo, hi)
    thrust = solve(problem, method)
    if not thrust.ok:
        return CycleResult(False, f"LP {thrust.status.value}: no allowed torque (Definition 1)", model, problem,
                           thrust, None, None, ())
    n = robot.motors_per_pair
    duty = duty_from_torque(robot, np.repeat(thrust.tau / n, n), np.repeat(phi_dot, n), v_s)
    violations = stiction_violation(model, thrust.forces, surface.mu_t)
    return CycleResult(True, "", model, problem, thrust, thrust.tau, np.clip(duty, -1.0, 1.0), violations)
