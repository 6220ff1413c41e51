"""Contact-configuration dynamics of the planar flipping model (paper Sec. III-C..G).

Each configuration gives equations linear in the unknown forces and
accelerations v,

    A(c) v = b(c, c_dot) + D(c) tau                                    (3)

and, where A is well conditioned, the affine map v(tau) = A^-1 b + A^-1 D tau
(13) that the maximal-thrust LP uses. One function per configuration, in the
manner of Drake's rod2d: ``free_body`` (eqs. 4-6), ``sliding_toes``
(eqs. 7-8) and ``stuck_rear_toe`` (eqs. 9-11). Failures are typed results
(``ModelStatus``), never NaN: a singular or ill-conditioned A, the jamming
inconsistency of eq. (12), and sliding directions the state contradicts.

Signs were derived from free-body diagrams (docs/CONVENTIONS.md) and are
checked against an independent constrained-dynamics formulation and MuJoCo
in test/test_model_dynamics.py. Friction on a sliding contact is
F_y = mu_bar F_z with mu_bar = -mu sign(y_dot) for the toes (mu_t) and the
tail corner (mu_b) alike. Legs are massless: a leg in flight carries no force
and its torque does not act on the body (its F_i = 0, its D column zero).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np

from rhex_flip.spec import ParameterError, check, vector

from . import kinematics as kin
from . import legs as leg_model
from .params import RobotParams, SurfaceParams, check_params


GRAVITY = 9.81      # [m/s^2]: the one value of g (model, estimator, MuJoCo world)
COND_MAX = 1e10     # 1-norm condition number of A above which it counts as singular
LEG_NAMES = ("rear", "middle", "front")


class Contact(enum.Enum):
    """The paper's three contact configurations."""

    FREE = "free"              # Sec. III-D, eqs. (4-6): body in the air, toes sliding
    SLIDING = "sliding"        # Sec. III-E, eqs. (7-8): tail corner and toes sliding
    STUCK_REAR = "stuck_rear"  # Sec. III-F, eqs. (9-11): tail sliding, rear toe stuck


class ModelStatus(enum.Enum):
    OK = "ok"
    SINGULAR = "singular"            # A(c) singular or ill-conditioned (cond_1 > COND_MAX)
    JAMMING = "jamming"              # eq. (12): a leg slides forward inside its friction cone
    INCONSISTENT = "inconsistent"    # the state contradicts the assumed contact / sliding


@dataclass(frozen=True)
class Sliding:
    """Assumed sliding directions, sign(y_dot): +1 forward (toward the nose), -1 backward."""

    tail: int = 1
    toes: tuple[int, int, int] = (1, -1, -1)

    def __post_init__(self):
        if self.tail not in (-1, 1) or len(self.toes) != 3 or any(t not in (-1, 1) for t in self.toes):
            raise ParameterError(f"input 'sliding' = {self!r}: directions must be +1 or -1 (tail, 3 toes)")


# The flip's operating region (Sec. III-G): body and rear toes forward, front four toes backward.
OPERATING_REGION = Sliding()

V_NAMES = {
    Contact.FREE: ("F_1", "F_2", "F_3", "alpha_dd", "y_t_dd", "z_t_dd"),        # (4)
    Contact.SLIDING: ("F_1", "F_2", "F_3", "alpha_dd", "F_zc", "y_t_dd"),       # (7)
    Contact.STUCK_REAR: ("F_1", "F_2", "F_3", "alpha_dd", "F_zc", "F_y1"),      # (9)
}
BODY_ACC_NAMES = ("y_b_dd", "z_b_dd")


@dataclass(frozen=True)
class Affine:
    """y(tau) = offset + gain @ tau, one named entry per row."""

    offset: np.ndarray   # (n,)
    gain: np.ndarray     # (n, 3)
    names: tuple[str, ...]

    def __call__(self, tau) -> np.ndarray:
        return self.offset + self.gain @ np.asarray(tau, dtype=float)

    def row(self, name: str) -> tuple[float, np.ndarray]:
        """(offset, gain row) of one named entry."""
        i = self.names.index(name)
        return float(self.offset[i]), self.gain[i]


