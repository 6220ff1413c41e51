"""Toe contact state from the robot's own kinematics: which toes touch, how far each leg is
compressed, how fast each touching toe slides, and whether the rear toe sticks.

The paper detects the rear-toe stick from a hand-tuned rise of pitch
acceleration and names body velocity estimates as the way to remove that
tuning (Sec. V-C). This is that estimator. Each touching toe is a closed
chain COM - body - hip - leg - round toe on the ground (docs/CONVENTIONS.md,
"Contact state from kinematics"):

- the hip moves with the body: (y_hip, z_hip)' = v_b + alpha_dot d_i (-sin a, cos a);
- the toe's centre is l_c = L - r from the hip along u = (cos g, -sin g), and
  stays r above the ground, so l_c = (z_hip - r) / sin g and the leg's
  compression is delta = l - L;
- eliminating the compression rate with that constraint, the contact
  point's velocity along the ground (the toe rolls with its leg) is
      v_toe = y_hip' + cot(g) z_hip' - (l_c / sin g + r) g',   g' = -alpha' - phi'.

v_b is the accelerometer integrated from rest (InertialVelocity), the hip
height that of the tail corner on the ground. The speed's 1-sigma follows
from the sensors: the velocity's sigma, the gyro's white noise and the
encoders' quantisation. The rear toe is stuck once its speed stays within
stick_sigmas of zero for debounce samples, and slides again once it leaves
that band for as long; a stick reached with only the rear legs down is
latched against the stick-slip chatter that follows (the paper's latch):
no per-surface threshold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import RobotParams
from rhex_flip.spec import param, validate

from .sample_period import SamplePeriod
from .stiction import AccelerationStiction

LEGS = 3
MIN_SIN = 0.05   # sin g below this: the leg lies along the ground, the chain says nothing of the toe


@dataclass
class ToeContactEstimate:
    """One sample's contact state (pairs rear, middle, front)."""

    in_contact: np.ndarray      # (3,) bool: the pair reaches the ground and its rigid toe is within tolerance
    rear_toe_stuck: bool
    toe_speed: np.ndarray       # (3,) [m/s] contact point along the ground, + forward (nan: not touching)
    toe_speed_sigma: np.ndarray  # (3,) [m/s] its 1-sigma (nan: not touching)
    compression: np.ndarray     # (3,) [m] radial leg compression, > 0 shorter (nan: not touching)
    evidence: float = 0.0       # method-specific: |rear toe speed| / sigma (kinematic), alpha_dd rise (acceleration)
    threshold: float = 0.0      # what evidence is compared with
    armed: bool = False


METHODS = ("kinematic", "acceleration")


@dataclass(frozen=True)
class ContactConfig:
    """Contact and stiction detection (toe_stiction_detector's parameters): statistical (kinematic) or the
    paper's (acceleration), not per surface."""

    method: str = param("kinematic", "rear-toe stick from: the chain's toe speed (kinematic); the paper's "
                        "pitch-acceleration rise (acceleration, Sec. V-C)", choices=METHODS, name="stiction_method")
    contact_tolerance: float = param(0.02, "a rigid-model toe this close to the ground counts as touching", "m",
                                     0.0, 0.1)
    stick_sigmas: float = param(3.0, "kinematic: a toe speed within this many sigma of zero is at rest", "-",
                                0.5, 10.0)
    debounce: int = param(5, "kinematic: consecutive samples to switch stuck <-> sliding", "samples", 1, 50,
                          name="stick_debounce")
    #   A contact state counts once it has lasted 10 ms (five control periods; the model chosen acts a
    #   period later; chosen by measurement, docs/MEASUREMENTS.md).
    latched_debounce: int = param(12, "kinematic: sliding samples that end a stick reached with only the rear "
                                  "legs down (the loaded leg's stick-slip chatter is shorter)", "samples", 1, 200)
    #   24 ms, one period of a toe (leg_mass / 3) on its leg spring, 2 pi sqrt(m / k) = 23.5 ms, the cycle
    #   of the loaded leg's stick-slip chatter (paper Sec. V-C).
    arming_pitch: float = param(0.35, "acceleration: armed beyond this pitch (front, middle legs off)", "rad",
                                0.0, 1.5)
    alpha_dd_jump: float = param(5.0, "acceleration: pitch acceleration rise that marks the stick", "rad/s^2",
                                 0.01, 1e4)

    def __post_init__(self):
        validate(self)


def chain(robot: RobotParams, pitch: float, pitch_rate: float, velocity, velocity_sigma: float,
          hip_angle6, hip_speed6, period: float, gyro_sigma: float, extrapolation: float = 0.5):
    """(compression, toe speed, its sigma), each (3,), of every leg pair with the tail corner down.

    hip_speed6: the hip speeds at the sample's time (ToeContactDetector.update: an encoder's count
    difference is the mean over the last period, half a period old), extrapolated as
    (1 + c) v_k - c v_prev with c = extrapolation; period: the encoders' sample period [s].
    """
    a, ad = pitch, pitch_rate
    phi, phid = kin.pair_angles(hip_angle6), kin.pair_mean(hip_speed6)
    g = kin.toe_angles(a, phi)
    gd = -ad - phid
    d_i = np.asarray(robot.leg_offsets)
    _, z_b = kin.com_from_tail(robot, a)
    r = robot.toe_radius
    sg = np.sin(g)
    ok = sg > MIN_SIN
    sg = np.where(ok, sg, np.nan)
    l_c = (z_b + d_i * math.sin(a) - r) / sg
    compression = robot.l - r - l_c
    vy = velocity[0] - d_i * math.sin(a) * ad
    vz = velocity[2] + d_i * math.cos(a) * ad
    lever = l_c / sg + r
    speed = vy + np.cos(g) / sg * vz - lever * gd
    # encoder velocity: a difference of two quantised angles, each uniform over one count, extrapolated
    # ((1 + c) v_k - c v_prev: sqrt((1 + c)^2 + c^2) of one difference's sigma, sqrt(2.5) at c = 0.5); pairs
    # average two
    c = extrapolation
    phid_sigma = (robot.encoder_resolution / (math.sqrt(6.0) * period)
                  * math.sqrt(((1.0 + c) ** 2 + c ** 2) / robot.motors_per_pair))
    rate_sigma = math.hypot(gyro_sigma, phid_sigma)
    sigma = np.sqrt(velocity_sigma ** 2 * (1.0 + (np.cos(g) / sg) ** 2) + ((lever + np.abs(d_i)) * rate_sigma) ** 2)
    return compression, speed, sigma


