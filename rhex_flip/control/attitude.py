"""Attitude estimator: gyro quaternion integration with kinematic pitch resets.

The paper integrates the three-axis gyro as a unit quaternion (singularity
free at any orientation) and resets the orientation from leg kinematics after
each collision. An accelerometer correction is deliberately not used during
motion: under the flip's centripetal accelerations it would corrupt the
estimate (the imu_tools lesson). The accelerometer only (i) detects rest, where
it aligns the tilt and lets the gyro bias be learnt, and (ii) detects impacts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import RobotParams
from rhex_flip.spec import all_finite, param, validate

from . import quaternion as quat
from .inertial_velocity import InertialVelocity
WORLD_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class AttitudeConfig:
    """Tuning of the estimator (attitude_estimator's parameters)."""

    rest_gyro: float = param(0.1, "RMS gyro deviation from its 0.1 s mean (with accel ~ g) that counts as rest; "
                             "too high learns motion into the bias", "rad/s", 1e-4, 1.0)
    rest_accel: float = param(0.5, "RMS accel deviation, and |mean accel| - g, that count as rest", "m/s^2",
                              1e-3, 5.0)
    rest_time: float = param(0.2, "continuous rest before the bias is learnt (and the tilt aligned)", "s",
                             0.0, 10.0)
    bias_time_constant: float = param(1.0, "gyro bias low-pass time constant at rest", "s", 0.01, 100.0)
    accel_cutoff: float = param(20.0, "pitch acceleration filter cut-off; the stiction detector reads it", "Hz",
                                1.0, 200.0)
    impact_accel: float = param(25.0, "accelerometer norm that marks a collision (while falling)", "m/s^2",
                                10.0, 500.0)
    falling_rate: float = param(-0.5, "pitch rate below which the body is falling (before a collision)", "rad/s",
                                -20.0, 0.0)
    reset_window: float = param(0.04, "kinematic pitch farther than this from the estimate is refused", "rad",
                                0.0, 1.0)
    #   The kinematic pitch assumes rigid legs with the tail and a toe down; right after a collision
    #   the front legs are compressed by up to ~5 cm (1900 N/m each), which over the 0.47 m tail-to-
    #   front-hip lever reads ~0.1 rad too high. Only small (drift-sized) corrections are trusted.
    reset_hold: float = param(0.05, "resets allowed this long after an impact", "s", 0.0, 1.0)
    impact_pitch_sigma: float = param(0.05, "1-sigma of the kinematic pitch at a collision (weights the reset)",
                                      "rad", 1e-6, 1.0)
    #   The front legs compress by up to 5 cm then, 0.1 rad over the 0.47 m lever from the tail. With the
    #   robot's gyro figures the reset is weighted by the two uncertainties (the gyro's, grown since the last rest).
    impact_window: float = param(0.1, "how recent the fall must be for an accelerometer spike to be a collision",
                                 "s", 0.0, 1.0)
    relevel_angle: float = param(0.5, "at rest, a tilt error this large is no drift but the robot moved by hand "
                                 "(or the sim reset): re-level at once; smaller errors are corrected gently",
                                 "rad", 0.05, 3.2)
    #   0.5 rad: five sigmas of the gyro's integration over 10 s of motion, longer than any attempt.

    def __post_init__(self):
        validate(self)


@dataclass
class AttitudeEstimate:
    """What one update produces (the paper's alpha in its convention)."""

    q: np.ndarray          # [w, x, y, z] base_link -> world
    pitch: float           # [rad] alpha
    pitch_rate: float      # [rad/s]
    pitch_acceleration: float  # [rad/s^2], filtered
    bias: np.ndarray       # [rad/s] gyro bias estimate
    at_rest: bool
    kinematic_reset: bool
    velocity: np.ndarray   # [m/s] COM velocity in the world since the last rest (nan without the robot's data)
    velocity_sigma: float  # [m/s] its 1-sigma per axis
    acceleration: np.ndarray  # [m/s^2] COM acceleration in the world (specific force less its value at rest)


class AttitudeEstimator:
    """Integrates gyro samples; call update() at the IMU rate."""

    def __init__(self, config: AttitudeConfig = AttitudeConfig(), q0=None, bias0=None,
                 robot: RobotParams | None = None):
        """robot: the sensors' data-sheet figures, for the body velocity and its sigma (None: no velocity)."""
        self.cfg, self.robot = config, robot
        self.velocity = InertialVelocity(robot) if robot is not None else None
        self._moving_for = 0.0   # [s] since the last rest
        self._rested_for = 0.0   # [s] how long that rest lasted (the bias was learnt that long)
        # [rad] at rest, a kinematic pitch within 3 sigma of the accelerometer's bias-limited tilt is trusted
        bias = robot.accel_bias_sigma if robot is not None else 0.05
        self._rest_window = 3.0 * bias / GRAVITY
        self.q = quat.normalized(q0) if q0 is not None else np.array([1.0, 0.0, 0.0, 0.0])
        self.bias = np.zeros(3) if bias0 is None else np.asarray(bias0, float).copy()
        self._rest_for = 0.0
        self._gyro_lp = self._accel_lp = None
        self._aligned = q0 is not None
        self._prev_rate = None
        self._accel_f = 0.0
        self._since_impact = math.inf
        self._since_fall = math.inf
        self._impact_reset_done = False
        self.resets = 0
        self.impacts = 0
        self.relevels = 0   # re-levellings at rest after the robot was moved (relevel_angle)

    def _is_still(self, gyro, accel, dt) -> bool:
        """Rest: gravity-sized accel and both signals steady around their 0.1 s means.

        Steadiness (an RMS deviation, so that single noisy samples do not break
        it) rather than |gyro - bias|, so that an unknown initial bias does not
        hide the rest it is learnt in.
        """
        k = dt / (0.1 + dt)
        if self._gyro_lp is None:
            self._gyro_lp, self._accel_lp = gyro.copy(), accel.copy()
            self._gyro_ms = self._accel_ms = 0.0
        self._gyro_lp += k * (gyro - self._gyro_lp)
        self._accel_lp += k * (accel - self._accel_lp)
        dg, da = gyro - self._gyro_lp, accel - self._accel_lp
        self._gyro_ms += k * (float(dg @ dg) - self._gyro_ms)
        self._accel_ms += k * (float(da @ da) - self._accel_ms)
        return (self._gyro_ms < self.cfg.rest_gyro ** 2 and self._accel_ms < self.cfg.rest_accel ** 2
                and abs(np.linalg.norm(self._accel_lp) - GRAVITY) < self.cfg.rest_accel)

    def update(self, gyro, accel, dt: float, kinematic_pitch: float | None = None) -> AttitudeEstimate:
        """One IMU sample (body-frame rad/s and m/s^2, REP-145 raw) taken dt after the last.

        kinematic_pitch: alpha implied by the leg angles when the tail and a toe
        touch the ground (None when unknown); applied only right after an impact
        or at rest, and only within reset_window of the estimate.
        """
        gyro = np.asarray(gyro, dtype=float)
        accel = np.asarray(accel, dtype=float)
        if gyro.shape != (3,) or accel.shape != (3,) or not all_finite(gyro, accel):
            raise ValueError("gyro and accel must be 3 finite values each")
        if not (math.isfinite(dt) and 0.0 < dt < 0.1):
            raise ValueError(f"dt = {dt} s is outside (0, 0.1)")
        cfg = self.cfg
        still = self._is_still(gyro, accel, dt)
        self._rest_for = self._rest_for + dt if still else 0.0
        at_rest = self._rest_for >= cfg.rest_time
        if at_rest:
            self._moving_for, self._rested_for = 0.0, self._rest_for - cfg.rest_time
        else:
            self._moving_for += dt
        if at_rest:
            k = dt / (cfg.bias_time_constant + dt)
            self.bias += k * (gyro - self.bias)
            self._align_tilt(accel, first=not self._aligned)
            self._aligned = True
        omega = gyro - self.bias
        self.q = quat.normalized(quat.multiply(self.q, quat.exp_rotation(omega, dt)))

        # A collision: an accelerometer spike shortly after falling (pitch rate
        # below falling_rate). Thrusting also shakes the IMU but never while falling.
        rate_now = quat.paper_pitch_rate(self.q, omega)
        self._since_fall = 0.0 if rate_now < cfg.falling_rate else self._since_fall + dt
        if np.linalg.norm(accel) > cfg.impact_accel and self._since_fall <= cfg.impact_window:
            if self._since_impact > cfg.reset_hold:
                self.impacts += 1
                self._impact_reset_done = False
            self._since_impact = 0.0
        else:
            self._since_impact += dt
        reset = False
        if kinematic_pitch is not None and math.isfinite(kinematic_pitch):
            if at_rest:
                # At rest the accelerometer sees the tilt to its bias over g; the legs' kinematics is exact
                # on a flat belly but reads a propping, compressed leg high (1 cm over the 0.47 m lever
                # is 0.02 rad): trust it only where it agrees with the accelerometer's own tilt that closely
                # (not with the estimate, which a slowly moving leg would otherwise ratchet away).
                tilt = quat.level_pitch(self._accel_lp)
                if abs(math.remainder(kinematic_pitch - tilt, 2.0 * math.pi)) <= self._rest_window:
                    reset = self.reset_pitch(kinematic_pitch)
            elif self._since_impact <= cfg.reset_hold and not self._impact_reset_done:
                # One reset per collision, at its first accepted sample: the front legs
                # have barely compressed then. Repeated resets while they compress would
                # walk the estimate by up to reset_window every sample.
                reset = self.reset_pitch(kinematic_pitch, gain=self._impact_gain())
                self._impact_reset_done = reset

        rate = quat.paper_pitch_rate(self.q, omega) if reset else rate_now
        if self._prev_rate is not None:
            raw = (rate - self._prev_rate) / dt
            a = 1.0 - math.exp(-2.0 * math.pi * cfg.accel_cutoff * dt)
            self._accel_f += a * (raw - self._accel_f)
        self._prev_rate = rate
        if self.velocity is not None:
            v, v_sigma = self.velocity.update(self.q, accel, dt, at_rest, self.attitude_sigma())
            acc = self.velocity.acceleration.copy()
        else:
            v, v_sigma, acc = np.full(3, np.nan), math.nan, np.full(3, np.nan)
        return AttitudeEstimate(self.q.copy(), quat.paper_pitch(self.q), rate, self._accel_f,
                                self.bias.copy(), at_rest, reset, v, v_sigma, acc)

    def attitude_sigma(self) -> float:
        """[rad] 1-sigma of the integrated attitude since the last rest: the data sheet's white noise and
        the gyro bias left after learning it at rest (nan without the robot's figures)."""
        p = self.robot
        if p is None:
            return math.nan
        t = self._moving_for
        bias = p.gyro_bias_sigma * math.exp(-self._rested_for / self.cfg.bias_time_constant) \
            + p.gyro_bias_walk * math.sqrt(t)
        return p.gyro_noise_density * math.sqrt(t / 2.0) + bias * t

    def _impact_gain(self) -> float:
        """Weight of a collision's kinematic pitch: sigma_gyro^2 / (sigma_gyro^2 + sigma_kin^2); without the
        robot's figures the reset is taken whole."""
        sigma = self.attitude_sigma()
        if not math.isfinite(sigma):
            return 1.0
        return sigma * sigma / (sigma * sigma + self.cfg.impact_pitch_sigma ** 2)

    def reset_pitch(self, alpha: float, window: float | None = None, gain: float = 1.0) -> bool:
        """Rotate the estimate about world y so that its pitch moves gain of the way to alpha (roll, yaw
        kept), unless alpha is farther than window (default reset_window) from the estimate."""
        delta = alpha - quat.paper_pitch(self.q)
        delta = math.atan2(math.sin(delta), math.cos(delta))
        if abs(delta) > (self.cfg.reset_window if window is None else window):
            return False
        delta *= gain
        # alpha is counter-clockwise in the x-z plane, i.e. about world -y.
        self.q = quat.normalized(quat.multiply(quat.from_axis_angle(-WORLD_Y, delta), self.q))
        self.resets += 1
        return True

    def _align_tilt(self, accel, first: bool):
        """At rest the accelerometer reads -gravity in the body frame: align roll and pitch to it."""
        up_body = accel / np.linalg.norm(accel)
        if first:
            self.q = quat.level_with_heading(up_body)
            return
        # Afterwards correct gently: a small share of the tilt error per sample.
        correction = quat.from_two_vectors(quat.rotate(self.q, up_body), (0.0, 0.0, 1.0))
        angle = 2.0 * math.acos(max(min(correction[0], 1.0), -1.0))
        if angle > self.cfg.relevel_angle:
            self.q = quat.level_with_heading(up_body)
            self.relevels += 1
            return
        if angle > 1e-9:
            axis = correction[1:] / math.sin(angle / 2.0)
            self.q = quat.normalized(quat.multiply(quat.from_axis_angle(axis, angle * 0.05), self.q))