@dataclass(frozen=True)
class FlipModel:
    """A(c), b, D of eq. (3) for one state and configuration, and v(tau) of eq. (13).

    ``v`` and ``body_acc`` are None when A is singular; they are meaningful
    only when ``status`` is OK.
    """

    contact: Contact
    status: ModelStatus
    detail: str
    A: np.ndarray
    b: np.ndarray
    D: np.ndarray
    v: Affine | None
    body_acc: Affine | None
    in_contact: np.ndarray   # (3,) bool: legs whose toes touch (the others are in flight)
    leg_coef: np.ndarray     # (3,) l (cos g_i + mu_bar_i sin g_i) of eq. (5); 1 for legs in flight
    mu_bar: np.ndarray       # (3,) effective toe friction coefficients
    mu_bar_b: float          # effective tail friction coefficient (0 in FREE)
    cond: float              # 1-norm condition number of A (inf if singular)

    @property
    def ok(self) -> bool:
        return self.status is ModelStatus.OK

    @property
    def tail_contact(self) -> bool:
        return self.contact is not Contact.FREE


def _inputs(robot, surface, alpha, alpha_dot, gamma, in_contact, sliding):
    check_params(robot, surface)
    if not isinstance(sliding, Sliding):
        raise ParameterError(f"input 'sliding' must be a Sliding, got {type(sliding).__name__}")
    alpha = check("alpha", alpha, -math.pi, math.pi)
    alpha_dot = check("alpha_dot", alpha_dot, -200.0, 200.0)
    gamma = vector("gamma", gamma, 3, -math.pi, math.pi)
    contact = np.asarray(in_contact)
    if contact.shape != (3,) or contact.dtype != bool:
        raise ParameterError(f"input 'in_contact' = {in_contact!r} must be 3 booleans (rear, middle, front)")
    return alpha, alpha_dot, gamma, contact


class _Rows:
    """A, b, D under construction, with the rows every configuration shares."""

    def __init__(self, robot, surface, alpha, gamma, contact, sliding):
        self.A, self.b, self.D = np.zeros((6, 6)), np.zeros(6), np.zeros((6, 3))
        self.ca, self.sa = math.cos(alpha), math.sin(alpha)
        mu_t, l = surface.mu_t, robot.l
        self.mu_bar = [-mu_t * t for t in sliding.toes]
        self.on = contact.tolist()
        g = gamma.tolist()
        self.cg, self.sg = [math.cos(x) for x in g], [math.sin(x) for x in g]
        # Rows 0-2, eq. (5): (l cos g_i + l mu_bar_i sin g_i) F_i = -tau_i; F_i = 0 for legs in flight.
        self.k = [l * (self.cg[i] + self.mu_bar[i] * self.sg[i]) if self.on[i] else 1.0 for i in range(3)]
        A, D = self.A, self.D
        for i in range(3):
            A[i, i] = self.k[i]
            D[i, i] = -1.0 if self.on[i] else 0.0
        # Row 5, the moment balance: sum (d_i cos a - d_i mu_bar_i sin a) F_i (+ tail) - I alpha_dd = sum tau_i.
        for i, d_i in enumerate(robot.leg_offsets):
            A[5, i] = d_i * (self.ca - self.mu_bar[i] * self.sa)
            D[5, i] = 1.0 if self.on[i] else 0.0
        A[5, 3] = -robot.I
        self.e_y, self.e_z = robot.d * self.ca - robot.h * self.sa, robot.d * self.sa + robot.h * self.ca

    def tail(self, robot, surface, sliding, w2):
        """Tail corner on the ground (z_t = 0): F_zc terms of eqs. (8) and (11), z balance."""
        A, m = self.A, robot.m
        self.mu_bar_b = -surface.mu_b * sliding.tail
        A[3, 4] = self.mu_bar_b                         # friction mu_bar_b F_zc in the y balance
        A[4, :3] = 1.0
        A[4, 3], A[4, 4] = -m * self.e_y, 1.0           # z balance: sum F_i + F_zc - m e_y alpha_dd
        self.b[4] = m * GRAVITY - m * self.e_z * w2
        A[5, 4] = self.mu_bar_b * self.e_z - self.e_y   # (h + mu_bar_b d) sin a + (mu_bar_b h - d) cos a

    def jamming(self, robot, surface, sliding, legs) -> str:
        """Eq. (12): a toe at or ahead of its hip, sliding forward, inside the friction cone (k_i <= 0).

        The mirror case, a toe behind its hip sliding backward inside the
        cone, has a consistent (if not unique) solution with F_i >= 0 for
        tau_i <= 0, and is accepted, as the paper does for the front legs.
        """
        for i in legs:
            if self.on[i] and sliding.toes[i] > 0 and self.cg[i] >= 0.0 and self.k[i] <= 1e-9 * robot.l:
                cot = self.cg[i] / self.sg[i] if self.sg[i] else math.inf
                return (f"{LEG_NAMES[i]} toe slides forward inside its friction cone "
                        f"(cot gamma = {cot:.4g} < mu_t = {surface.mu_t}): no consistent solution, eq. (12)")
        return ""

    def finish(self, mode, status, detail, K, k0, mu_bar_b) -> FlipModel:
        """Solve (13) once for [b D]; body accelerations [y_b_dd, z_b_dd] = K v + k0."""
        A = self.A
        v = body = None
        try:
            inv = np.linalg.inv(A)
            cond = float(np.abs(A).sum(axis=0).max() * np.abs(inv).sum(axis=0).max())
        except np.linalg.LinAlgError:
            inv, cond = None, math.inf
        if inv is not None and cond <= COND_MAX:  # finite: inputs are validated, b has no unguarded division
            bd = inv @ np.column_stack((self.b, self.D))
            acc = K @ bd
            acc[:, 0] += k0
            v = Affine(bd[:, 0], bd[:, 1:], V_NAMES[mode])
            body = Affine(acc[:, 0], acc[:, 1:], BODY_ACC_NAMES)
        if v is None and status is ModelStatus.OK:
            status = ModelStatus.SINGULAR
            detail = f"A(c) is singular or ill-conditioned (cond_1 = {cond:.3g} > {COND_MAX:.0g})"
        return FlipModel(mode, status, detail, A, self.b, self.D, v, body, np.array(self.on), np.array(self.k),
                         np.array(self.mu_bar), mu_bar_b, cond)


