"""Online toe friction mu_t from the force balance of Thrust I (issue 14; the paper's Fig. 8 fit, online).

The paper fits mu_t offline to the thrust's pitch rate (Fig. 8). The rigid
model behind that fit reads the compliant robot 0.1-0.3 off even given the
true state (docs/MEASUREMENTS.md), so this fit uses the relations that hold
for RHex's spring legs (model/legs.py: a toe point mass on a damped radial
spring), sample by sample, with the ground forces of the touching toes and
the tail corner as unknowns:

- each touching leg is a massless link between its motor and its toe's
  point mass: the ground force's moment about the hip balances the torque
  that reaches the link, the motor's less what turns the rotor,
  tau_leg = tau_motor - J_rotor phi_dd, and what the toe's weight and its
  acceleration along the ground (a_toe) take,
      l_c cos g G_z + (l_c sin g + r) G_y = -tau_leg + n m_toe (l - delta) (cos g g + sin g a_toe),
  l_c = l - r - delta (the toe sphere's centre);
- a sliding middle or front toe (backward, beyond slide_sigmas of its speed
  estimate) has its ground force on the friction cone, G_y = mu_t G_z;
- the rear toe, stuck, pushes with what its spring and damper carry,
      sin g G_z - cos g G_y = n (k delta + c delta_dot),
  and sliding (either way, by its speed), G_y = -+mu_t G_z instead;
- the robot's momentum: the body (accelerometer) and the toes (their point
  masses m_toe, on the ground: no vertical acceleration, and along it the
  rate of their estimated slide speed) take the ground forces,
      sum G_z + F_zc = m (a_z + g) - m_toe a_z (per touching toe),
      sum G_y + G_yc = m a_y + m_toe (a_toe - a_y) (per touching toe),
  the tail corner sliding with the surface's mu_b (G_yc = -+mu_b F_zc) or at
  rest (any G_yc).

For each mu_t of a grid, the sample's unknown forces follow by weighted least
squares; what is left over is what that mu_t cannot explain. The estimate
minimises those residuals under a robust loss (estimate()), its sigma is the
least-squares curvature scaled by the residual per sample. Each row's weight
is the RMS error of that row measured against the simulator's own contact
forces (bench/friction_rows.py; FrictionConfig): the sliding legs' torques,
whose hips accelerate by hundreds of rad/s^2 within a period while the
encoders give period means, are a tenth as sure as the stuck rear leg's. The
forces come from the robot's constants (mass, motor model, legs): the fit is
as good as those are (docs/MEASUREMENTS.md, "Online toe friction"). Signs:
mu_t acts against each contact's sliding, as in model.dynamics.
"""
from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model import legs
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.motor import duty_from_torque, rotor_armature, torque_from_duty
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.spec import param, validate

from .flip_types import Measurement, Phase, compression_rate

# Samples from a command to the period a sample measures under it: the duty computed from sample k acts from
# t_k+1 (the robot's actuation delay; the simulator's duty latch), and sample k+2 measures [t_k+1, t_k+2].
ACTUATION_DELAY = 2
CAUCHY_C = 2.385          # Cauchy loss constant of 95 % efficiency at Gaussian residuals
CHI2_1_MEDIAN = 0.4549    # median of a chi-square variable of one degree of freedom
ROBUST_ITERATIONS = 5


