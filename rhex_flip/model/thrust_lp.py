"""Maximal thrust (paper Sec. IV-A/B): tau* = argmax over T(q) of alpha_dd(q, tau).

With v(tau) affine (eq. 13) the problem is a 3-variable LP

    maximize  alpha_dd = c0 + c . tau
    subject to g0 + G tau >= 0        (F_zc >= 0 (15) with the tail down, F_i >= 0 per toe in contact)
               lo <= tau <= hi         (eq. 14 per pair, times the surface's torque_scale)

(Definition 1; torques of legs in flight are fixed to 0). Three solvers sit
behind ``solve``: "geometric", the paper's exact method (every vertex of the
torque box cut by the constraint planes is a candidate: box corners, box
edges x a plane, box faces x two planes, three planes; the best feasible one
is the optimum), "osqp" (via qpsolvers, the LP as a QP with P = 0; eps_abs = eps_rel = 1e-10,
polishing on) and
"highs" (highspy). Ties: when alpha_dd does not depend on a free torque the
optimum is not unique; all three then take, torque by torque, the value
closest to 0 over the optimal set (least effort), and report DEGENERATE when
that set held more than one value.
"""
from __future__ import annotations

import enum
import itertools
import os
import sys
import time
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rhex_flip.spec import ParameterError, check, vector

from .dynamics import Affine, FlipModel
from .motor import pair_torque_limits
from .params import RobotParams, SurfaceParams

ZERO_COEF = 1e-12    # |c_k| below this times max|c| counts as "alpha_dd independent of tau_k"
FEAS_TOL = 1e-9      # relative feasibility tolerance of the geometric solver
ACTIVE_TOL = 1e-7    # relative slack below which a constraint is reported active
OPT_BAND = 1e-8      # relative width of the optimal set used by the tie-breaker
METHODS = ("geometric", "osqp", "highs")


class LPStatus(enum.Enum):
    OPTIMAL = "optimal"          # unique optimum
    DEGENERATE = "degenerate"    # optimum not unique in some torque: tie broken toward 0
    INFEASIBLE = "infeasible"    # T(q) is empty: no torque keeps the tail down and the toes pushing
    FAILED = "failed"            # the numerical solver gave up (never expected; reported, not hidden)


@dataclass(frozen=True)
class ThrustProblem:
    """maximize c0 + c @ tau subject to g0 + G @ tau >= 0 and lo <= tau <= hi."""

    c0: float
    c: np.ndarray          # (3,)
    G: np.ndarray          # (m, 3)
    g0: np.ndarray         # (m,)
    lo: np.ndarray         # (3,)
    hi: np.ndarray         # (3,)
    names: tuple[str, ...]  # (m,) e.g. "F_zc>=0"
    fixed: np.ndarray      # (3,) bool: torques fixed to 0 (legs in flight)
    v: Affine | None = None


@dataclass(frozen=True)
class ThrustResult:
    status: LPStatus
    tau: np.ndarray | None           # (3,) pair torques [N m]; None when infeasible or failed
    alpha_dd: float | None           # the objective [rad/s^2]
    forces: dict                     # entries of v at tau whose names start with "F" [N]
    active: tuple[str, ...]          # constraints holding with equality at tau
    method: str
    solve_time: float                # [s] wall time of solve()

    @property
    def ok(self) -> bool:
        return self.tau is not None


def torque_box(robot: RobotParams, surface: SurfaceParams, phi_dot, v_s) -> tuple[np.ndarray, np.ndarray]:
    """Per-pair limits (14) at hip speeds phi_dot (3,) and battery voltage v_s, times torque_scale."""
    phi_dot = vector("phi_dot", phi_dot, 3, -1000.0, 1000.0)
    v_s = check("v_s", v_s, 1e-3, 100.0)
    return pair_torque_limits(robot, phi_dot, v_s, surface.torque_scale)


def thrust_problem(model: FlipModel, lo, hi) -> ThrustProblem:
    """Definition 1 for a model (status OK) and a torque box: objective and constraints from v(tau)."""
    if not isinstance(model, FlipModel) or model.v is None:
        raise ParameterError("input 'model' must be a FlipModel with a solution (status OK)")
    lo, hi = vector("lo", lo), vector("hi", hi)
    if (lo > hi).any():
        raise ParameterError(f"input 'lo' = {lo.tolist()} exceeds 'hi' = {hi.tolist()}")
    v = model.v
    rows = [i for i in range(3) if model.in_contact[i]]
    names = [f"F_{i + 1}>=0" for i in rows]
    if model.tail_contact:
        rows.append(v.names.index("F_zc"))
        names.append("F_zc>=0")
    fixed = ~np.asarray(model.in_contact, dtype=bool)
    c0, c = v.row("alpha_dd")
    lo, hi = np.where(fixed, 0.0, lo), np.where(fixed, 0.0, hi)
    return ThrustProblem(c0, c.copy(), v.gain[rows], v.offset[rows], lo, hi, tuple(names), fixed, v)