def free_body(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact,
              sliding: Sliding = OPERATING_REGION) -> FlipModel:
    """Sec. III-D: no body contact, toes sliding; v = [F1 F2 F3 alpha_dd y_t_dd z_t_dd] (4).

    Body rows (6), with y_b_dd = y_t_dd - e_z alpha_dd - e_y alpha_dot^2 and
    z_b_dd = z_t_dd + e_y alpha_dd - e_z alpha_dot^2 ((e_y, e_z) = COM - tail):
        sum mu_bar_i F_i - m y_b_dd = 0
        sum F_i - m z_b_dd = m g
        sum (d_i cos a - d_i mu_bar_i sin a) F_i - I alpha_dd = sum tau_i
    """
    alpha, alpha_dot, gamma, contact = _inputs(robot, surface, alpha, alpha_dot, gamma, in_contact, sliding)
    m, w2 = robot.m, alpha_dot * alpha_dot
    r = _Rows(robot, surface, alpha, gamma, contact, sliding)
    A, b, e_y, e_z = r.A, r.b, r.e_y, r.e_z
    A[3, :3], A[3, 3], A[3, 4] = r.mu_bar, m * e_z, -m
    b[3] = -m * e_y * w2
    A[4, :3], A[4, 3], A[4, 5] = 1.0, -m * e_y, -m
    b[4] = m * GRAVITY - m * e_z * w2
    detail = r.jamming(robot, surface, sliding, range(3))
    K = np.array([[0.0, 0.0, 0.0, -e_z, 1.0, 0.0], [0.0, 0.0, 0.0, e_y, 0.0, 1.0]])
    status = ModelStatus.JAMMING if detail else ModelStatus.OK
    return r.finish(Contact.FREE, status, detail, K, np.array([-e_y * w2, -e_z * w2]), 0.0)