@dataclass(frozen=True)
class FrictionConfig:
    """The online fit's settings (defaults; not node parameters but for the constants' sigmas)."""

    mu_min: float = param(0.05, "smallest toe friction the fit considers", "-", 0.0, 5.0, declared=False)
    mu_max: float = param(1.5, "largest toe friction the fit considers", "-", 0.0, 5.0, lo_open=True,
                          declared=False)
    mu_step: float = param(0.01, "grid step of the fit", "-", 0.0, 1.0, lo_open=True, declared=False)
    slide_sigmas: float = param(3.0, "a toe slides when its estimated speed is beyond this many sigma", "-",
                                0.0, 100.0, lo_open=True, declared=False)
    min_samples: int = param(10, "samples before the estimate may be used", "", 1, 10000, declared=False)
    confident_sigma: float = param(0.03, "the LP uses the estimate once its 1-sigma is below this", "-",
                                   0.0, 1.0, lo_open=True, declared=False)
    # Each row's 1-sigma: its RMS error against MuJoCo's period-mean contact forces, closed loop, linoleum,
    # carpet, asphalt and packed dirt, seeds 1-3, Thrust I samples (`friction_rows --seeds 3`, MEASUREMENTS).
    vertical_sigma: float = param(8.5, "1-sigma of the vertical force balance (accelerometer, leg masses)", "N",
                                  0.0, 1e3, lo_open=True, declared=False)
    horizontal_sigma: float = param(4.6, "1-sigma of the horizontal force balance", "N", 0.0, 1e3, lo_open=True,
                                    declared=False)
    rear_torque_sigma: float = param(0.20, "1-sigma of the rear pair's torque on its legs (motor model)",
                                     "N m", 0.0, 1e3, lo_open=True, declared=False)
    slide_torque_sigma: float = param(2.0, "1-sigma of a sliding pair's torque on its legs (motor model, hip "
                                      "acceleration from period-mean encoder speeds)", "N m", 0.0, 1e3,
                                      lo_open=True, declared=False)
    spring_sigma: float = param(1.9, "1-sigma of the stuck rear pair's spring and damper force (estimated "
                                "compression and its rate)", "N", 0.0, 1e3, lo_open=True, declared=False)
    # What the robot's constants are known to (thrust_optimizer's friction_*_sigma): an error in one biases
    # every sample alike, which the residuals' spread cannot show. Relative 1-sigma; the defaults are the
    # unknown-plant sweep's uniform ranges (trial/random_plants.py, issue 14: mass +-10 %, armature
    # resistance +-20 %, leg stiffness +-30 %) as half-width / sqrt(3).
    mass_sigma: float = param(0.1 / math.sqrt(3.0), "relative 1-sigma of the robot's mass", "-", 0.0, 1.0,
                              declared=False)
    resistance_sigma: float = param(0.2 / math.sqrt(3.0), "relative 1-sigma of the motors' armature resistance "
                                    "(winding temperature)", "-", 0.0, 1.0, declared=False)
    stiffness_sigma: float = param(0.3 / math.sqrt(3.0), "relative 1-sigma of the legs' radial stiffness (and "
                                   "with it their damping)", "-", 0.0, 1.0, declared=False)

    def constant_errors(self) -> dict[str, float]:
        """RobotParams field -> relative 1-sigma, for the constants the fit's sigma accounts for."""
        errors = {"m": self.mass_sigma, "r_a": self.resistance_sigma, "leg_stiffness": self.stiffness_sigma}
        return {k: v for k, v in errors.items() if v > 0.0}

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class FrictionEstimate:
    mu_t: float          # the fit's toe friction (nan before the first sample)
    sigma: float         # its 1-sigma (inf until it can be told): the noise's and the constants' in quadrature
    samples: int         # samples in the fit
    confident: bool      # enough samples and sigma below confident_sigma
    constants_sigma: float = 0.0   # the constants' part of sigma


@dataclass(frozen=True)
class ForceSample:
    """What one control period measured, for the fit (pairs rear, middle, front)."""

    pitch: float                 # [rad] alpha
    acceleration: np.ndarray     # (3,) [m/s^2] body acceleration, world frame (REP-103), gravity removed
    gamma: np.ndarray            # (3,) [rad] toe angles
    leg_torque: np.ndarray       # (3,) [N m] pair torque on the legs over the period (the motors' less the rotors')
    in_contact: np.ndarray       # (3,) bool
    compression: np.ndarray      # (3,) [m]
    toe_speed: np.ndarray        # (3,) [m/s], + forward
    toe_speed_sigma: np.ndarray  # (3,) [m/s]
    tail_speed: float            # [m/s] the tail corner along the ground, + forward
    tail_speed_sigma: float      # [m/s]
    compression_rate: np.ndarray = field(default_factory=lambda: np.zeros(3))     # (3,) [m/s]
    toe_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))     # (3,) [m/s^2] along the ground
    t: float = math.nan          # [s] the sample's time