# ---------------------------------------------------------------- geometric
_CORNER_HI = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=bool)
_EDGE_AXIS = np.repeat(np.arange(3), 4)
_EDGE_ON = np.eye(3)[_EDGE_AXIS]
_EDGE_HI = np.array([[(j >> (k - (k > a))) & 1 if k != a else 0 for k in range(3)]
                     for a in range(3) for j in range(4)], dtype=bool)
_FACE_AXIS = np.repeat(np.arange(3), 2)
_FACE_HI = np.tile([False, True], 3)
_FACE_U = (_FACE_AXIS + 1) % 3
_FACE_W = (_FACE_AXIS + 2) % 3
_SIX = np.arange(6)


@lru_cache(maxsize=None)
def _combos(p: int, r: int) -> tuple[np.ndarray, ...]:
    idx = np.array(list(itertools.combinations(range(p), r)), dtype=int).reshape(-1, r)
    return tuple(idx[:, j] for j in range(r))


def _fold(G, g0, lo, hi):
    """Rows with one nonzero coefficient are bounds: tighten the box (plain floats, m <= 4 rows).

    Returns (general row indices, lo, hi) as lists, or None when a bound or
    a constant row is violated.
    """
    lo, hi = lo.tolist(), hi.tolist()
    scale = 1.0 + max(max(map(abs, lo)), max(map(abs, hi)))
    keep = []
    for j, (row, g) in enumerate(zip(G.tolist(), g0.tolist())):
        a = [abs(x) for x in row]
        thr = ZERO_COEF * max(a)
        big = [x > thr for x in a]
        n = sum(big) if thr > 0.0 else 0
        if n == 0:
            if g < -FEAS_TOL * (1.0 + abs(g)):
                return None
        elif n == 1:
            k = big.index(True)
            bound = -g / row[k]
            if row[k] > 0.0:
                lo[k] = max(lo[k], bound)
            else:
                hi[k] = min(hi[k], bound)
        else:
            keep.append(j)
    for k in range(3):
        if lo[k] - hi[k] > FEAS_TOL * scale:
            return None
        hi[k] = max(hi[k], lo[k])
    return keep, lo, hi


def _candidates(Gp, gp, lo, hi) -> np.ndarray:
    """All candidate vertices (N, 3): corners, edge x plane, face x 2 planes, 3 planes."""
    parts = [np.where(_CORNER_HI, hi, lo)]
    p = len(gp)
    if p:
        base = np.where(_EDGE_HI, hi, lo) * (1.0 - _EDGE_ON)
        den = Gp[:, _EDGE_AXIS]
        den = np.where(np.abs(den) > ZERO_COEF * np.abs(Gp).max(axis=1, keepdims=True), den, np.nan)
        t = -(gp[:, None] + Gp @ base.T) / den
        parts.append((base[None] + t[:, :, None] * _EDGE_ON[None]).reshape(-1, 3))
    if p >= 2:
        J, K = _combos(p, 2)
        f = np.where(_FACE_HI, hi[_FACE_AXIS], lo[_FACE_AXIS])
        r = -(gp[:, None] + Gp[:, _FACE_AXIS] * f)
        gu, gw = Gp[:, _FACE_U], Gp[:, _FACE_W]
        det = gu[J] * gw[K] - gw[J] * gu[K]
        det = np.where(det != 0.0, det, np.nan)
        pts = np.empty((len(J), 6, 3))
        pts[:, _SIX, _FACE_AXIS] = f
        pts[:, _SIX, _FACE_U] = (r[J] * gw[K] - gw[J] * r[K]) / det
        pts[:, _SIX, _FACE_W] = (gu[J] * r[K] - r[J] * gu[K]) / det
        parts.append(pts.reshape(-1, 3))
    if p >= 3:
        I1, I2, I3 = _combos(p, 3)
        n1, n2, n3 = Gp[I1], Gp[I2], Gp[I3]
        c23, c31, c12 = np.cross(n2, n3), np.cross(n3, n1), np.cross(n1, n2)
        det = (n1 * c23).sum(axis=1)
        det = np.where(det != 0.0, det, np.nan)
        num = gp[I1, None] * c23 + gp[I2, None] * c31 + gp[I3, None] * c12
        parts.append(-num / det[:, None])
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