def sliding_toes(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact,
                 sliding: Sliding = OPERATING_REGION) -> FlipModel:
    """Sec. III-E: tail corner and toes sliding; v = [F1 F2 F3 alpha_dd F_zc y_t_dd] (7).

    Body rows (8), y_b_dd = y_t_dd - e_z alpha_dd - e_y alpha_dot^2,
    z_b_dd = e_y alpha_dd - e_z alpha_dot^2:
        sum mu_bar_i F_i + mu_bar_b F_zc - m y_b_dd = 0
        sum F_i + F_zc - m z_b_dd = m g
        sum (d_i cos a - d_i mu_bar_i sin a) F_i
            + ((h + mu_bar_b d) sin a + (mu_bar_b h - d) cos a) F_zc - I alpha_dd = sum tau_i
    (The paper's text prints -mu_bar_b F_zc in the first row; with F_y,c =
    mu_bar_b F_zc, as its moment row implies, the sign is +.)
    """
    alpha, alpha_dot, gamma, contact = _inputs(robot, surface, alpha, alpha_dot, gamma, in_contact, sliding)
    m, w2 = robot.m, alpha_dot * alpha_dot
    r = _Rows(robot, surface, alpha, gamma, contact, sliding)
    r.tail(robot, surface, sliding, w2)
    A, e_y, e_z = r.A, r.e_y, r.e_z
    A[3, :3], A[3, 3], A[3, 5] = r.mu_bar, m * e_z, -m
    r.b[3] = -m * e_y * w2
    detail = r.jamming(robot, surface, sliding, range(3))
    K = np.array([[0.0, 0.0, 0.0, -e_z, 0.0, 1.0], [0.0, 0.0, 0.0, e_y, 0.0, 0.0]])
    status = ModelStatus.JAMMING if detail else ModelStatus.OK
    return r.finish(Contact.SLIDING, status, detail, K, np.array([-e_y * w2, -e_z * w2]), r.mu_bar_b)


def stuck_rear_toe(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact,
                   sliding: Sliding = OPERATING_REGION) -> FlipModel:
    """Sec. III-F: tail sliding, rear toe stuck; v = [F1 F2 F3 alpha_dd F_zc F_y1] (9), one DOF.

    Rear leg (10): l cos g_1 F_1 + l sin g_1 F_y1 = -tau_1. Kinematics: the
    rear leg is a link of length l from the fixed toe to hip 1, so with
    r = hip 1 - tail corner, hip_z_dd = r_y alpha_dd - r_z alpha_dot^2 and
    cos g_1 hip_y_dd = sin g_1 hip_z_dd + |hip_dot|^2 / l; then
    y_b_dd = hip_y_dd + d_1 (sin a alpha_dd + cos a alpha_dot^2), with
    |hip_dot| = alpha_dot r_y / cos g_1 from the rigid chain (c = alpha, so
    b depends on alpha_dot alone). The y balance of (11) is multiplied by
    cos g_1 so that A stays finite as the rear leg nears vertical (where the
    tail can no longer slide and the chain locks):
        cos g_1 (F_y1 + mu_bar_2 F_2 + mu_bar_3 F_3 + mu_bar_b F_zc - m y_b_dd) = 0
        sum F_i + F_zc - m z_b_dd = m g
        sum d_i cos a F_i - sum_{i>=2} d_i mu_bar_i sin a F_i - d_1 sin a F_y1
            + ((h + mu_bar_b d) sin a + (mu_bar_b h - d) cos a) F_zc - I alpha_dd = sum tau_i
    """
    alpha, alpha_dot, gamma, contact = _inputs(robot, surface, alpha, alpha_dot, gamma, in_contact, sliding)
    m, w2, l = robot.m, alpha_dot * alpha_dot, robot.l
    r = _Rows(robot, surface, alpha, gamma, contact, sliding)
    r.tail(robot, surface, sliding, w2)
    A, b, D, ca, sa = r.A, r.b, r.D, r.ca, r.sa
    co, si = r.cg[0], r.sg[0]
    d1 = robot.leg_offsets[0]
    r_y, r_z = (robot.d + d1) * ca - robot.h * sa, (robot.d + d1) * sa + robot.h * ca
    if not r.on[0]:
        status, detail = ModelStatus.INCONSISTENT, "rear toe assumed stuck but the rear leg cannot reach the ground"
    elif abs(co) < 1e-9:
        status, detail = ModelStatus.SINGULAR, "rear leg vertical: the stuck-toe chain is locked (cos gamma_1 = 0)"
    else:
        detail = r.jamming(robot, surface, sliding, (1, 2))
        status = ModelStatus.JAMMING if detail else ModelStatus.OK
    co_safe = co if abs(co) >= 1e-9 else 1e-9
    r.k[0] = l * co
    A[0, 0], A[0, 5], D[0, 0] = l * co, l * si, -1.0                           # (10)
    A[3, 0], A[3, 1], A[3, 2] = 0.0, co * r.mu_bar[1], co * r.mu_bar[2]     # y balance x cos g_1
    A[3, 4], A[3, 5] = co * r.mu_bar_b, co
    a_term = si * r_y + co * d1 * sa                                         # cos g_1 y_b_dd = a_term alpha_dd + w_term
    w_term = w2 * (-si * r_z + r_y * r_y / (l * co_safe * co_safe) + co * d1 * ca)
    A[3, 3], b[3] = -m * a_term, m * w_term
    A[5, 0], A[5, 5], D[5, 0] = d1 * ca, -d1 * sa, 1.0
    K = np.array([[0.0, 0.0, 0.0, a_term / co_safe, 0.0, 0.0], [0.0, 0.0, 0.0, r.e_y, 0.0, 0.0]])
    k0 = np.array([w_term / co_safe, -r.e_z * w2])
    return r.finish(Contact.STUCK_REAR, status, detail, K, k0, r.mu_bar_b)