class ToeContactDetector:
    """Which pairs touch, their compression and toe speeds, and the rear toe's stick; once per sample."""

    def __init__(self, robot: RobotParams, config: ContactConfig = ContactConfig()):
        self.robot, self.cfg = robot, config
        self.acceleration = AccelerationStiction(config.arming_pitch, config.alpha_dd_jump)
        self.stuck = False
        self.latched = False   # kinematic: stuck with only the rear legs down (the paper's latch, Sec. V-C)
        self._run = 0   # kinematic: consecutive samples contradicting the present state
        self._last_speed = None
        self.stream = SamplePeriod()

    def reset(self) -> None:
        self.stuck, self.latched, self._run, self._last_speed = False, False, 0, None
        self.acceleration.reset()

    def contacts(self, pitch: float, hip_angle6) -> np.ndarray:
        """Leg pairs that touch the ground with the tail corner on it (eq. 2 + toe height)."""
        gamma = kin.toe_angles(pitch, kin.pair_angles(hip_angle6))
        _, z_b = kin.com_from_tail(self.robot, pitch)
        return kin.legs_in_contact(self.robot, pitch, z_b, gamma, tol=self.cfg.contact_tolerance)

    def update(self, pitch: float, pitch_rate: float, pitch_acceleration: float, velocity, velocity_sigma: float,
               hip_angle6, hip_speed6, dt: float) -> ToeContactEstimate:
        """One sample: attitude (alpha, alpha_dot, alpha_dd), body velocity from rest (world, m/s) and its
        sigma, encoders (hip order), the time since the last sample [s] (more than one period after a lost
        sample: the encoder and gyro figures stay those of one period).

        The hips' heights are those of the tail corner on the ground: the thrust keeps it there, and
        when the tail does rise the compression then reads high, so the spring-loaded tail constraint
        pushes less (the COM's rise integrated from the accelerometer, the other way, reads the
        tail up by its drift and lets the springs lift it: measured, docs/MEASUREMENTS.md).
        """
        p, cfg = self.robot, self.cfg
        speed6 = np.asarray(hip_speed6, dtype=float)
        self.stream.update(dt)
        period = self.stream.period
        last, self._last_speed = self._last_speed, speed6
        c = 0.0
        if last is not None:   # the encoders' mean over the last period, moved half a period on along the slope
            c = 0.5 * period / dt
            speed6 = speed6 + c * (speed6 - last)
        contact = self.contacts(pitch, hip_angle6)
        gyro_sigma = p.gyro_noise_density / math.sqrt(2.0 * period)
        compression, speed, sigma = chain(p, pitch, pitch_rate, velocity, velocity_sigma, hip_angle6, speed6,
                                          period, gyro_sigma, extrapolation=c)
        known = contact & np.isfinite(speed)
        if cfg.method == "acceleration":
            stuck, evidence, armed = self.acceleration.update(pitch, pitch_rate, pitch_acceleration, contact)
            self.stuck, threshold = stuck, cfg.alpha_dd_jump
        else:
            evidence, armed = self._kinematic(known[0], speed[0], sigma[0], rear_alone=not contact[1:].any())
            threshold = cfg.stick_sigmas
        nan = np.full(LEGS, np.nan)
        return ToeContactEstimate(contact, self.stuck, np.where(known, speed, nan), np.where(known, sigma, nan),
                                  np.where(known, compression, nan), float(evidence), threshold, armed)

    def _kinematic(self, known: bool, speed: float, sigma: float, rear_alone: bool) -> tuple[float, bool]:
        """Debounced: stuck once the rear toe's speed stayed within stick_sigmas of zero, sliding once outside.

        A stick reached with only the rear legs down is latched, as the paper latches its detector for
        the rest of the thrust: the loaded compliant leg then stick-slips (Sec. V-C), and a slip counts
        only once it outlasts latched_debounce samples.
        """
        cfg = self.cfg
        if not known:
            self.stuck, self.latched, self._run = False, False, 0
            return 0.0, False
        if not rear_alone:
            self.latched = False
        evidence = abs(speed) / sigma
        at_rest = evidence <= cfg.stick_sigmas
        if at_rest != self.stuck:
            self._run += 1
            needed = cfg.latched_debounce if (self.latched and not at_rest) else cfg.debounce
            if self._run >= needed:
                self.stuck, self._run = at_rest, 0
                self.latched = self.stuck and rear_alone
        else:
            self._run = 0
        return evidence, True
