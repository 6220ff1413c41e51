"""The hybrid energy-pumping state machine of the paper's Fig. 2 (Sec. II-A, IV-C).

Start -> Pose I -> Pose II -> Thrust I -> Thrust II -> Ascent -> Apex ->
Descent -> Collision -> Fallback (renewed thrust) -> ... -> Flipped.

Beyond the paper, when pumping stops raising the apex (or runs out of
thrusts) a tail-constrained policy gets one retry: Descent -> Collision ->
Pose I (settle on the back) -> Pose II -> Thrust I with the tail constraint
spent (ThrustPolicy.begin(..., tail_free=True)). The tail-down thrust caps
the energy a weak robot injects (docs/MEASUREMENTS.md, "The tail-free
retry"); a flip with the tail lifted beats none.

FLIPPED is the tip-over about the tail corner. The outcome is final
(`finished`) only once the body is past the tail end face (the landing):
until then a flip whose apex is at the tip-over can rock back, and one that
falls back over the tail corner, rests on the end face or loses its
measurements there ends ABORTED instead.

The machine decides the phase and, outside the thrust phases, the leg PD
commands; during a thrust it asks a ThrustPolicy for the pair torques (the
model-based maximal thrust LP, or the paper's open-loop sweeps). It never
returns a non-finite torque: a policy failure falls back to a safe PD hold.
All angles follow docs/CONVENTIONS.md (pitch alpha nose-up; hip angle phi;
toe angle gamma = 3 pi/2 - alpha - phi; pairs rear, middle, front).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rhex_flip.model import kinematics as kin
from rhex_flip.model.motor import motor_torque_limits
from rhex_flip.model.params import RobotParams
from rhex_flip.spec import all_finite, param, validate

from .flip_types import DONE_PHASES, POSING_PHASES, THRUST_PHASES, Measurement, Phase, ThrustCommand, ThrustPolicy

__all__ = ["AttemptResult", "DONE_PHASES", "FlipConfig", "FlipMachine", "Measurement", "Output", "Phase",
           "THRUST_PHASES", "ThrustCommand", "ThrustPolicy"]


@dataclass(frozen=True)
class FlipConfig:
    """The machine's tuning (thrust_optimizer's parameters). Angles in the paper's frame unless named phi."""

    max_thrusts: int = param(5, "thrust phases before the tail-free retry (without it: giving up)", "", 1, 50)
    kp: float = param(20.0, "leg PD stiffness per motor (poses, fall)", "N m/rad", 0.0, 200.0, name="leg_kp")
    kd: float = param(0.5, "leg PD damping per motor", "N m s/rad", 0.0, 10.0, name="leg_kd")
    pose_tolerance: float = param(0.08, "Pose I reached when every leg is this close", "rad", 0.0, 1.0,
                                  lo_open=True, declared=False)
    pose_timeout: float = param(1.0, "give up reaching Pose I after this", "s", 0.0, 60.0, lo_open=True,
                                declared=False)
    preload_time: float = param(0.04, "Pose II: toes pressed into the ground this long before thrust", "s",
                                0.0, 1.0, declared=False)
    preload_angle: float = param(0.06, "Pose II target past touch-down", "rad", 0.0, 1.0, declared=False)
    impact_gamma_front: float = param(math.pi / 2, "front toe angle at impact (pi/2: vertical leg)", "rad",
                                      0.0, math.pi, declared=False)
    impact_clearance: float = param(0.03, "middle and rear toe clearance at front-leg impact; too small wastes "
                                    "energy in premature contact", "m", 0.0, 0.1)
    #   Clear of the ground while the front legs compress (paper Sec. V-E: their premature contact
    #   during compression does negative work); they reach down again on decompression.
    descent_gain: float = param(0.5, "share of leg_kp, leg_kd during the fall and in Pose I; high "
                                "gains yank whirling legs and take pitch momentum from the body", "-", 0.0, 2.0)
    #   The legs whirling from the thrust are brought to the pre-impact pose gently, since their reaction
    #   torque on the body speeds up the fall (paper Sec. V-E, the "sharp drops" after each thrust).
    reach_torque: float = param(3.0, "per motor, on decompression: swings middle and rear toes down to the "
                                "ground before the LP takes over", "N m", 0.0, 6.0)
    #   Middle and rear legs not yet on the ground are swung toes-down (negative tau; the reaction on
    #   the body is nose-up) to meet it.
    flip_margin: float = param(0.05, "past the tail-corner tip-over pitch -> FLIPPED", "rad", 0.0, 1.0,
                               declared=False)
    stand_phi: float = param(0.0, "hip angle of the landing/standing pose after the flip", "rad", -2 * math.pi,
                             2 * math.pi, declared=False)
    land_margin: float = param(0.4, "past the end face's far-corner tip-over before the legs swing to the "
                               "standing pose; braking them earlier rocks the robot back", "rad", 0.0, 1.5)
    #   FLIPPED is past the tip-over about the tail's ground corner, but the body then rolls onto its
    #   10 cm tail end face and must still tip over that face's far corner (at pi - tip_over_pitch) to
    #   fall onto its belly. Until the pitch is this far past that second tip-over the legs coast (no
    #   torque): braking the legs, still whirling at ~30 rad/s from the thrust, hands their angular
    #   momentum (~0.35 N m s, ~0.5 rad/s of body pitch rate) to the body nose-down and rocks it back.
    push_after_flip: bool = param(True, "past FLIPPED, toes still down keep thrusting until the land pitch",
                                  declared=False)
    land_gain: float = param(0.5, "share of leg_kp, leg_kd for the landing PD", "-", 0.0, 2.0)
    rest_rate: float = param(0.05, "|pitch rate| below this counts as at rest", "rad/s", 0.0, 10.0,
                             declared=False)
    fall_time: float = param(0.024, "a thrust ends once its pitch rate has stayed below -rest_rate this long",
                             "s", 0.0, 1.0)
    #   One period of a toe on its leg spring (ContactConfig.latched_debounce): a stuck rear toe's
    #   stick-slip cycle turns the pitch rate back for shorter than that (Sec. V-C) without the body
    #   falling back.
    tail_free_retry: bool = param(True, "once pumping stops raising the apex, settle on the back and thrust "
                                  "once more from rest with the tail constraint spent (the tail lifts)")
    settle_time: float = param(0.2, "the retry waits on its back this long at rest (the attitude estimator's "
                               "rest, its pitch re-levelled; without one |pitch rate| < rest_rate) before Pose II",
                               "s", 0.0, 5.0, declared=False)
    stall_rate: float = param(0.1, "a thrust whose pitch rate stays below this for stall_time has stalled",
                              "rad/s", 0.0, 10.0, declared=False)
    stall_time: float = param(0.1, "... as has one whose T(q) stays empty that long: it ends (-> Apex)", "s",
                              0.0, 10.0, declared=False)
    contact_debounce: int = param(3, "no leg touching this long ends a thrust (one sample is noise)", "samples",
                                  1, 100, declared=False)
    phase_timeout: float = param(1.5, "Ascent, Descent or Collision lasting longer aborts the attempt", "s",
                                 0.0, 60.0, lo_open=True, declared=False)
    min_apex_gain: float = param(0.005, "an apex no higher than the last one + this ends the attempt", "rad",
                                 0.0, 1.0, declared=False)
    abort_pitch: float = param(-0.35, "nose-down beyond this aborts", "rad", -math.pi, 0.0, declared=False)
    stale_timeout: float = param(0.05, "a gap between measurements this long aborts the attempt once it "
                                 "thrusts; before, it restarts the pose phase", "s", 0.004, 1.0)
    #   ... as does one going back in time: torques computed from a stale state are not safe during a thrust.
    #   Before the first thrust the body rests and the legs are servoed slowly: a gap (a scheduling hiccup
    #   of a real-time process) costs the pose phase its clock, not the attempt.
    posing_gaps: int = param(3, "gaps before the first thrust that restart the pose phase; one more aborts",
                             "", 0, 100, declared=False)

    def __post_init__(self):
        validate(self)