SPRING_NAMES = ("alpha_dd", "F_zc", "y_t_dd")


def pair_stiffness(robot: RobotParams) -> float:
    """[N/m] a leg pair's radial stiffness: n legs of leg_stiffness side by side."""
    return robot.motors_per_pair * robot.leg_stiffness


def pair_damping(robot: RobotParams) -> float:
    """[N s/m] a leg pair's radial damping: n legs of legs.leg_damping side by side."""
    return robot.motors_per_pair * leg_model.leg_damping(robot)


def spring_force(robot: RobotParams, compression: float, rate: float = 0.0) -> float:
    """[N] the radial force C = n (k delta + c delta_dot) a pair's compressed legs carry on the ground: spring
    and damper (model/legs.py), never pulling (a leg that extends faster than its damper lets go lifts off)."""
    if not compression > 0.0:
        return 0.0
    return max(pair_stiffness(robot) * float(compression) + pair_damping(robot) * float(rate), 0.0)


def spring_loaded(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact, compression,
                  stuck_rear: bool, sliding: Sliding = OPERATING_REGION, compression_rate=None) -> Affine:
    """The tail-down body with each touching leg's spring force known: [alpha_dd, F_zc, y_t_dd](tau).

    The rigid models above let the toe forces take whatever value the rigid
    chain needs; RHex's legs are 1900 N/m springs that carry, at any instant,
    with their dampers the radial force C_i = n (k delta_i + c delta_dot_i) of
    their compression delta_i and its rate (spring_force; n motors per pair;
    compression_rate None: at rest). With C_i given (docs/CONVENTIONS.md, "Spring-loaded
    legs"), a massless leg whose round toe is
    - stuck: takes the ground force G from C_i and the hip torque tau_i,
          sin g G_z - cos g G_y = C_i,
          l_c cos g G_z + (l_c sin g + r) G_y = -tau_i,      l_c = l - r - delta_i;
    - sliding: has G on its friction cone, G_y = mu_bar_i G_z, so
          G_z = C_i / (sin g - mu_bar_i cos g),
      and its torque acts on the body only as the motor's reaction (what it
      does not balance turns the rotor and, within milliseconds, the spring).
    The body then has the tail corner on the ground, sliding with mu_bar_b:
        sum G_z + F_zc - m g = m (e_y alpha_dd - e_z alpha_dot^2)
        sum (hip_i - com) x G_i - sum tau_i + (tail - com) x (mu_bar_b, 1) F_zc = I alpha_dd
        sum G_y + mu_bar_b F_zc = m (y_t_dd - e_z alpha_dd - e_y alpha_dot^2)
    Legs not in contact carry nothing and their torque does not act (massless
    legs, as in the rigid models).
    """
    return spring_legs(robot, surface, alpha, alpha_dot, gamma, in_contact, compression, stuck_rear,
                       sliding).loaded(compression_rate)