class FrictionEstimator:
    """Keeps each Thrust I sample's residual over a mu_t grid; estimate() fits them.

    Beside the robot's constants the residuals are also kept for each constant of
    FrictionConfig.constant_errors one sigma off either way (`variants`): the larger shift of those two
    least-squares fits is the constant's share of the estimate's error (the fit answers a stronger motor
    more than a weaker one), added to the noise's sigma in quadrature."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, config: FrictionConfig = FrictionConfig()):
        self.robot, self.mu_b, self.cfg = robot, surface.mu_b, config
        self.grid = np.arange(config.mu_min, config.mu_max + 0.5 * config.mu_step, config.mu_step)
        self._mu2 = self.grid * self.grid
        self._toe_mass = robot.motors_per_pair * legs.leg_masses(robot)[1]     # [kg] a pair's toes
        self.variants = {(name, sign): replace(robot, **{name: getattr(robot, name) * (1.0 + sign * e)})
                         for name, e in config.constant_errors().items() for sign in (1, -1)}
        self.reset()

    def reset(self) -> None:
        self.curves: list[np.ndarray] = []   # per sample: its squared weighted residual at each grid mu_t
        self.used: list[ForceSample] = []    # ... and the sample (bench/friction_rows.py checks the rows on them)
        self.variant_totals = np.zeros((len(self.variants), self.grid.size))   # the variants' summed residuals
        self._estimate: FrictionEstimate | None = None   # estimate() of these curves (a control cycle asks twice)

    @property
    def samples(self) -> int:
        return len(self.curves)

    def direction(self, speed: float, sigma: float) -> int:
        """+1 sliding forward, -1 backward, 0 at rest: beyond slide_sigmas of the speed's sigma or not."""
        k = self.cfg.slide_sigmas * sigma
        return 1 if speed > k else -1 if speed < -k else 0

    def sliding(self, s: ForceSample) -> bool:
        """Every touching middle and front toe slides backward (and one touches)."""
        touching = [i for i in (1, 2) if s.in_contact[i]]
        return bool(touching) and all(self.direction(s.toe_speed[i], s.toe_speed_sigma[i]) < 0 for i in touching)

    def update(self, s: ForceSample, variant_torque: dict[tuple[str, int], np.ndarray] | None = None) -> bool:
        """Add one sample (if its middle and front toes slide and it constrains mu_t); True if it was used.
        variant_torque: per variant whose motor model differs, the pair torques on the legs under it (else
        the sample's)."""
        finite = np.all(np.isfinite(s.acceleration)) and np.all(np.isfinite(s.leg_torque)) and math.isfinite(s.tail_speed)
        if not finite or not self.sliding(s):
            return False
        curves = self._residuals(s, variant_torque)
        if curves is None:
            return False
        self.curves.append(curves[0])
        self.variant_totals += curves[1:]
        self.used.append(s)
        self._estimate = None
        return True

    def estimate(self) -> FrictionEstimate:
        """The mu_t that explains the samples best, robustly: Cauchy's loss log(1 + r / (c^2 s^2)) with
        c = 2.385 (95 % efficiency under Gaussian residuals), s^2 the residuals' scale from their median at the
        least-squares fit; a sample the model does not describe (a toe off the ground for a period, a static
        toe read as sliding) counts logarithmically, not quadratically. Its sigma: the least-squares
        curvature scaled by the residual per sample."""
        if self._estimate is None:
            self._estimate = self._fit()
        return self._estimate

    def _fit(self) -> FrictionEstimate:
        n = self.samples
        if n == 0:
            return FrictionEstimate(math.nan, math.inf, 0, False)
        r = np.array(self.curves)
        total = r.sum(axis=0)
        i = int(np.argmin(total))
        robust = total
        for _ in range(ROBUST_ITERATIONS):
            scale = max(statistics.median(r[:, i].tolist()) / CHI2_1_MEDIAN, 1e-12)
            robust = np.log1p(r / (CAUCHY_C * CAUCHY_C * scale)).sum(axis=0)
            previous, i = i, int(np.argmin(robust))
            if i == previous:
                break
        mu, sigma = self._vertex(robust, i), math.inf
        if 0 < i < self.grid.size - 1:
            curvature = (total[i - 1] - 2.0 * total[i] + total[i + 1]) / (self.cfg.mu_step ** 2)
            if curvature > 0.0 and n > 1:
                sigma = math.sqrt(2.0 * max(float(total[i]) / (n - 1), 1e-12) / curvature)
        least_squares = self._vertex(total, int(np.argmin(total)))
        shifts = {}
        for (name, _), t in zip(self.variants, self.variant_totals):
            shifts[name] = max(shifts.get(name, 0.0), abs(self._vertex(t, int(np.argmin(t))) - least_squares))
        constants = math.sqrt(sum(d * d for d in shifts.values()))
        sigma = math.hypot(sigma, constants)
        confident = n >= self.cfg.min_samples and sigma <= self.cfg.confident_sigma
        return FrictionEstimate(mu, sigma, n, confident, constants)

    def _vertex(self, cost: np.ndarray, i: int) -> float:
        """The minimum of cost near grid point i: the parabola's vertex through i and its neighbours."""
        mu = float(self.grid[i])
        if 0 < i < self.grid.size - 1:
            c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
            if c0 - 2.0 * c1 + c2 > 0.0:
                mu += 0.5 * self.cfg.mu_step * (c0 - c2) / (c0 - 2.0 * c1 + c2)
        return mu

    def rows(self, s: ForceSample, variant_torque: dict[tuple[str, int], np.ndarray] | None = None) -> "_Rows":
        """The sample's rows: what each measures (the balances with the toes' masses, the legs' torques, the
        stuck rear leg's spring and damper), as each variant measures it, its weight, and the geometry of the
        unknown forces."""
        p, cfg = self.robot, self.cfg
        c = np.asarray(s.in_contact, dtype=bool)
        compression = np.where(np.isfinite(s.compression), s.compression, 0.0)
        rear = self.direction(s.toe_speed[0], s.toe_speed_sigma[0]) if c[0] else None
        sigma = {"z": cfg.vertical_sigma, "y": cfg.horizontal_sigma}
        for i in np.flatnonzero(c):
            sigma[f"tau{i}"] = cfg.rear_torque_sigma if i == 0 else cfg.slide_torque_sigma
        if rear == 0:
            sigma["spring"] = cfg.spring_sigma
        measured = self._measured(s, c, compression, rear == 0, variant_torque or {})
        return _Rows(tuple(sigma), np.array(list(sigma.values())), measured[0],
                     p.l - p.toe_radius - compression, np.asarray(s.gamma, dtype=float), p.toe_radius, c, rear,
                     self.direction(s.tail_speed, s.tail_speed_sigma), measured[1:])

    def _measured(self, s: ForceSample, c: np.ndarray, compression: np.ndarray, rear_stuck: bool,
                  variant_torque: dict[tuple[str, int], np.ndarray]) -> np.ndarray:
        """What rows() measures, in its order, (1 + variants, rows): with the fit's constants, then with
        each variant's (and its pair torques on the legs, where variant_torque gives them)."""
        robots = [self.robot, *self.variants.values()]
        torques = np.array([s.leg_torque] + [variant_torque.get(name, s.leg_torque) for name in self.variants])
        a, m_toe = s.acceleration, self._toe_mass
        a_toe = np.where(c, s.toe_acceleration, 0.0)
        if rear_stuck:
            a_toe[0] = 0.0
        mass = np.array([p.m for p in robots])
        out = [mass * (a[2] + GRAVITY) - m_toe * a[2] * c.sum(),
               mass * a[0] + m_toe * float(np.sum(np.where(c, a_toe - a[0], 0.0)))]
        # the toes' point masses on the ground: what their weight and their acceleration along it take of
        # the leg's torque, m_toe r x (a_toe - g), r from the hip to the toe mass at l - delta (the
        # variants' geometry is the fit's)
        reach = self.robot.l - compression
        toe_moment = m_toe * reach * (np.cos(s.gamma) * GRAVITY + np.sin(s.gamma) * a_toe)
        out += [-torques[:, i] + toe_moment[i] for i in np.flatnonzero(c)]
        if rear_stuck:
            out.append(np.array([dyn.spring_force(p, compression[0], s.compression_rate[0]) for p in robots]))
        return np.array(out, dtype=float).T

    def row_errors(self, s: ForceSample, g_z, g_y, f_zc: float, g_yc: float) -> dict[str, float]:
        """Each row's measured value less what the given ground forces (per pair (3,), and the tail's) make of
        it: the rows' errors when those are the true forces (bench/friction_rows.py)."""
        rows = self.rows(s)
        predicted = np.zeros(len(rows.names))
        for i in np.flatnonzero(rows.touching):
            predicted += g_z[i] * rows.toe(i, 1.0, 0.0)[0] + g_y[i] * rows.toe(i, 0.0, 1.0)[0]
        predicted += f_zc * rows.unit("z") + g_yc * rows.unit("y")
        return dict(zip(rows.names, (rows.measured - predicted).tolist()))

    def _residuals(self, s: ForceSample,
                   variant_torque: dict[tuple[str, int], np.ndarray] | None = None) -> np.ndarray | None:
        """The sample's squared weighted least-squares residual at each grid mu_t, (1 + variants, grid): as
        measured, then as each variant measures it (the rows' geometry is the same); or None if it has no
        degree of freedom left (rear toe and tail both at rest: their tangential forces explain anything).

        Unknowns: the touching toes' and the tail corner's ground forces, each a column of the rows that is
        A0 + mu_t A1. The columns free of mu_t (a stuck rear toe's G_z1, G_y1; the tail's) are projected out
        once; the rest (a sliding toe's normal force, its friction on the cone) are solved per grid point in
        closed form."""
        mu, mu2 = self.grid, self._mu2
        rows = self.rows(s, variant_torque)
        w = 1.0 / rows.sigma
        b = w * np.vstack((rows.measured, rows.variant_measured))           # (1 + variants, rows)
        fixed = [rows.unit("z") - rows.tail * self.mu_b * rows.unit("y")]   # the tail: G_yc = -+mu_b F_zc
        if rows.tail == 0:
            fixed.append(rows.unit("y"))                                     # ... or at rest, any G_yc
        varying = []
        if rows.rear == 0:
            fixed += [rows.toe(0, 1.0, 0.0)[0], rows.toe(0, 0.0, 1.0)[0]]   # G_z1 and G_y1, each free
        elif rows.rear is not None:
            varying.append(rows.toe(0, 1.0, 0.0, -float(rows.rear)))        # G_y1 = -+mu_t G_z1
        for i in (1, 2):
            if rows.touching[i]:
                varying.append(rows.toe(i, 1.0, 0.0, 1.0))                  # sliding backward: G_y = +mu_t G_z
        if len(rows.names) <= len(fixed) + len(varying):
            return None
        basis, _ = np.linalg.qr(np.array(fixed).T * w[:, None])             # the mu_t-free forces' span
        project = lambda x: x - basis @ (basis.T @ x)                        # noqa: E731 - what they cannot explain
        base = np.einsum("vr,vr->v", b, b - (b @ basis) @ basis.T)[:, None]   # (1 + variants, 1)
        if not varying:
            return np.repeat(base, mu.size, axis=1)
        b0 = np.array([project(w * c0) for c0, _ in varying])               # (k, rows)
        b1 = np.array([project(w * c1) for _, c1 in varying])
        # normal equations per grid point: N(mu) x = v(mu), N = B^T B with B = b0 + mu b1 (projected)
        n0, n1, n2 = b0 @ b0.T, b0 @ b1.T + b1 @ b0.T, b1 @ b1.T
        v0, v1 = b @ b0.T, b @ b1.T                                          # (1 + variants, k)
        if len(varying) == 1:
            v = v0[:, :1] + mu * v1[:, :1]
            explained = v * v / np.maximum(n0[0, 0] + mu * n1[0, 0] + mu2 * n2[0, 0], 1e-300)
        elif len(varying) == 2:
            a11, a12, a22 = (n0[i, j] + mu * n1[i, j] + mu2 * n2[i, j] for i, j in ((0, 0), (0, 1), (1, 1)))
            x1, x2 = v0[:, :1] + mu * v1[:, :1], v0[:, 1:2] + mu * v1[:, 1:2]
            det = np.maximum(a11 * a22 - a12 * a12, 1e-300)
            explained = (a22 * x1 * x1 - 2.0 * a12 * x1 * x2 + a11 * x2 * x2) / det
        else:
            nm = n0[None] + mu[:, None, None] * n1[None] + mu2[:, None, None] * n2[None]   # (grid, k, k)
            v = v0[:, None, :] + mu[None, :, None] * v1[:, None, :]                     # (1 + variants, grid, k)
            solved = np.linalg.solve(nm[None], v[..., None])[..., 0]
            explained = np.einsum("vgk,vgk->vg", v, solved)
        return np.maximum(base - explained, 0.0)


