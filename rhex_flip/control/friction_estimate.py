"""Online toe friction mu_t from the force balance of Thrust I (issue 14; the paper's Fig. 8 fit, online).

The paper fits mu_t offline to the thrust's pitch rate (Fig. 8). The rigid
model behind that fit reads the compliant robot 0.1-0.3 off even given the
true state (docs/MEASUREMENTS.md), so this fit uses the relations that hold
for RHex's spring legs, sample by sample:

- a touching leg is a massless link whose torque balances the ground force's
  moment about the hip; the torque that reaches it is the motor's less what
  turns the rotor and the toe, tau_leg = tau_motor - J_leg phi_dd
  (J_leg = reflected rotor inertia + toe mass l^2). A sliding middle or
  front toe (backward, beyond slide_sigmas of its speed estimate) has its
  ground force on the friction cone, G_y = mu_t G_z, so
      G_z (l_c cos g + mu_t (l_c sin g + r)) = -tau_leg,   l_c = l - r - delta;
- the rear toe, stuck, takes the force its torque and its spring give,
      l_c cos g G_z + (l_c sin g + r) G_y = -tau_leg,   sin g G_z - cos g G_y = n k delta,
  and sliding (either way, by its speed), G_y = -+mu_t G_z instead of the spring row;
- the tail corner carries the rest, sliding with the surface's mu_b (or at
  rest, any tangential force),
      sum G_z + F_zc = m (a_z + g),   sum G_y + G_yc = m a_y,   G_yc = -+mu_b F_zc,
  a the body's acceleration from the accelerometer (world frame).

For each mu_t of a grid, the sample's unknown rear and tail forces follow by
weighted least squares; what is left over is what that mu_t cannot explain.
The estimate minimises those residuals under a robust loss (estimate()), its
sigma is the least-squares curvature scaled by the residual per sample. The
weights (FrictionConfig's *_sigma) set only the rows' relative scale; they
were set once from the sensors and the leg model, not varied. The forces
come from the robot's constants (mass, motor model, leg stiffness): the fit is
as good as those are (docs/MEASUREMENTS.md, "Online toe friction"). Signs:
mu_t acts against each contact's sliding, as in model.dynamics.
"""
from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass

import numpy as np

from rhex_flip.model import dynamics as dyn
from rhex_flip.model import kinematics as kin
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.motor import duty_from_torque, leg_inertia, torque_from_duty
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.spec import param, validate

from .flip_types import Measurement, Phase

# Samples from a command to the period a sample measures under it: the duty computed from sample k acts from
# t_k+1 (the robot's actuation delay; the simulator's duty latch), and sample k+2 measures [t_k+1, t_k+2].
ACTUATION_DELAY = 2
CAUCHY_C = 2.385          # Cauchy loss constant of 95 % efficiency at Gaussian residuals
CHI2_1_MEDIAN = 0.4549    # median of a chi-square variable of one degree of freedom
ROBUST_ITERATIONS = 5


@dataclass(frozen=True)
class FrictionConfig:
    """The online fit's settings (defaults; not node parameters)."""

    mu_min: float = param(0.05, "smallest toe friction the fit considers", "-", 0.0, 5.0, declared=False)
    mu_max: float = param(1.5, "largest toe friction the fit considers", "-", 0.0, 5.0, lo_open=True,
                          declared=False)
    mu_step: float = param(0.01, "grid step of the fit", "-", 0.0, 1.0, lo_open=True, declared=False)
    slide_sigmas: float = param(3.0, "a toe slides when its estimated speed is beyond this many sigma", "-",
                                0.0, 100.0, lo_open=True, declared=False)
    min_samples: int = param(10, "samples before the estimate may be used", "", 1, 10000, declared=False)
    confident_sigma: float = param(0.03, "the LP uses the estimate once its 1-sigma is below this", "-",
                                   0.0, 1.0, lo_open=True, declared=False)
    force_sigma: float = param(2.0, "1-sigma of the force balances (accelerometer, leg masses)", "N", 0.0, 1e3,
                               lo_open=True, declared=False)
    torque_sigma: float = param(0.3, "1-sigma of a pair's torque on its leg (motor model, hip acceleration)",
                                "N m", 0.0, 1e3, lo_open=True, declared=False)
    compression_sigma: float = param(0.002, "1-sigma of the estimated leg compression", "m", 0.0, 1.0,
                                     lo_open=True, declared=False)

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class FrictionEstimate:
    mu_t: float          # the fit's toe friction (nan before the first sample)
    sigma: float         # its 1-sigma (inf until it can be told)
    samples: int         # samples in the fit
    confident: bool      # enough samples and sigma below confident_sigma