def tail_force_per_spring(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact,
                          compression, stuck_rear: bool, sliding: Sliding = OPERATING_REGION) -> np.ndarray:
    """(3,) dF_zc/dC_i of spring_loaded (SpringLegs.tail_force_per_spring)."""
    return spring_legs(robot, surface, alpha, alpha_dot, gamma, in_contact, compression, stuck_rear,
                       sliding).tail_force_per_spring()


@dataclass(frozen=True)
class SpringLegs:
    """spring_loaded's body and legs at one state: each touching leg's ground force per unit spring force and
    per unit torque, and the body's balances; loaded() adds the legs' forces, tail_force_per_spring() says
    what each leg's force does to the tail's."""

    robot: RobotParams
    alpha_dot: float
    delta: tuple          # (3,) compressions, 0 off the ground
    on: tuple             # (3,) touching
    unit: np.ndarray      # (2, 3) G_z, G_y per unit C_i
    per_tau: np.ndarray   # (2, 3) G_z, G_y per unit tau_i (a stuck rear toe only)
    hy: np.ndarray        # (3,) the hips from the COM, horizontal
    hz: np.ndarray        # (3,) ... and vertical
    e_y: float
    e_z: float
    mu_bar_b: float
    inv: np.ndarray       # (2, 2) [alpha_dd, F_zc] from the vertical and the moment balance

    def loaded(self, compression_rate=None) -> Affine:
        """[alpha_dd, F_zc, y_t_dd](tau) with each touching pair pushing spring_force(delta_i, delta_dot_i)
        (compression_rate None: at rest)."""
        p, alpha_dot = self.robot, self.alpha_dot
        rate = (0.0,) * 3 if compression_rate is None else vector("compression_rate", compression_rate, 3).tolist()
        # delta is 0 off the ground, so those legs push nothing
        force = self.unit * np.array([spring_force(p, d, v) for d, v in zip(self.delta, rate)])
        m = p.m
        on = np.array(self.on, dtype=float)
        m0 = float(np.sum(self.hy * force[0] - self.hz * force[1]))
        mt = self.hy * self.per_tau[0] - self.hz * self.per_tau[1] - on
        rhs0 = np.array([force[0].sum() - m * GRAVITY + m * self.e_z * alpha_dot ** 2, m0])
        x0, xt = self.inv @ rhs0, self.inv @ np.vstack((self.per_tau[0], mt))
        # y_t_dd from the y balance
        y0 = (force[1].sum() + self.mu_bar_b * x0[1]) / m + self.e_z * x0[0] + self.e_y * alpha_dot ** 2
        yt = (self.per_tau[1] + self.mu_bar_b * xt[1]) / m + self.e_z * xt[0]
        return Affine(np.array([x0[0], x0[1], y0]), np.vstack((xt[0], xt[1], yt)), SPRING_NAMES)

    def tail_force_per_spring(self) -> np.ndarray:
        """(3,) dF_zc/dC_i: how much each touching pair's radial force moves the tail's normal force (0 for a
        pair off the ground); what an error in its measured compression does to that row."""
        rhs = np.vstack((self.unit[0], self.hy * self.unit[0] - self.hz * self.unit[1]))
        return (self.inv @ rhs)[1] * np.array(self.on, dtype=float)