@dataclass(frozen=True)
class _Rows:
    """One sample's rows (FrictionEstimator.rows): names, 1-sigma, measured value; the unknowns' geometry."""

    names: tuple[str, ...]   # "z", "y" (balances), "tau<i>" per touching pair, "spring" for a stuck rear toe
    sigma: np.ndarray
    measured: np.ndarray
    l_c: np.ndarray          # (3,) [m] hip to toe-sphere centre
    gamma: np.ndarray        # (3,) [rad] toe angles
    r: float                 # [m] toe radius
    touching: np.ndarray     # (3,) bool
    rear: int | None         # the rear toe's slide direction (0: stuck), None when it does not touch
    tail: int                # the tail corner's slide direction (0: at rest)
    variant_measured: np.ndarray   # (variants, rows): measured as each FrictionEstimator.variants measures it

    def unit(self, name: str) -> np.ndarray:
        return np.eye(len(self.names))[self.names.index(name)]

    def toe(self, i: int, g_z: float, g_y: float, g_y_mu: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """What a ground force on pair i's toe adds to the rows, per unit of its unknown: G_z = g_z, G_y =
        g_y + mu_t g_y_mu; (the part free of mu_t, the part times mu_t)."""
        c0, c1 = np.zeros(len(self.names)), np.zeros(len(self.names))
        cg, sg = math.cos(self.gamma[i]), math.sin(self.gamma[i])
        lever_y = self.l_c[i] * sg + self.r
        c0[self.names.index("z")] = g_z
        c0[self.names.index("y")], c1[self.names.index("y")] = g_y, g_y_mu
        tau = self.names.index(f"tau{i}")
        c0[tau], c1[tau] = self.l_c[i] * cg * g_z + lever_y * g_y, lever_y * g_y_mu
        if i == 0 and "spring" in self.names:
            c0[self.names.index("spring")] = sg * g_z - cg * g_y
        return c0, c1


def force_sample(robot: RobotParams, m: Measurement, before: Measurement, motor_torque6,
                 earlier: Measurement | None = None) -> ForceSample:
    """A ForceSample from one period's measurement m: the motor torque that acted over the period and the hip
    speeds at its start (`before`, the previous sample) give the pair torques on the legs; the compression
    rate is that of the last period, the toes' acceleration that over the last two (from `earlier`, the
    sample before `before`, if given): the one-period difference of the detector's toe speed measured twice
    the two-period one's error against the simulated toes (docs/MEASUREMENTS.md).

    The toe speed's sigma grows by what the contact detector's extrapolation of the encoders' period-mean
    speed to the sample's time adds (half the change since the last sample, on the toe's lever
    l_c / sin g + r): static toes under a hip that accelerates read up to ~3 of the detector's sigma off.
    The tail corner's speed is the body's, y_t' = y_b' + e_z alpha', e_z its height below the COM.
    """
    dt = m.t - before.t
    change6 = np.asarray(m.hip_speed, float) - np.asarray(before.hip_speed, float)
    leg6 = np.asarray(motor_torque6, float) - rotor_armature(robot) * change6 / dt
    gamma = kin.toe_angles(m.pitch, m.pair_angle())
    compression = np.asarray(m.compression, float)
    l_c = robot.l - robot.toe_radius - compression
    with np.errstate(divide="ignore", invalid="ignore"):
        lever = np.abs(l_c / np.sin(gamma)) + robot.toe_radius
    sigma = np.hypot(np.asarray(m.toe_speed_sigma, float), 0.5 * np.abs(kin.pair_mean(change6)) * lever)
    _, e_z = kin.com_from_tail(robot, m.pitch)
    rate = compression_rate(m, before)
    first = earlier if earlier is not None and earlier.toe_speed is not None and m.t > earlier.t else before
    toe_acc = (np.asarray(m.toe_speed, float) - np.asarray(first.toe_speed, float)) / (m.t - first.t) \
        if first.toe_speed is not None else np.zeros(3)
    return ForceSample(m.pitch, np.asarray(m.acceleration, float), gamma, leg6.reshape(3, 2).sum(1),
                       np.asarray(m.in_contact, bool), compression, np.asarray(m.toe_speed, float), sigma,
                       float(m.velocity[0] + e_z * m.pitch_rate), float(m.velocity_sigma),
                       rate, np.nan_to_num(toe_acc), float(m.t))


@dataclass(frozen=True)
class _Command:
    phase: Phase
    motor_torque: np.ndarray   # (6,) [N m] what the machine sent
    hip_speed: np.ndarray      # (6,) [rad/s] and the speeds and battery the duty mapper turned it into duty with
    battery_voltage: float


class OnlineFriction:
    """The fit fed by the control loop: each cycle's measurement and the torque the machine commanded for it.

    A sample enters the fit when the command it measured (ACTUATION_DELAY cycles back) was Thrust I's; the
    torque that acted is that command through the duty mapper's eq. (17), clipped, and the motor model (14)
    at the speeds and battery voltage the sample measured (for the resistance variant, through its
    motor model)."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, config: FrictionConfig = FrictionConfig()):
        self.robot = robot
        self.fit = FrictionEstimator(robot, surface, config)
        self._commands: deque[_Command] = deque(maxlen=ACTUATION_DELAY)
        self._previous: deque[Measurement] = deque(maxlen=2)   # the last two measurements, newest last

    def record(self, m: Measurement, phase: Phase, motor_torque) -> None:
        p = self.robot
        last = self._previous[-1] if self._previous else None
        if (len(self._commands) == ACTUATION_DELAY and self._commands[0].phase == Phase.THRUST_I
                and last is not None and m.t > last.t and m.acceleration is not None and m.toe_speed is not None
                and m.velocity is not None):
            cmd = self._commands[0]
            duty = np.clip(duty_from_torque(p, cmd.motor_torque, cmd.hip_speed, cmd.battery_voltage), -1.0, 1.0)
            acted = torque_from_duty(p, duty, m.hip_speed, m.battery_voltage)
            earlier = self._previous[0] if len(self._previous) == 2 else None
            s = force_sample(p, m, last, acted, earlier)
            # the same duty through a variant's motor model (only a resistance variant's differs)
            variant_torque = {name: s.leg_torque + (torque_from_duty(v, duty, m.hip_speed, m.battery_voltage)
                                                    - acted).reshape(3, 2).sum(1)
                              for name, v in self.fit.variants.items() if name[0] == "r_a"}
            self.fit.update(s, variant_torque)
        self._commands.append(_Command(phase, np.array(motor_torque, dtype=float), np.array(m.hip_speed, dtype=float),
                                       float(m.battery_voltage)))
        self._previous.append(m)

    def estimate(self) -> FrictionEstimate:
        return self.fit.estimate()
