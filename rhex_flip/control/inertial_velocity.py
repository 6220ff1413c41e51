"""Body velocity from the accelerometer, integrated from the last rest (no GPS, no vision).

RHex measures no body velocity (paper Sec. V-C). Over a flip's short thrust
(~0.5 s) the accelerometer, integrated from rest, gives it to a few cm/s:
v(t) = integral (R(q) f - g_rest) dt, with f the specific force in base_link
and g_rest the world-frame specific force measured while at rest, so that a
constant bias seen at rest (tilt alignment, scale) cancels. The velocity is
held at zero while the robot rests (a zero-velocity update).

The 1-sigma error per world axis grows with the time since rest from the
sensor's data-sheet figures (robot.yaml): white noise n_a sqrt(t/2), the bias
walk w t^1.5 / sqrt(3), the body-frame bias b rotated away from its rest
attitude (b |delta theta| integrated), and the attitude error the gyro
accumulates (g sigma_theta integrated, sigma_theta = n_g sqrt(t/2) + w_g t).
Bias-like terms add linearly (they are correlated over the thrust), white
noise in quadrature.

A lost sample (a gap of more than one period between stamps) took its
period's velocity change with it. Integrating the next sample over the whole
gap, as if the acceleration had been that sample's throughout, is off by the
change across the gap: on a thrust's ramping acceleration, 10 % of samples
lost tripled the integral's error (docs/MEASUREMENTS.md, "A lost IMU
sample"). The lost period is bridged with the mean of the samples either
side instead (linear interpolation). Its error, added to the sigma, has two
parts: the samples' recent departure from the mean of their neighbours (their
second difference), and a change between the two sides at an unknown time
within the gap (uniform: the change / sqrt(12)). An impulse wholly inside a
lost period stays unseen; only another sensor could tell.
"""
from __future__ import annotations

import math

import numpy as np

from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import RobotParams

from . import quaternion as quat
from .sample_period import SamplePeriod

REST_FILTER_TIME = 0.1   # [s] time constant of the at-rest mean of the specific force
CURVATURE_SAMPLES = 10   # [samples] memory of the second differences' mean square (20 ms at 500 Hz)


class InertialVelocity:
    """Call update() once per IMU sample; velocity is the COM's, world frame (REP-103) [m/s]."""

    def __init__(self, robot: RobotParams):
        self.robot = robot
        self.g_rest = np.array([0.0, 0.0, GRAVITY])
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)   # [m/s^2] the last sample's, world frame
        self.sigma = 0.0           # [m/s] 1-sigma per world axis
        self.moving_for = 0.0      # [s] since the last rest
        self._q_rest = None
        self._bias_like = 0.0      # [m/s] linear sum of the bias-like error terms
        self._attitude_sigma = 0.0  # [rad]
        self.stream = SamplePeriod()
        self._gap_var = 0.0        # [(m/s)^2] the bridged periods' error variance since the last rest
        self._recent = []          # the last two samples' world acceleration [m/s^2] at one period's spacing
        self._curvature_ms = np.zeros(3)  # [(m/s^2)^2] mean square of their second difference, per axis

    def reset(self) -> None:
        """Forget the velocity (e.g. after a time jump): zero until the next rest refreshes it."""
        self.velocity[:] = 0.0
        self.moving_for, self._bias_like, self._attitude_sigma, self._gap_var = 0.0, 0.0, 0.0, 0.0

    def update(self, q, specific_force, dt: float, at_rest: bool,
               attitude_sigma: float | None = None) -> tuple[np.ndarray, float]:
        """One sample: attitude q (base_link -> world), specific force [m/s^2] in base_link, and the
        attitude's 1-sigma [rad] from its estimator (None: the gyro's white noise and bias walk alone)."""
        f_world = quat.rotate(q, specific_force)
        previous = self.acceleration
        self.acceleration = np.asarray(f_world, dtype=float) - self.g_rest
        lost_time = self._track_period(dt)
        if at_rest:
            k = dt / (REST_FILTER_TIME + dt)
            self.g_rest += k * (f_world - self.g_rest)
            self._q_rest = np.asarray(q, dtype=float).copy()
            self.reset()
            self.sigma = 0.0
            return self.velocity.copy(), self.sigma
        p = self.robot
        if lost_time > 0.0:
            self.velocity += 0.5 * (previous + self.acceleration) * lost_time + self.acceleration * (dt - lost_time)
            # a lost sample lies off its neighbours' mean by their recent curvature, and by where in the gap
            # a change between them happened (uniform: a step's sd is |change| / sqrt(12))
            change = self.acceleration - previous
            self._gap_var += float(np.max(self._curvature_ms + change * change / 12.0)) * lost_time ** 2
        else:
            self.velocity += self.acceleration * dt
        self.moving_for += dt
        t = self.moving_for
        turned = _angle_between(self._q_rest, q) if self._q_rest is not None else 0.0
        if attitude_sigma is not None and math.isfinite(attitude_sigma):
            self._attitude_sigma = attitude_sigma
        else:
            self._attitude_sigma = p.gyro_noise_density * math.sqrt(t / 2.0) + p.gyro_bias_walk * t
        self._bias_like += (p.accel_bias_sigma * turned + GRAVITY * self._attitude_sigma) * dt
        drift = p.accel_bias_walk * t ** 1.5 / math.sqrt(3.0)
        self.sigma = math.sqrt((p.accel_noise_density * math.sqrt(t / 2.0)) ** 2 + (self._bias_like + drift) ** 2
                               + self._gap_var)
        return self.velocity.copy(), self.sigma

    def _track_period(self, dt: float) -> float:
        """Track the sample period and the second differences of regularly spaced samples; return the
        time [s] of the samples lost before this one (0 when it follows the last by one period)."""
        if self.stream.update(dt):
            self._recent = [self.acceleration.copy()]
            return dt - self.stream.period
        self._recent.append(self.acceleration.copy())
        if len(self._recent) == 3:
            a0, a1, a2 = self._recent
            r = a1 - 0.5 * (a0 + a2)
            self._curvature_ms += (r * r - self._curvature_ms) / CURVATURE_SAMPLES
            self._recent.pop(0)
        return 0.0


def _angle_between(q0, q1) -> float:
    """Rotation angle [rad] from attitude q0 to q1."""
    c = abs(float(np.dot(q0, q1)))
    return 2.0 * math.acos(min(c, 1.0))