@dataclass
class Output:
    """One cycle's command and bookkeeping."""

    phase: Phase
    motor_torque: np.ndarray          # (6,) [N m]
    thrust: ThrustCommand | None      # the policy's answer in a thrust phase, else None
    thrust_count: int
    max_pitch: float
    message: str = ""
    mu_t: float = math.nan            # the toe friction the policy's model uses now (nan: no model)
    friction: object = None           # the policy's online toe friction fit (FrictionEstimate), None without


@dataclass(frozen=True)
class AttemptResult:
    success: bool        # the machine reached FLIPPED
    thrusts: int
    max_pitch: float     # [rad]
    message: str
    t_start: float       # [s] when the attempt started
    t_end: float = math.nan   # [s] when it reached FLIPPED or ended otherwise (nan: under way)


# _Attempt.retry: the tail-free retry not (yet) decided, the body settling for it, its thrust running
NO_RETRY, SETTLING, RETRYING = 0, 1, 2


@dataclass
class _Attempt:
    t_start: float = 0.0
    t_phase: float = 0.0
    thrusts: int = 0
    max_pitch: float = 0.0
    last_apex: float = -math.inf
    t_last: float | None = None
    message: str = ""
    pose_i: np.ndarray = field(default_factory=lambda: np.zeros(3))
    touched: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=bool))  # legs down in this fallback
    landing: bool = False             # after FLIPPED: past the tail end face, legs to the standing pose
    falling_since: float | None = None  # [s] since when the thrust's pitch rate is below -rest_rate
    stalled_since: float | None = None  # [s] since when the thrust stalls (pitch rate ~0 or T(q) empty)
    no_contact: int = 0               # consecutive samples of a thrust with no leg touching
    retry: int = NO_RETRY             # the tail-free retry: NO_RETRY, SETTLING or RETRYING
    rest_since: float | None = None   # [s] settling for the retry: at rest since
    posed: bool = False               # this Pose I has had every leg at its pose (it then waits for rest)
    posing_gaps: int = 0              # gaps over stale_timeout before the first thrust (each restarted the phase)
    released: bool = False            # release() has handed a FLIPPED machine back (its owner is gone)