def _geometric(c, G, g0, lo, hi):
    """Exact LP by vertex enumeration: ('optimal', tau) or ('infeasible', None).

    Bound-like rows (F_i >= 0 of a sliding toe is a sign bound on tau_i) are
    folded into the box first. The best box corner is tried first: when it
    satisfies the remaining planes it is the optimum (it maximises over a
    superset); otherwise all candidate vertices are enumerated at once.
    """
    folded = _fold(G, g0, lo, hi)
    if folded is None:
        return "infeasible", None
    keep, lo_l, hi_l = folded
    scale = 1.0 + max(max(map(abs, lo_l)), max(map(abs, hi_l)))
    cl = c.tolist()
    x = [hi_l[k] if cl[k] > 0.0 else lo_l[k] for k in range(3)]
    Gp, gp = G[keep], g0[keep]
    ptol = [FEAS_TOL * (abs(g) + (abs(r[0]) + abs(r[1]) + abs(r[2])) * scale) for r, g in zip(Gp.tolist(), gp.tolist())]
    if all(g + r[0] * x[0] + r[1] * x[1] + r[2] * x[2] >= -t for r, g, t in zip(Gp.tolist(), gp.tolist(), ptol)):
        return "optimal", np.array(x)
    lo, hi = np.array(lo_l), np.array(hi_l)
    X = _candidates(Gp, gp, lo, hi)
    tol = FEAS_TOL * scale
    feas = ((X >= lo - tol) & (X <= hi + tol)).all(axis=1) & (X @ Gp.T + gp >= -np.array(ptol)).all(axis=1)
    obj = np.where(feas, X @ c, -np.inf)
    i = int(obj.argmax())
    if not feas[i]:
        return "infeasible", None
    return "optimal", np.minimum(np.maximum(X[i], lo), hi)


# ---------------------------------------------------------------- OSQP, HiGHS
# OSQP's adaptive step size occasionally stalls on an LP (P = 0); retry with fixed steps before giving up.
_OSQP_LADDER = ({}, {"adaptive_rho": False, "rho": 1.0}, {"adaptive_rho": False, "rho": 0.1},
                {"sigma": 1e-3, "alpha": 1.0})


def _osqp(c, G, g0, lo, hi):
    import qpsolvers
    import scipy.sparse as sp
    problem = qpsolvers.Problem(sp.csc_matrix((3, 3)), -c, -G if len(g0) else None, g0 if len(g0) else None,
                                lb=lo, ub=hi)
    for settings in _OSQP_LADDER:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(problem, solver="osqp", eps_abs=1e-10, eps_rel=1e-10, eps_prim_inf=1e-9,
                                          eps_dual_inf=1e-9, polishing=True, max_iter=20000, verbose=False,
                                          **settings)
        if sol.found:
            return "optimal", np.minimum(np.maximum(sol.x, lo), hi)
        if "primal infeasible" in str(sol.extras["info"].status).lower():
            return "infeasible", None
    return "failed", None


@lru_cache(maxsize=1)
def _highs_instance():
    """One reused HiGHS instance; its constructor's banner (C stdout) is sent to /dev/null."""
    import highspy
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)
    h.setOptionValue("output_flag", False)
    h.setOptionValue("primal_feasibility_tolerance", 1e-10)
    h.setOptionValue("dual_feasibility_tolerance", 1e-10)
    return h