def spring_legs(robot: RobotParams, surface: SurfaceParams, alpha, alpha_dot, gamma, in_contact, compression,
                stuck_rear: bool, sliding: Sliding = OPERATING_REGION) -> SpringLegs:
    """The geometry of spring_loaded at one state (its inputs checked)."""
    alpha, alpha_dot, gamma, contact = _inputs(robot, surface, alpha, alpha_dot, gamma, in_contact, sliding)
    on = tuple(bool(x) for x in contact.tolist())
    delta = tuple(vector("compression", np.where(contact, compression, 0.0), 3, -1.0, 1.0).tolist())
    m, I, r = robot.m, robot.I, robot.toe_radius
    ca, sa = math.cos(alpha), math.sin(alpha)
    e_y, e_z = robot.d * ca - robot.h * sa, robot.d * sa + robot.h * ca
    mu_bar_b = -surface.mu_b * sliding.tail
    unit, per_tau = np.zeros((2, 3)), np.zeros((2, 3))
    for i, g in enumerate(gamma.tolist()):
        if not on[i]:
            continue
        cg, sg = math.cos(g), math.sin(g)
        if i == 0 and stuck_rear:
            l_c = robot.l - r - delta[i]
            det = l_c + r * sg
            unit[:, i] = ((l_c * sg + r) / det, -l_c * cg / det)
            per_tau[:, i] = (-cg / det, -sg / det)
        else:
            mu_bar = -surface.mu_t * sliding.toes[i]
            gz = 1.0 / (sg - mu_bar * cg) if abs(sg - mu_bar * cg) > 1e-9 else 0.0
            unit[:, i] = (gz, mu_bar * gz)
    d_i = np.asarray(robot.leg_offsets)
    # unknowns x = [alpha_dd, F_zc]:  [m e_y, -1; I, e_y - mu_bar_b e_z] x = rhs
    a11, a12, a21, a22 = m * e_y, -1.0, I, e_y - mu_bar_b * e_z
    det = a11 * a22 - a12 * a21
    inv = np.array([[a22, -a12], [-a21, a11]]) / det
    return SpringLegs(robot, alpha_dot, delta, on, unit, per_tau, d_i * ca, d_i * sa, e_y, e_z, mu_bar_b, inv)


BUILDERS = {Contact.FREE: free_body, Contact.SLIDING: sliding_toes, Contact.STUCK_REAR: stuck_rear_toe}


def build(robot: RobotParams, surface: SurfaceParams, contact: Contact, alpha, alpha_dot, gamma, in_contact,
          sliding: Sliding = OPERATING_REGION) -> FlipModel:
    """The model of ``contact`` at this state (dispatch to the three functions above)."""
    if not isinstance(contact, Contact):
        raise ParameterError(f"input 'contact' = {contact!r} must be a Contact")
    return BUILDERS[contact](robot, surface, alpha, alpha_dot, gamma, in_contact, sliding)


def check_sliding(robot: RobotParams, model: FlipModel, alpha, alpha_dot, gamma, gamma_dot, sliding: Sliding,
                  y_t_dot: float | None = None, v_tol: float = 1e-3) -> FlipModel:
    """Mark the model INCONSISTENT when the state's velocities contradict the assumed sliding.

    Toe velocities follow from the tail's horizontal velocity y_t_dot: with
    the rear toe stuck it is implied by the kinematics; otherwise it must be
    given (it is not measured on the robot) or only the stuck case is
    checked. Speeds below v_tol [m/s] cannot contradict a direction.
    """
    if not model.ok:
        return model
    if model.contact is Contact.STUCK_REAR:
        y_t_dot = kin.tail_velocity_stuck_rear(robot, alpha, alpha_dot, gamma, gamma_dot)
    if y_t_dot is None:
        return model
    y_t_dot = check("y_t_dot", y_t_dot, -100.0, 100.0)
    problems = []
    if model.tail_contact and y_t_dot * sliding.tail < -v_tol:
        problems.append(f"tail assumed sliding {'forward' if sliding.tail > 0 else 'backward'}, "
                        f"y_t_dot = {y_t_dot:.4g} m/s")
    toe_v = kin.toe_velocities(robot, alpha, alpha_dot, gamma, gamma_dot, y_t_dot)
    first = 1 if model.contact is Contact.STUCK_REAR else 0
    for i in range(first, 3):
        if model.in_contact[i] and toe_v[i] * sliding.toes[i] < -v_tol:
            problems.append(f"{LEG_NAMES[i]} toe assumed sliding {'forward' if sliding.toes[i] > 0 else 'backward'}, "
                            f"y_dot = {toe_v[i]:.4g} m/s")
    if not problems:
        return model
    return replace(model, status=ModelStatus.INCONSISTENT, detail="; ".join(problems))