@dataclass(frozen=True)
class ForceSample:
    """What one control period measured, for the fit (pairs rear, middle, front)."""

    pitch: float                 # [rad] alpha
    acceleration: np.ndarray     # (3,) [m/s^2] body acceleration, world frame (REP-103), gravity removed
    gamma: np.ndarray            # (3,) [rad] toe angles
    leg_torque: np.ndarray       # (3,) [N m] pair torque on the legs over the period (motor less rotor and toe)
    in_contact: np.ndarray       # (3,) bool
    compression: np.ndarray      # (3,) [m]
    toe_speed: np.ndarray        # (3,) [m/s], + forward
    toe_speed_sigma: np.ndarray  # (3,) [m/s]
    tail_speed: float            # [m/s] the tail corner along the ground, + forward
    tail_speed_sigma: float      # [m/s]


class FrictionEstimator:
    """Keeps each Thrust I sample's residual over a mu_t grid; estimate() fits them."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, config: FrictionConfig = FrictionConfig()):
        self.robot, self.mu_b, self.cfg = robot, surface.mu_b, config
        self.grid = np.arange(config.mu_min, config.mu_max + 0.5 * config.mu_step, config.mu_step)
        self.reset()

    def reset(self) -> None:
        self.curves: list[np.ndarray] = []   # per sample: its squared weighted residual at each grid mu_t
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

    def update(self, s: ForceSample) -> bool:
        """Add one sample (if its middle and front toes slide and it constrains mu_t); True if it was used."""
        finite = np.all(np.isfinite(s.acceleration)) and np.all(np.isfinite(s.leg_torque)) and math.isfinite(s.tail_speed)
        if not finite or not self.sliding(s):
            return False
        curve = self._residuals(s)
        if curve is None:
            return False
        self.curves.append(curve)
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
        mu, sigma, h = float(self.grid[i]), math.inf, self.cfg.mu_step
        if 0 < i < self.grid.size - 1:
            c0, c1, c2 = robust[i - 1], robust[i], robust[i + 1]
            if c0 - 2.0 * c1 + c2 > 0.0:
                mu += 0.5 * h * (c0 - c2) / (c0 - 2.0 * c1 + c2)   # the parabola's vertex between grid points
            curvature = (total[i - 1] - 2.0 * total[i] + total[i + 1]) / (h * h)
            if curvature > 0.0 and n > 1:
                sigma = math.sqrt(2.0 * max(float(total[i]) / (n - 1), 1e-12) / curvature)
        confident = n >= self.cfg.min_samples and sigma <= self.cfg.confident_sigma
        return FrictionEstimate(mu, sigma, n, confident)

    def _residuals(self, s: ForceSample) -> np.ndarray | None:
        """The sample's squared weighted least-squares residual at each grid mu_t, or None if it has no
        degree of freedom left (rear toe and tail both at rest: their tangential forces explain anything).

        Unknowns [G_z1, G_y1, F_zc, G_yc]: the rear toe's and the tail corner's ground forces. A sliding rear
        toe has G_y1 = -dir mu_t G_z1, a sliding tail G_yc = -dir mu_b F_zc; a rear toe in the air none."""
        p, cfg, mu = self.robot, self.cfg, self.grid
        r, g, c = p.toe_radius, s.gamma, s.in_contact
        l_c = p.l - r - np.nan_to_num(s.compression)
        sum_z = np.zeros(mu.size)
        for i in (1, 2):
            if c[i]:
                sum_z -= s.leg_torque[i] / (l_c[i] * math.cos(g[i]) + mu * (l_c[i] * math.sin(g[i]) + r))
        wf, wt = 1.0 / cfg.force_sigma, 1.0 / cfg.torque_sigma
        wc = 1.0 / (dyn.pair_stiffness(p) * cfg.compression_sigma)
        rows = [[wf, 0.0, wf, 0.0], [0.0, wf, 0.0, wf]]                   # z and y balances
        rhs = [wf * (p.m * (s.acceleration[2] + GRAVITY) - sum_z), wf * (p.m * s.acceleration[0] - mu * sum_z)]
        rear = self.direction(s.toe_speed[0], s.toe_speed_sigma[0]) if c[0] else None
        if c[0]:
            cg, sg = math.cos(g[0]), math.sin(g[0])
            rows.append([wt * l_c[0] * cg, wt * (l_c[0] * sg + r), 0.0, 0.0])   # the rear leg's torque
            rhs.append(np.full(mu.size, -wt * s.leg_torque[0]))
            if rear == 0:                                                    # ... and its spring
                rows.append([wc * sg, -wc * cg, 0.0, 0.0])
                rhs.append(np.full(mu.size, wc * dyn.spring_force(p, np.nan_to_num(s.compression[0]))))
        a0, b = np.array(rows), np.stack(rhs, axis=1)                    # (rows, 4), (grid, rows)
        tail = self.direction(s.tail_speed, s.tail_speed_sigma)
        fixed = [[0.0, 0.0, 1.0, -tail * self.mu_b]] + ([[0.0, 0.0, 0.0, 1.0]] if tail == 0 else [])   # F_zc (, G_yc)
        if rear == 0:
            fixed += [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]         # G_z1, G_y1
        unknowns = len(fixed) + (1 if rear else 0)
        if len(rows) <= unknowns:
            return None
        a_fixed = a0 @ np.array(fixed).T                                 # (rows, k): the columns mu_t leaves alone
        if not rear:
            # a matrix the same at every mu_t: residual = |(I - A A+) b|^2, one projection for the grid
            q = np.eye(len(rows)) - a_fixed @ np.linalg.pinv(a_fixed)
            return np.einsum("gi,ij,gj->g", b, q, b)
        # a sliding rear toe: G_y1 = -rear mu_t G_z1, a column per grid point
        col = a0[:, 0][None, :] - rear * mu[:, None] * a0[:, 1][None, :]   # (grid, rows)
        a = np.concatenate((col[:, :, None], np.broadcast_to(a_fixed, (mu.size,) + a_fixed.shape)), axis=2)
        x = np.linalg.solve(np.einsum("gnk,gnl->gkl", a, a), np.einsum("gnk,gn->gk", a, b)[:, :, None])[:, :, 0]
        e = np.einsum("gnk,gk->gn", a, x) - b
        return np.einsum("gn,gn->g", e, e)


def force_sample(robot: RobotParams, m: Measurement, hip_speed6_before, motor_torque6, dt: float) -> ForceSample:
    """A ForceSample from one period's measurement m: the motor torque that acted over the period and the hip
    speeds at its start give the pair torques on the legs.

    The toe speed's sigma grows by what the contact detector's extrapolation of the encoders' period-mean
    speed to the sample's time adds (half the change since the last sample, on the toe's lever
    l_c / sin g + r): static toes under a hip that accelerates read up to ~3 of the detector's sigma off.
    The tail corner's speed is the body's, y_t' = y_b' + e_z alpha', e_z its height below the COM.
    """
    change6 = np.asarray(m.hip_speed, float) - np.asarray(hip_speed6_before, float)
    leg6 = np.asarray(motor_torque6, float) - leg_inertia(robot) * change6 / dt
    gamma = kin.toe_angles(m.pitch, m.pair_angle())
    compression = np.asarray(m.compression, float)
    l_c = robot.l - robot.toe_radius - compression
    with np.errstate(divide="ignore", invalid="ignore"):
        lever = np.abs(l_c / np.sin(gamma)) + robot.toe_radius
    sigma = np.hypot(np.asarray(m.toe_speed_sigma, float), 0.5 * np.abs(kin.pair_mean(change6)) * lever)
    _, e_z = kin.com_from_tail(robot, m.pitch)
    return ForceSample(m.pitch, np.asarray(m.acceleration, float), gamma, leg6.reshape(3, 2).sum(1),
                       np.asarray(m.in_contact, bool), compression, np.asarray(m.toe_speed, float), sigma,
                       float(m.velocity[0] + e_z * m.pitch_rate), float(m.velocity_sigma))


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
    at the speeds and battery voltage the sample measured."""

    def __init__(self, robot: RobotParams, surface: SurfaceParams, config: FrictionConfig = FrictionConfig()):
        self.robot = robot
        self.fit = FrictionEstimator(robot, surface, config)
        self._commands: deque[_Command] = deque(maxlen=ACTUATION_DELAY)
        self._last: Measurement | None = None

    def record(self, m: Measurement, phase: Phase, motor_torque) -> None:
        p, last = self.robot, self._last
        if (len(self._commands) == ACTUATION_DELAY and self._commands[0].phase == Phase.THRUST_I
                and last is not None and m.t > last.t and m.acceleration is not None and m.toe_speed is not None
                and m.velocity is not None):
            cmd = self._commands[0]
            duty = np.clip(duty_from_torque(p, cmd.motor_torque, cmd.hip_speed, cmd.battery_voltage), -1.0, 1.0)
            acted = torque_from_duty(p, duty, m.hip_speed, m.battery_voltage)
            self.fit.update(force_sample(p, m, last.hip_speed, acted, m.t - last.t))
        self._commands.append(_Command(phase, np.array(motor_torque, dtype=float), np.array(m.hip_speed, dtype=float),
                                       float(m.battery_voltage)))
        self._last = m

    def estimate(self) -> FrictionEstimate:
        return self.fit.estimate()
