"""The model-based maximal-thrust policy (paper Sec. IV): each cycle, build the
planar contact model the stiction detector selects and solve the LP of
Definition 2 for the pair torques that maximise pitch acceleration within T(q).

The sliding directions are the paper's operating-region assumptions (front
four toes backward, rear toes and body forward; Sec. III-G, V-D): RHex
measures no body velocity. A model that is singular or inconsistent, or an
empty T(q), is reported (ok=False) and the state machine holds safely.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model import thrust_lp as lp
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.model.validate import ModelInputError

from .flip_machine import Measurement, Phase, ThrustCommand

# [N] F_zc >= this instead of >= 0: measured on the MuJoCo RHex, a binding F_zc = 0
# lets the compliant legs' stored energy lift the tail and flips fail on 2 of 5
# seeds; >= 30 N keeps the tail down but no thrust then reaches the 17 J barrier
# (test/test_flip_outcomes.py documents the measured gap). Chosen for a battery
# that sags: closed loop (run_flip), seeds 101-110, the six Table IV surfaces at
# 21 and 23.5 V, stiction jump 5 rad/s^2: 10 N flips 120/120, and every margin
# from 8 to 12 N flips carpet and linoleum 10/10 at 21 V (13 N: 9, 14 N: 8, 15 N:
# 1 on carpet). The earlier 15 N (5 seeds at 23.5 V) flips 13 of 60 at 21 V.
DEFAULT_TAIL_FORCE_MARGIN = 10.0

# HipTorque.MODEL_* and ACTIVE_* values (rhex_flip_msgs/msg/HipTorque.msg).
MODEL_CODE = {dyn.Contact.FREE: 1, dyn.Contact.SLIDING: 2, dyn.Contact.STUCK_REAR: 3}
ACTIVE_BIT = {"tau_1>=min": 1, "tau_2>=min": 2, "tau_3>=min": 4, "tau_1<=max": 8, "tau_2<=max": 16,
              "tau_3<=max": 32, "F_zc>=0": 64, "F_1>=0": 128, "F_2>=0": 256, "F_3>=0": 512}


class MaxThrust:
    """ThrustPolicy: tau* = argmax alpha_dd over T(q), by lp.solve(method)."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, method: str = "geometric",
                 tail_force_margin: float = DEFAULT_TAIL_FORCE_MARGIN,
                 rear_tail_force_margin: float | None = None, relax_margin: bool = False):
        if method not in lp.METHODS:
            raise ValueError(f"LP method {method!r} must be one of {', '.join(lp.METHODS)}")
        self.robot, self.surface, self.method = robot, surface, method
        # F_zc >= margin instead of >= 0 (15): the rigid model does not see the
        # compliant legs' stored energy, so a binding F_zc = 0 lets the tail lift
        # (see DEFAULT_TAIL_FORCE_MARGIN for the measurements).
        self.tail_force_margin = tail_force_margin
        # Thrust II (only the rear toes down, 6 cm ahead of the tail): the margin when the rear legs
        # push alone. None: the same as tail_force_margin.
        self.rear_tail_force_margin = tail_force_margin if rear_tail_force_margin is None else rear_tail_force_margin
        # relax_margin: when the margin is out of reach (T(q) with it empty), thrust with the largest
        # tail force the other constraints allow instead of reporting ok=False (the machine then
        # coasts). Off by default: measured on linoleum (10 seeds, margin 15 N) it lost one flip.
        # With tail_force_margin 5, rear_tail_force_margin 45, relax_margin (6 seeds): linoleum
        # flips 6/6 with the tail corner up only 7-10 mm (vs 73-77 mm) at 17.7-17.9 J, the rear
        # toes alone pushing the body slowly over the top with the tail down; carpet and asphalt
        # then fail 0/6 (apex 0.78-0.92 rad, tail 22-42 mm).
        self.relax_margin = relax_margin

    def begin(self, m: Measurement, phase: Phase) -> None:
        pass

    def thrust(self, m: Measurement, active: np.ndarray, phase: Phase) -> ThrustCommand:
        contact = dyn.Contact.STUCK_REAR if (m.rear_toe_stuck and active[0]) else dyn.Contact.SLIDING
        gamma = kin.toe_angles(m.pitch, m.pair_angle())
        try:
            model = dyn.build(self.robot, self.surface, contact, m.pitch, m.pitch_rate, gamma,
                              np.asarray(active, dtype=bool))
            if not model.ok:
                return ThrustCommand(np.zeros(3), ok=False, status=model.status.value,
                                     contact_model=MODEL_CODE[contact])
            lo, hi = lp.torque_box(self.robot, self.surface, m.pair_speed(), m.battery_voltage)
            problem = lp.thrust_problem(model, lo, hi)
            rear_only = bool(active[0]) and not any(active[1:])
            margin = self.rear_tail_force_margin if rear_only else self.tail_force_margin
            if margin and "F_zc>=0" in problem.names:
                res = lp.solve(_with_margin(problem, margin), self.method)
                if not res.ok and self.relax_margin:
                    # The margin is out of reach (T(q) with it is empty): keep the largest tail
                    # force that the other constraints allow instead of stopping the thrust.
                    reach = _max_tail_force(problem, self.method)
                    if reach is not None and reach > 0.0:
                        res = lp.solve(_with_margin(problem, min(margin, 0.99 * reach)), self.method)
            else:
                res = lp.solve(problem, self.method)
        except ModelInputError as exc:
            return ThrustCommand(np.zeros(3), ok=False, status=f"bad input: {exc}", contact_model=MODEL_CODE[contact])
        if not res.ok:
            return ThrustCommand(np.zeros(3), ok=False, status=res.status.value, contact_model=MODEL_CODE[contact],
                                 solve_time=res.solve_time)
        bits = sum(ACTIVE_BIT.get(name, 0) for name in res.active)
        return ThrustCommand(np.asarray(res.tau, dtype=float), ok=True, status=res.status.value,
                             contact_model=MODEL_CODE[contact], predicted_pitch_acceleration=float(res.alpha_dd),
                             predicted_tail_normal_force=float(res.forces.get("F_zc", np.nan)),
                             active_constraints=bits, solve_time=res.solve_time)


def _with_margin(problem: lp.ThrustProblem, margin: float) -> lp.ThrustProblem:
    """The problem with F_zc >= margin instead of F_zc >= 0."""
    g0 = problem.g0.copy()
    g0[problem.names.index("F_zc>=0")] -= margin
    return replace(problem, g0=g0)


def _max_tail_force(problem: lp.ThrustProblem, method: str) -> float | None:
    """max F_zc over the torque box and the other constraints (None: none feasible)."""
    k = problem.names.index("F_zc>=0")
    keep = [i for i in range(len(problem.names)) if i != k]
    sub = replace(problem, c0=float(problem.g0[k]), c=problem.G[k].copy(), G=problem.G[keep],
                  g0=problem.g0[keep], names=tuple(problem.names[i] for i in keep))
    res = lp.solve(sub, method)
    return float(res.alpha_dd) if res.ok else None