def _highs(c, G, g0, lo, hi):
    import highspy
    h = _highs_instance()
    h.clearSolver()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = 3, len(g0)
    lp.col_cost_ = -np.asarray(c, dtype=float)
    lp.col_lower_, lp.col_upper_ = lo, hi
    lp.row_lower_ = -np.asarray(g0, dtype=float)
    lp.row_upper_ = np.full(len(g0), highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.arange(0, 3 * len(g0) + 1, 3, dtype=np.int32)
    lp.a_matrix_.index_ = np.tile(np.arange(3, dtype=np.int32), len(g0))
    lp.a_matrix_.value_ = np.asarray(G, dtype=float).ravel()
    h.passModel(lp)
    h.run()
    status = h.getModelStatus()
    if status == highspy.HighsModelStatus.kOptimal:
        return "optimal", np.minimum(np.maximum(np.array(h.getSolution().col_value), lo), hi)
    if status == highspy.HighsModelStatus.kInfeasible:
        return "infeasible", None
    return "failed", None


_BACKENDS = {"geometric": _geometric, "osqp": _osqp, "highs": _highs}


# ---------------------------------------------------------------- interface
def _tie_break(backend, pr: ThrustProblem, tau, zero):
    """Among (near-)optimal torques take, for each tau_k in ``zero`` in turn, the value closest to 0.

    Returns (tau, whether some tau_k had a range of optimal values) or (None, False) on solver failure.
    """
    lo, hi = pr.lo.copy(), pr.hi.copy()
    z = float(pr.c @ tau)
    G = np.vstack((pr.G, pr.c))
    g0 = np.append(pr.g0, -(z - OPT_BAND * (1.0 + abs(z))))
    spread = False
    for k in np.flatnonzero(zero):
        e = np.zeros(3)
        e[k] = 1.0
        s_hi, t_hi = backend(e, G, g0, lo, hi)
        s_lo, t_lo = backend(-e, G, g0, lo, hi)
        if s_hi != "optimal" or s_lo != "optimal":
            return None, False
        spread |= t_hi[k] - t_lo[k] > ACTIVE_TOL * (1.0 + hi[k] - lo[k])
        lo[k] = hi[k] = min(max(0.0, t_lo[k]), t_hi[k])
    status, tau = backend(pr.c, G, g0, lo, hi)
    return (tau, spread) if status == "optimal" else (None, False)


def _active(pr: ThrustProblem, tau) -> tuple[str, ...]:
    lo, hi, t = pr.lo.tolist(), pr.hi.tolist(), tau.tolist()
    scale = 1.0 + max(max(map(abs, lo)), max(map(abs, hi)))
    tol = ACTIVE_TOL * scale
    out = []
    for i in range(3):
        if pr.fixed[i]:
            out.append(f"tau_{i + 1}=0 (in flight)")
            continue
        if t[i] - lo[i] <= tol:
            out.append(f"tau_{i + 1}>=min")
        if hi[i] - t[i] <= tol:
            out.append(f"tau_{i + 1}<=max")
    for name, row, g in zip(pr.names, pr.G.tolist(), pr.g0.tolist()):
        slack = g + row[0] * t[0] + row[1] * t[1] + row[2] * t[2]
        if slack <= ACTIVE_TOL * (abs(g) + (abs(row[0]) + abs(row[1]) + abs(row[2])) * scale):
            out.append(name)
    return tuple(out)


def solve(problem: ThrustProblem, method: str = "geometric") -> ThrustResult:
    """tau* of Definition 2 by ``method`` ("geometric", "osqp" or "highs")."""
    if method not in _BACKENDS:
        raise ParameterError(f"input 'method' = {method!r} must be one of {', '.join(METHODS)}")
    if not isinstance(problem, ThrustProblem):
        raise ParameterError("input 'problem' must be a ThrustProblem (thrust_problem())")
    t0 = time.perf_counter()
    backend = _BACKENDS[method]
    pr = problem
    status, tau = backend(pr.c, pr.G, pr.g0, pr.lo, pr.hi)
    lp_status = {"optimal": LPStatus.OPTIMAL, "infeasible": LPStatus.INFEASIBLE}.get(status, LPStatus.FAILED)
    if tau is not None:
        cabs = [abs(x) for x in pr.c.tolist()]
        thr = ZERO_COEF * max(cabs)
        zero = [cabs[k] <= thr and not pr.fixed[k] for k in range(3)]
        if any(zero):
            tau, spread = _tie_break(backend, pr, tau, np.array(zero))
            lp_status = LPStatus.FAILED if tau is None else LPStatus.DEGENERATE if spread else LPStatus.OPTIMAL
    if tau is None:
        return ThrustResult(lp_status, None, None, {}, (), method, time.perf_counter() - t0)
    forces = {}
    if pr.v is not None:
        forces = {n: x for n, x in zip(pr.v.names, pr.v(tau).tolist()) if n[0] == "F"}
    active = _active(pr, tau)
    return ThrustResult(lp_status, tau, pr.c0 + float(pr.c @ tau), forces, active, method, time.perf_counter() - t0)