class FlipMachine:
    """Runs one self-righting attempt at a time; call step() every control cycle."""

    def __init__(self, robot: RobotParams, policy: ThrustPolicy, config: FlipConfig = FlipConfig()):
        self.robot, self.policy, self.cfg = robot, policy, config
        self.phase = Phase.IDLE
        self.a = _Attempt()
        # Tail-corner tip-over: the COM passes over the corner (-d, -h).
        self.tip_over_pitch = math.pi / 2 - math.atan2(robot.h, robot.d)
        # Standing on the tail end face, the COM passes over its far corner (-d, +h) here.
        self.land_pitch = math.pi - self.tip_over_pitch + config.land_margin
        # Start pose: toes touch the ground with the body flat (hips at height h).
        self.touch_gamma = float(kin.touch_angle(robot, robot.h))
        # Fixed pre-impact pose (Sec. IV-C): front leg vertical when its toe meets the ground.
        self.impact_pitch = self._front_touch_pitch(config.impact_gamma_front)
        self.pre_impact_phi = self._pre_impact_targets()

    # -- public --------------------------------------------------------------
    def start(self, t: float, max_thrusts: int | None = None) -> None:
        """Begin an attempt (the caller has checked the robot is upside down and at rest)."""
        if max_thrusts:
            self.cfg = replace(self.cfg, max_thrusts=int(max_thrusts))
        self.a = _Attempt(t_start=t, t_phase=t)
        self.a.pose_i = kin.hip_angles(0.0, np.full(3, self.touch_gamma))
        self._enter(Phase.START, t)

    def cancel(self, t: float, why: str = "canceled") -> None:
        if self.phase not in DONE_PHASES:
            self.a.message = why
            self._enter(Phase.ABORTED, t)

    def missed(self, t: float, why: str = "inputs stale or invalid") -> None:
        """A cycle at time t without a usable measurement: the attempt rides it out (its torque is zero) and
        is aborted once none has come for stale_timeout (before the first thrust: for pose_timeout)."""
        if self._tipping:   # flipped, not yet landed: without measurements the outcome is unknown
            if t - self.a.t_last > self.cfg.stale_timeout:   # step() keeps t_last while tipping
                self.a.message = f"{why} for over {self.cfg.stale_timeout} s after the tip-over, before the landing"
                self._enter(Phase.ABORTED, t)
            return
        last = self.a.t_last if self.a.t_last is not None else self.a.t_start
        limit = self.cfg.pose_timeout if self.phase in POSING_PHASES else self.cfg.stale_timeout
        if self.phase not in DONE_PHASES and t - last > limit:
            self.cancel(t, f"{why} for over {limit} s")

    @property
    def done(self) -> bool:
        return self.phase in DONE_PHASES

    @property
    def _tipping(self) -> bool:
        """Past the tip-over, not yet landed, and still the attempt's owner's."""
        return self.phase == Phase.FLIPPED and not self.a.landing and not self.a.released

    @property
    def finished(self) -> bool:
        """The outcome is final: ABORTED, or FLIPPED and past the tail end face (landing). Between the
        tip-over and the landing a flip can still fall back (the tail lifted, the apex at the tip-over)."""
        return self.phase == Phase.ABORTED or (self.phase == Phase.FLIPPED and self.a.landing)

    def result(self) -> AttemptResult:
        """The current (or last) attempt's outcome."""
        return AttemptResult(self.phase == Phase.FLIPPED, self.a.thrusts, self.a.max_pitch, self.a.message,
                             self.a.t_start, self.a.t_phase if self.done else math.nan)

    def release(self) -> None:
        """The attempt's owner (a goal) is gone: back to IDLE, except that a flipped robot keeps standing."""
        if self.phase != Phase.FLIPPED:
            self.phase = Phase.IDLE
        self.a.released = True

    def step(self, m: Measurement) -> Output:
        """Advance the machine with one measurement; returns the torques to apply now."""
        a, cfg = self.a, self.cfg
        if self._tipping and math.isfinite(m.t):
            a.t_last = m.t
        if self.phase not in DONE_PHASES:
            last, a.t_last = a.t_last, m.t
            finite = all(math.isfinite(x) for x in (m.t, m.pitch, m.pitch_rate))
            if not finite:
                a.message = "non-finite measurement"
                self._enter(Phase.ABORTED, m.t if math.isfinite(m.t) else a.t_phase)
            elif last is not None and not 0.0 <= m.t - last <= cfg.stale_timeout:
                gap = f"stale measurement: {m.t - last:.3f} s since the last (limit {cfg.stale_timeout} s)"
                if self.phase in POSING_PHASES and m.t > last and a.posing_gaps < cfg.posing_gaps:
                    a.posing_gaps += 1
                    self._enter(self.phase, m.t)   # the pose phase anew: its clock restarts
                else:
                    a.message = gap
                    self._enter(Phase.ABORTED, m.t)
        if self.phase not in DONE_PHASES:
            a.max_pitch = max(a.max_pitch, m.pitch)
            if m.pitch >= self.tip_over_pitch + cfg.flip_margin:
                a.message = "flipped"
                self._enter(Phase.FLIPPED, m.t)
            elif m.pitch < cfg.abort_pitch:
                a.message = f"pitch {m.pitch:.2f} rad below the abort limit {cfg.abort_pitch} rad"
                self._enter(Phase.ABORTED, m.t)
        if self.phase in (Phase.ASCENT, Phase.DESCENT, Phase.COLLISION) and m.t - a.t_phase > cfg.phase_timeout:
            a.message = f"{self.phase.name} lasted over {cfg.phase_timeout} s (pitch {m.pitch:.2f} rad): aborted"
            self._enter(Phase.ABORTED, m.t)
        handler = getattr(self, f"_on_{self.phase.name.lower()}")
        torque, thrust = handler(m)
        torque = self._limit(np.asarray(torque, dtype=float), m)
        self.policy.commanded(m, self.phase, torque)
        return Output(self.phase, torque, thrust, a.thrusts, a.max_pitch, a.message, *self.policy.friction())

    # -- phases --------------------------------------------------------------
    def _on_idle(self, m):
        return np.zeros(6), None

    def _on_flipped(self, m):
        # Over the tail corner the robot rolls onto its tail end face, then (past the
        # face's far corner, pi - tip_over_pitch) falls onto its belly. Legs coast
        # until then; then to the standing pose (straight down from the belly, now
        # facing the ground) to land on. The pitch wraps to -pi on landing: |pitch|.
        a, cfg = self.a, self.cfg
        if not a.landing:
            a.landing = abs(m.pitch) >= self.land_pitch or m.pitch < -math.pi / 2
        if self._tipping:   # (a released machine's robot may have been put back on its back by hand)
            if m.pitch < self.tip_over_pitch - cfg.flip_margin and m.pitch_rate < -cfg.rest_rate:
                a.message = f"fell back over the tail corner after the tip-over (pitch {m.pitch:.2f} rad)"
                self._enter(Phase.ABORTED, m.t)
                return self._on_aborted(m)
            still = m.at_rest if m.at_rest is not None else abs(m.pitch_rate) < cfg.rest_rate
            if still and m.t - a.t_phase > cfg.phase_timeout:
                a.message = (f"past the tip-over but at rest on the tail end face {cfg.phase_timeout} s later "
                             f"(pitch {m.pitch:.2f} rad)")
                self._enter(Phase.ABORTED, m.t)
                return self._on_aborted(m)
        if not a.landing:
            # Keep pushing with the toes still on the ground (the rear toes stuck
            # under the hips: released, the hip is a free pin and the body stalls
            # on it); the legs in flight coast.
            # Only past the tail corner: a robot back below it (put on its back by hand, a sim reset) is
            # not thrust over again without a goal.
            active = np.asarray(m.in_contact, dtype=bool)
            if not active.any() or not self.cfg.push_after_flip or m.pitch < self.tip_over_pitch:
                return np.zeros(6), None
            cmd = self.policy.thrust(m, active, Phase.FLIPPED)
            if cmd.ok and all_finite(cmd.pair_torque):
                pair = np.where(active, cmd.pair_torque / 2.0, 0.0)
            else:
                pair = np.where(active, -self.cfg.reach_torque, 0.0)
            return np.repeat(pair, 2), cmd
        return self._pd(m, np.full(6, self.cfg.stand_phi), gain=self.cfg.land_gain), None

    def _on_aborted(self, m):
        # Safe pose: hold the legs where they are, gently (no thrust).
        return self._pd(m, np.repeat(m.pair_angle(), 2), gain=0.25), None

    def _on_start(self, m):
        self._enter(Phase.POSE_I, m.t)
        return self._on_pose_i(m)

    def _on_pose_i(self, m):
        # From wherever the legs came to rest (a new goal after a fall, limp legs): each leg
        # goes the way round with its toe overhead, not through the ground under the body.
        a, cfg = self.a, self.cfg
        target = np.repeat(a.pose_i, 2)
        err = np.abs(kin.wrap(target - m.hip_angle))
        settling = a.retry == SETTLING
        still = m.at_rest if m.at_rest is not None else abs(m.pitch_rate) < cfg.rest_rate
        if settling:   # wait for the body to rest, and the estimator with it: its pitch integrated the
            # gyro's residual bias through the whole attempt (0.03 rad seen) and is re-levelled at rest
            a.rest_since = (m.t if a.rest_since is None else a.rest_since) if still else None
            settled = a.rest_since is not None and m.t - a.rest_since >= cfg.settle_time - 1e-9
        else:   # a first attempt thrusts from rest too: legs that start away from Pose I may drop the body
            settled = still
        posed = bool(np.all(err < cfg.pose_tolerance))
        a.posed = a.posed or posed
        if posed and settled:
            self._enter(Phase.POSE_II, m.t)
            return self._on_pose_ii(m)
        limit = cfg.pose_timeout + (cfg.phase_timeout if settling or a.posed else 0.0)   # ... and the rest after
        if m.t - a.t_phase > limit:
            a.message = (f"Pose I not reached in {limit:g} s (max error {err.max():.2f} rad)" if not posed else
                         f"not at rest on the back {limit:g} s after the fall: no retry" if settling else
                         f"Pose I reached, but the body not at rest {limit:g} s after it began")
            self._enter(Phase.ABORTED, m.t)
        # The legs swing at the fall's gentle gains: at full gains the leg PD limit-cycles from ~8 ms of sensor
        # latency on, and the body never rests (docs/MEASUREMENTS.md, "The tail-free retry", "Pose I from rest").
        return self._pd(m, target, err=kin.swing_through_air(m.pitch, m.hip_angle, target),
                        gain=cfg.descent_gain), None

    def _on_pose_ii(self, m):
        # Press the toes into the ground: the compliant legs take up their slack,
        # so that the first thrust is not delayed (Sec. V-D).
        gamma = np.full(3, self.touch_gamma + self.cfg.preload_angle)
        if m.t - self.a.t_phase >= self.cfg.preload_time:
            self.a.thrusts += 1
            self.a.retry = RETRYING if self.a.retry == SETTLING else self.a.retry
            self._enter(Phase.THRUST_I, m.t)
            self.policy.begin(m, Phase.THRUST_I, tail_free=self.a.retry == RETRYING)
            return self._on_thrust_i(m)
        return self._pd(m, np.repeat(kin.hip_angles(m.pitch, gamma), 2)), None

    def _on_thrust_i(self, m):
        if not m.in_contact[2]:
            self._enter(Phase.THRUST_II, m.t)
            return self._on_thrust_ii(m)
        return self._thrust(m, Phase.THRUST_I)

    def _on_thrust_ii(self, m):
        return self._thrust(m, Phase.THRUST_II)

    def _on_fallback(self, m):
        return self._thrust(m, Phase.FALLBACK)

    def _on_ascent(self, m):
        if m.pitch_rate <= 0.0:
            self._enter(Phase.APEX, m.t)
            return self._on_apex(m)
        # Legs coast: braking them now would take pitch momentum from the body.
        return np.zeros(6), None

    def _on_apex(self, m):
        a = self.a
        apex = m.pitch
        if a.retry == RETRYING:
            a.message = f"the tail-free retry did not flip either (apex {apex:.3f} rad)"
            self._enter(Phase.ABORTED, m.t)
            return self._pre_impact_pd(m), None
        if a.thrusts >= self.cfg.max_thrusts:
            why = f"no flip after {a.thrusts} thrusts (max {self.cfg.max_thrusts})"
        elif apex <= a.last_apex + self.cfg.min_apex_gain:
            why = f"apex {apex:.3f} rad not above the last {a.last_apex:.3f} rad: thrust balances collision loss"
        else:
            a.last_apex = apex
            self._enter(Phase.DESCENT, m.t)
            return self._pre_impact_pd(m), None
        if self.cfg.tail_free_retry and getattr(self.policy, "tail_constrained", False) and a.retry == NO_RETRY:
            a.retry, a.message = SETTLING, f"{why}; retrying from rest with the tail free"
            self._enter(Phase.DESCENT, m.t)
        else:
            a.message = why
            self._enter(Phase.ABORTED, m.t)
        return self._pre_impact_pd(m), None

    def _on_descent(self, m):
        # The front legs meet the ground: pitch rate starts rising sharply.
        if m.in_contact[2] and m.pitch <= self.impact_pitch + 0.1 and m.pitch_acceleration > 0.0:
            self._enter(Phase.COLLISION, m.t)
            return self._on_collision(m)
        if m.pitch_rate > 0.0 and m.pitch < self.impact_pitch + 0.1:
            self._enter(Phase.COLLISION, m.t)
        return self._pre_impact_pd(m), None

    def _on_collision(self, m):
        if self.a.retry == SETTLING:   # the retry: no renewed thrust; lie flat on the back (Pose I) and settle
            self._enter(Phase.POSE_I, m.t)
            return self._on_pose_i(m)
        if m.pitch_rate > 0.0:  # decompression: renewed thrust with middle and rear legs
            self.a.thrusts += 1
            self.a.touched = np.zeros(3, dtype=bool)
            self._enter(Phase.FALLBACK, m.t)
            self.policy.begin(m, Phase.FALLBACK, tail_free=False)
            return self._thrust(m, Phase.FALLBACK)
        return self._pre_impact_pd(m), None

    # -- helpers -------------------------------------------------------------
    def _thrust(self, m: Measurement, phase: Phase):
        a, cfg = self.a, self.cfg
        if m.pitch_rate < -cfg.rest_rate and m.t - a.t_phase > 0.1:
            if a.falling_since is None:
                a.falling_since = m.t
            # With the tail free the rear legs raise the body while its pitch sags: a fall is one that
            # lasts as long as a stall.
            if m.t - a.falling_since >= (cfg.stall_time if a.retry == RETRYING else cfg.fall_time) - 1e-9:
                # The thrust can no longer hold the pitch up: it is over.
                return self._end_thrust(m)
        else:
            a.falling_since = None
        if a.stalled_since is not None and m.t - a.stalled_since >= cfg.stall_time:
            # Stalled: no pitch rate, or no allowed torque, for stall_time. Fall back and pump again.
            return self._end_thrust(m)
        active = np.asarray(m.in_contact, dtype=bool).copy()
        reach = np.zeros(3, dtype=bool)
        if phase == Phase.FALLBACK:
            active[2] = False  # the vertical front leg takes the impact passively
            # Middle and rear toes were held clear during the compression; while
            # their hips can still reach the ground and the toe is ahead of or
            # under the hip, swing them down to it so they can thrust.
            gamma = kin.toe_angles(m.pitch, m.pair_angle())
            _, z_b = kin.com_from_tail(self.robot, m.pitch)
            reachable = kin.legs_reach(self.robot, m.pitch, z_b) & (gamma < math.pi / 2)
            reach[:2] = reachable[:2] & ~active[:2] & ~self.a.touched[:2]
            self.a.touched |= active
        a.no_contact = 0 if (active.any() or reach.any()) else a.no_contact + 1
        if a.no_contact >= cfg.contact_debounce:
            self._enter(Phase.ASCENT, m.t)
            return self._on_ascent(m)
        if not active.any():
            self._stall(m, ok=True)
            return np.repeat(np.where(reach, -self.cfg.reach_torque, 0.0), 2), None
        cmd = self.policy.thrust(m, active, phase)
        self._stall(m, ok=cmd.ok)
        if not cmd.ok or not all_finite(cmd.pair_torque):
            # No consistent model or empty T(q) (e.g. a toe that the kinematics
            # still counts as down has left the ground): command nothing this
            # cycle. The legs coast; a PD hold would brake legs spinning at tens
            # of rad/s and its reaction torque would take pitch momentum.
            cmd.ok = False
            cmd.pair_torque = np.zeros(3)
            return np.zeros(6), cmd
        # Legs in flight get no torque (the policy gives them none): they coast,
        # since braking or swinging them would take pitch momentum from the body.
        pair = np.where(active, cmd.pair_torque / 2.0, np.where(reach, -self.cfg.reach_torque, 0.0))
        return np.repeat(pair, 2), cmd

    def _stall(self, m: Measurement, ok: bool) -> None:
        """Track since when the thrust stalls: pitch rate below stall_rate, or T(q) empty."""
        stalled = (not ok) or abs(m.pitch_rate) < self.cfg.stall_rate
        if not stalled:
            self.a.stalled_since = None
        elif self.a.stalled_since is None:
            self.a.stalled_since = m.t

    def _end_thrust(self, m: Measurement):
        self._enter(Phase.APEX, m.t)
        return self._on_apex(m)

    def _pre_impact_targets(self) -> np.ndarray:
        """Fixed hip angles for the fall (Sec. IV-C): the front leg vertical at impact, the
        middle and rear toes just clear of the ground then, ready to thrust on decompression."""
        p, a = self.robot, self.impact_pitch
        hip_z = (p.d + np.asarray(p.leg_offsets)) * math.sin(a) + p.h * math.cos(a)
        lowest, highest = p.toe_radius, p.l   # hip heights of a horizontal and a vertical touching leg
        gamma = kin.touch_angle(p, np.clip(hip_z - self.cfg.impact_clearance, lowest, highest))
        gamma[2] = self.cfg.impact_gamma_front
        return np.repeat(kin.hip_angles(a, gamma), 2)

    def _pre_impact_pd(self, m):
        return self._pd(m, self.pre_impact_phi, gain=self.cfg.descent_gain)

    def _pd(self, m: Measurement, target_phi, gain: float = 1.0, err=None) -> np.ndarray:
        """PD towards target_phi, the shorter way round unless err (the way to go) is given."""
        err = kin.wrap(np.asarray(target_phi) - m.hip_angle) if err is None else np.asarray(err)
        return gain * (self.cfg.kp * err - self.cfg.kd * m.hip_speed)

    def _front_touch_pitch(self, gamma_front: float) -> float:
        """Pitch at which the front toe, at angle gamma_front, touches with the tail down."""
        p = self.robot
        # (d + d3) sin a + h cos a = (l - r) sin(gamma) + r: the hip height of a touching round toe
        r = math.hypot(p.d + p.leg_offsets[2], p.h)
        s = ((p.l - p.toe_radius) * math.sin(gamma_front) + p.toe_radius) / r
        return math.asin(max(min(s, 1.0), -1.0)) - math.atan2(p.h, p.d + p.leg_offsets[2])

    def _limit(self, torque: np.ndarray, m: Measurement) -> np.ndarray:
        """Clamp to the motor limits (14) at the present speed; non-finite -> 0."""
        if not math.isfinite(m.battery_voltage) or not all_finite(m.hip_speed):
            return np.zeros(6)
        torque = np.where(np.isfinite(torque), torque, 0.0)
        lo, hi = motor_torque_limits(self.robot, m.hip_speed, m.battery_voltage)
        return np.clip(torque, lo, hi)

    def _enter(self, phase: Phase, t: float) -> None:
        self.phase = phase
        self.a.t_phase = t
        self.a.stalled_since, self.a.falling_since, self.a.no_contact = None, None, 0
        self.a.posed = False

