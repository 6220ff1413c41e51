"""Unit tests of the Fig. 2 state machine with fake measurements and a fake thrust policy."""
import math

import numpy as np
import pytest

from rhex_flip.control.flip_machine import SETTLING, FlipConfig, FlipMachine, Measurement, Phase, ThrustCommand
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot, load_surface

R = load_robot()
S = load_surface("linoleum")


class FakePolicy:
    def __init__(self, torque=(-6.0, -6.0, -6.0), ok=True, tail_constrained=False):
        self.torque, self.ok, self.begun, self.phases = np.asarray(torque, float), ok, [], []
        self.tail_constrained, self.tail_free = tail_constrained, []

    def begin(self, m, phase, tail_free=False):
        self.begun.append(phase)
        self.tail_free.append(tail_free)

    def thrust(self, m, active, phase):
        self.phases.append(phase)
        return ThrustCommand(np.where(active, self.torque, 0.0), ok=self.ok)

    def commanded(self, m, phase, motor_torque):
        pass

    def friction(self):
        return float("nan"), None


def meas(t, pitch=0.0, rate=0.0, acc=0.0, phi=None, contact=(True, True, True), stuck=False, v=24.0):
    phi = np.zeros(6) if phi is None else np.asarray(phi, float)
    return Measurement(t, pitch, rate, acc, phi, np.zeros(6), v, np.array(contact), stuck)


def started(policy=None, cfg=FlipConfig()):
    fm = FlipMachine(R, policy or FakePolicy(), cfg)
    fm.start(0.0)
    return fm


def to_thrust(fm, t=0.0):
    """Pose I reached at once (legs at it), then the preload time in Pose II."""
    phi = np.repeat(fm.a.pose_i, 2)
    out = fm.step(meas(t, phi=phi))
    assert fm.phase == Phase.POSE_II
    while fm.phase == Phase.POSE_II:
        t += 0.002
        out = fm.step(meas(t, phi=phi))
    return out, t


def test_start_pose_i_pose_ii_thrust_i():
    pol = FakePolicy()
    fm = started(pol)
    assert fm.phase == Phase.START
    out = fm.step(meas(0.0, phi=np.zeros(6)))       # far from Pose I: PD toward it
    assert fm.phase == Phase.POSE_I and out.thrust is None and np.all(np.isfinite(out.motor_torque))
    out, t = to_thrust(fm, 0.002)
    assert fm.phase == Phase.THRUST_I and out.thrust_count == 1 and pol.begun == [Phase.THRUST_I]
    assert t >= FlipConfig().preload_time
    assert np.allclose(out.motor_torque, -3.0)      # pair torque split over two motors


def test_pose_i_timeout_aborts():
    fm = started()
    t = 0.0
    while not fm.done:
        fm.step(meas(t, phi=np.zeros(6)))
        t += 0.01
    assert fm.phase == Phase.ABORTED and "Pose I" in fm.result().message


def test_a_first_attempt_leaves_pose_i_only_with_the_body_at_rest():
    """Legs that start away from Pose I can drop the body onto its tail as they swing: Pose II waits until
    the body rests (the attitude estimator's rest, which re-levels its pitch), then goes on at once."""
    fm = started()
    phi = np.repeat(fm.a.pose_i, 2)
    t = 0.0
    for _ in range(50):                              # legs at Pose I, the body still rocking from the drop
        fm.step(meas(t := t + 0.002, 0.02, 0.5, phi=phi))
        assert fm.phase == Phase.POSE_I
    rest = Measurement(t + 0.002, 0.0, 0.5, 0.0, phi, np.zeros(6), 24.0, np.ones(3, bool), False, at_rest=True)
    fm.step(rest)                                    # the estimator's rest, not the pitch rate, decides
    assert fm.phase == Phase.POSE_II


def test_a_leg_jolted_off_its_pose_while_the_body_settles_does_not_end_the_wait():
    """Once posed, Pose I waits for rest up to pose_timeout + phase_timeout, even if the settling body knocks a
    leg out of its tolerance for a while past pose_timeout."""
    fm = started()
    phi = np.repeat(fm.a.pose_i, 2)
    jolted = phi + np.r_[0.2, np.zeros(5)]
    t = 0.0
    while t < fm.cfg.pose_timeout + 0.3:
        fm.step(meas(t := t + 0.002, 0.02, 0.5, phi=phi if t < 0.5 else jolted))
        assert fm.phase == Phase.POSE_I, fm.result().message
    fm.step(meas(t + 0.002, phi=phi))                # back at its pose, the body at rest
    assert fm.phase == Phase.POSE_II


def test_a_first_attempt_whose_body_never_rests_in_pose_i_ends():
    fm = started()
    phi = np.repeat(fm.a.pose_i, 2)
    t = 0.0
    while not fm.done and t < 10.0:
        fm.step(meas(t := t + 0.002, 0.02, 0.5 if int(t / 0.1) % 2 else -0.5, phi=phi))
    assert fm.phase == Phase.ABORTED and "not at rest" in fm.result().message and fm.result().thrusts == 0
    assert t == pytest.approx(fm.cfg.pose_timeout + fm.cfg.phase_timeout, abs=0.005)


def test_thrust_phases_ascent_apex_descent_collision_fallback():
    pol = FakePolicy()
    fm = started(pol, FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm.step(meas(t := t + 0.002, 0.2, 4.0, contact=(True, True, False)))
    assert fm.phase == Phase.THRUST_II
    for k in range(fm.cfg.contact_debounce):     # one sample without contact is noise, not a lift-off
        assert fm.phase == Phase.THRUST_II
        fm.step(meas(t := t + 0.002, 0.5, 3.0, contact=(False, False, False)))
    assert fm.phase == Phase.ASCENT
    out = fm.step(meas(t := t + 0.002, 0.6, 1.0, contact=(False, False, False)))
    assert np.all(out.motor_torque == 0.0)          # legs coast in the ascent
    fm.step(meas(t := t + 0.002, 0.7, -0.01, contact=(False, False, False)))
    assert fm.phase == Phase.DESCENT and fm.a.last_apex == pytest.approx(0.7)
    fm.step(meas(t := t + 0.002, 0.5, -3.0, contact=(False, False, False)))
    assert fm.phase == Phase.DESCENT
    fm.step(meas(t := t + 0.002, fm.impact_pitch, -3.0, acc=50.0, contact=(False, False, True)))
    assert fm.phase == Phase.COLLISION and fm.result().thrusts == 1
    fm.step(meas(t := t + 0.002, fm.impact_pitch - 0.05, -1.0, acc=80.0, contact=(False, False, True)))
    assert fm.phase == Phase.COLLISION
    out = fm.step(meas(t := t + 0.002, fm.impact_pitch - 0.06, 0.3, acc=80.0, contact=(True, True, True)))
    assert fm.phase == Phase.FALLBACK and out.thrust_count == 2 and pol.begun[-1] == Phase.FALLBACK
    # The vertical front leg takes the impact passively: no front torque in the renewed thrust,
    # in its first cycle and in every one after it.
    assert np.all(out.motor_torque[4:] == 0.0) and np.all(out.motor_torque[:4] < 0.0)
    for _ in range(3):
        out = fm.step(meas(t := t + 0.002, fm.impact_pitch, 1.0, contact=(True, True, True)))
        assert fm.phase == Phase.FALLBACK and pol.phases[-1] == Phase.FALLBACK
        assert np.all(out.motor_torque[4:] == 0.0) and np.all(out.motor_torque[:4] < 0.0)


def test_fallback_reaches_down_with_legs_clear_of_the_ground():
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm.a.last_apex = 0.6
    fm._enter(Phase.COLLISION, t)
    phi = fm.pre_impact_phi
    out = fm.step(meas(t + 0.002, fm.impact_pitch, 0.5, phi=phi, contact=(False, False, True)))
    assert fm.phase == Phase.FALLBACK
    assert np.allclose(out.motor_torque[:4], -fm.cfg.reach_torque) and np.all(out.motor_torque[4:] == 0.0)


def _bounce(fm, t, apex):
    """Drive an active thrust to an apex at pitch ``apex``."""
    for _ in range(fm.cfg.contact_debounce):
        fm.step(meas(t := t + 0.002, apex - 0.05, 1.0, contact=(False, False, False)))
    fm.step(meas(t := t + 0.002, apex, -0.01, contact=(False, False, False)))
    return t


def test_a_stalled_thrust_ends_and_falls_back():
    """Pitch rate near zero for stall_time, with the legs still down: the thrust is over (-> Apex, Descent)."""
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm.step(meas(t := t + 0.002, 0.3, 3.0, contact=(True, False, False)))
    t_stall = t + 0.002
    while fm.phase == Phase.THRUST_II and t < 1.0:
        fm.step(meas(t := t + 0.002, 0.8, 0.02, contact=(True, False, False)))
    assert fm.phase == Phase.DESCENT and fm.a.last_apex == pytest.approx(0.8)
    assert t - t_stall == pytest.approx(fm.cfg.stall_time, abs=0.0021)


def test_a_pitch_rate_turned_back_for_less_than_fall_time_keeps_the_thrust():
    """A stuck toe's stick-slip turns the pitch rate back for a few samples; a fall lasting fall_time ends it."""
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm.step(meas(t := t + 0.002, 0.3, 3.0, contact=(True, False, False)))
    while t - fm.a.t_phase <= 0.1:
        fm.step(meas(t := t + 0.002, 0.9, 0.6, contact=(True, False, False)))
    short = int(fm.cfg.fall_time / 0.002) - 1
    assert short >= 1
    for _ in range(short):                            # a slip: the rate back below -rest_rate, briefly
        out = fm.step(meas(t := t + 0.002, 0.95, -0.3, contact=(True, False, False)))
        assert fm.phase == Phase.THRUST_II and np.all(out.motor_torque[:2] < 0.0)
    fm.step(meas(t := t + 0.002, 0.95, 0.4, contact=(True, False, False)))
    assert fm.phase == Phase.THRUST_II
    t_fall = t + 0.002
    while fm.phase == Phase.THRUST_II and t < 1.0:   # now the body falls back for good
        fm.step(meas(t := t + 0.002, 0.95, -0.3, contact=(True, False, False)))
    assert fm.phase == Phase.DESCENT and fm.a.last_apex == pytest.approx(0.95)
    assert t - t_fall == pytest.approx(fm.cfg.fall_time, abs=0.0021)


def test_fall_time_and_latched_debounce_are_one_period_of_a_toe_on_its_leg_spring():
    """Both defaults stand for 2 pi sqrt(m_toe / k), the stick-slip cycle of a loaded toe (Sec. V-C), with
    m_toe the leg's Rayleigh effective mass at its toe: from robot.yaml's leg_mass and leg_stiffness. A change
    of either there must bring the two defaults along."""
    from rhex_flip.control.contact_state import ContactConfig
    from rhex_flip.model.legs import leg_masses
    from rhex_flip.sim.sim_params import load_sim_params
    robot = load_robot()
    _, m_toe = leg_masses(robot)
    period = 2.0 * math.pi * math.sqrt(m_toe / robot.leg_stiffness)
    dt = load_sim_params().control_period
    assert FlipConfig().fall_time == pytest.approx(period, abs=dt / 2)
    assert ContactConfig().latched_debounce == round(period / dt)


def test_with_fall_time_zero_the_first_turned_back_sample_ends_the_thrust():
    """The paper's rule (Sec. IV-C): the thrust is over once the pitch rate is negative."""
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5, fall_time=0.0))
    _, t = to_thrust(fm)
    fm.step(meas(t := t + 0.002, 0.3, 3.0, contact=(True, False, False)))
    while t - fm.a.t_phase <= 0.1:
        fm.step(meas(t := t + 0.002, 0.9, 0.6, contact=(True, False, False)))
    fm.step(meas(t := t + 0.002, 0.95, -0.3, contact=(True, False, False)))
    assert fm.phase == Phase.DESCENT


def test_an_empty_tq_for_stall_time_ends_the_thrust():
    fm = started(FakePolicy(ok=False), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    t0 = t
    while fm.phase in (Phase.THRUST_I, Phase.THRUST_II) and t < 1.0:
        out = fm.step(meas(t := t + 0.002, 0.3, 2.0, contact=(True, True, False)))
        if out.phase in (Phase.THRUST_I, Phase.THRUST_II):
            assert np.all(out.motor_torque == 0.0)     # no allowed torque: the legs coast
    assert fm.phase == Phase.DESCENT and t - t0 <= fm.cfg.stall_time + 0.0041


@pytest.mark.parametrize("phase", [Phase.ASCENT, Phase.DESCENT, Phase.COLLISION])
def test_every_waiting_phase_times_out(phase):
    """A goal must never wait forever (e.g. an estimate stuck high after a reset: DESCENT for 60 s)."""
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm._enter(phase, t)
    while not fm.done and t < 5.0:
        fm.step(meas(t := t + 0.002, 0.75, 0.3 if phase == Phase.ASCENT else -0.0, contact=(False, False, False)))
    assert fm.phase == Phase.ABORTED and phase.name in fm.result().message
    assert t - fm.a.t_phase < 0.01 and t <= 0.06 + fm.cfg.phase_timeout + 0.05


def test_abort_on_max_thrusts():
    fm = started(FakePolicy(), FlipConfig(max_thrusts=1))
    _, t = to_thrust(fm)
    _bounce(fm, t, 0.6)
    assert fm.phase == Phase.ABORTED and "max 1" in fm.result().message


def test_abort_when_apex_does_not_grow():
    fm = started(FakePolicy(), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    fm.a.last_apex = 0.65
    _bounce(fm, t, 0.6)
    assert fm.phase == Phase.ABORTED and "not above" in fm.result().message


def _to_retry(fm, t, apex=0.6):
    """A thrust whose apex does not rise: the machine decides the retry and falls to the collision."""
    fm.a.last_apex = apex + 0.05
    t = _bounce(fm, t, apex)
    assert fm.phase == Phase.DESCENT and "retrying from rest with the tail free" in fm.result().message
    fm.step(meas(t := t + 0.002, fm.impact_pitch, -3.0, acc=50.0, contact=(False, False, True)))
    assert fm.phase == Phase.POSE_I
    return t


def test_a_stalled_pumping_retries_once_from_rest_with_the_tail_free():
    """Pumping that no longer raises the apex: fall back, lie flat (Pose I), settle, then one more thrust from
    rest that the policy begins tail_free; when that one does not flip either, the attempt ends."""
    pol = FakePolicy(tail_constrained=True)
    fm = started(pol, FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    t = _to_retry(fm, t)
    phi = np.repeat(fm.a.pose_i, 2)
    for _ in range(50):                              # legs at Pose I, the body still bouncing: no thrust
        fm.step(meas(t := t + 0.002, 0.1, 1.0, phi=phi))
        assert fm.phase == Phase.POSE_I
    rest = t + 0.002
    while fm.phase == Phase.POSE_I:
        fm.step(meas(t := t + 0.002, 0.0, 0.0, phi=phi))
    assert fm.phase == Phase.POSE_II and t - rest == pytest.approx(fm.cfg.settle_time, abs=0.0021)
    while fm.phase == Phase.POSE_II:
        out = fm.step(meas(t := t + 0.002, phi=phi))
    assert fm.phase == Phase.THRUST_I and out.thrust_count == 2 and pol.tail_free == [False, True]
    _bounce(fm, t, 1.0)
    assert fm.phase == Phase.ABORTED and "tail-free retry did not flip" in fm.result().message


def test_the_retry_also_follows_the_last_allowed_thrust():
    fm = started(FakePolicy(tail_constrained=True), FlipConfig(max_thrusts=1))
    _, t = to_thrust(fm)
    t = _bounce(fm, t, 0.6)
    assert fm.phase == Phase.DESCENT and "max 1" in fm.result().message and fm.a.retry == SETTLING


def test_a_retry_whose_body_never_rests_ends_the_attempt():
    fm = started(FakePolicy(tail_constrained=True), FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    t0 = t = _to_retry(fm, t)
    phi = np.repeat(fm.a.pose_i, 2)
    while not fm.done and t < 10.0:
        fm.step(meas(t := t + 0.002, 0.1, 0.5 if int(t / 0.1) % 2 else -0.5, phi=phi))   # rocking, never at rest
    assert fm.phase == Phase.ABORTED and "not at rest on the back" in fm.result().message
    assert t - t0 == pytest.approx(fm.cfg.pose_timeout + fm.cfg.phase_timeout, abs=0.005)


def test_no_retry_without_a_tail_constraint_to_spend_or_when_switched_off():
    for pol, cfg in ((FakePolicy(), FlipConfig(max_thrusts=5)),
                     (FakePolicy(tail_constrained=True), FlipConfig(max_thrusts=5, tail_free_retry=False))):
        fm = started(pol, cfg)
        _, t = to_thrust(fm)
        fm.a.last_apex = 0.65
        _bounce(fm, t, 0.6)
        assert fm.phase == Phase.ABORTED and "not above" in fm.result().message


def test_the_tail_free_thrust_ends_on_a_fall_as_long_as_a_stall():
    """With the tail free the rear legs raise the body while its pitch sags: a sag of fall_time goes on."""
    pol = FakePolicy(tail_constrained=True)
    fm = started(pol, FlipConfig(max_thrusts=5))
    _, t = to_thrust(fm)
    t = _to_retry(fm, t)
    phi = np.repeat(fm.a.pose_i, 2)
    while fm.phase in (Phase.POSE_I, Phase.POSE_II):
        fm.step(meas(t := t + 0.002, 0.0, 0.0, phi=phi))
    for _ in range(60):                             # 0.12 s of thrust
        fm.step(meas(t := t + 0.002, 0.3, 2.0, contact=(True, False, False)))
    t_fall = t + 0.002
    while fm.phase == Phase.THRUST_II:
        fm.step(meas(t := t + 0.002, 0.6, -0.3, contact=(True, False, False)))
    assert fm.cfg.stall_time > fm.cfg.fall_time and t - t_fall == pytest.approx(fm.cfg.stall_time, abs=0.0021)


def test_abort_on_stale_measurement():
    fm = started()
    _, t = to_thrust(fm)
    fm.step(meas(t + 0.5, 0.1, 2.0))
    assert fm.phase == Phase.ABORTED and "stale" in fm.result().message
    fm2 = started()
    _, t = to_thrust(fm2)
    fm2.step(meas(t - 0.01, 0.1, 2.0))              # time going backward
    assert fm2.phase == Phase.ABORTED


def test_cancel_and_done():
    fm = started()
    _, t = to_thrust(fm)
    fm.cancel(t, "operator")
    assert fm.phase == Phase.ABORTED and fm.done and fm.result().message == "operator"
    out = fm.step(meas(t + 0.002, 0.1, 1.0))
    assert np.all(np.isfinite(out.motor_torque)) and np.all(np.abs(out.motor_torque) < 2.0)


def test_flipped_past_tip_over():
    fm = started()
    _, t = to_thrust(fm)
    fm.step(meas(t + 0.002, fm.tip_over_pitch + fm.cfg.flip_margin + 0.01, 1.0, contact=(True, False, False)))
    assert fm.phase == Phase.FLIPPED and fm.done
    assert fm.tip_over_pitch == pytest.approx(math.pi / 2 - math.atan2(R.h, R.d))


def test_after_flip_push_coast_then_land():
    """Past FLIPPED: toes still down keep thrusting, legs in flight coast (no braking of the whirling
    legs) until the pitch is land_margin past the tail end face's far corner; then the standing pose."""
    fm = started()
    _, t = to_thrust(fm)
    p = fm.tip_over_pitch + fm.cfg.flip_margin + 0.01
    spin = np.full(6, -30.0)
    m = meas(t + 0.002, p, 3.0, contact=(True, False, False))
    m.hip_speed = spin
    out = fm.step(m)
    assert fm.phase == Phase.FLIPPED
    tq = out.motor_torque
    assert np.all(tq[:2] < 0.0) and np.all(tq[2:] == 0.0)           # rear toes push, the others coast
    assert fm.land_pitch == pytest.approx(math.pi - fm.tip_over_pitch + fm.cfg.land_margin)
    m = meas(t + 0.004, fm.land_pitch - 0.01, 2.0, contact=(False, False, False))
    m.hip_speed = spin
    assert np.all(fm.step(m).motor_torque == 0.0)
    m = meas(t + 0.006, fm.land_pitch + 0.01, 2.0, phi=np.full(6, 0.5), contact=(False, False, False))
    out = fm.step(m)
    assert np.all(out.motor_torque < 0.0)                           # PD toward stand_phi = 0
    m = meas(t + 0.008, -3.1, 0.0, phi=np.full(6, 0.5), contact=(False, False, False))  # pitch wrapped
    assert np.all(fm.step(m).motor_torque < 0.0)


@pytest.mark.parametrize("bad", ["nan_policy", "failed_policy", "nan_voltage", "nan_speed", "nan_pitch"])
def test_never_non_finite_torque(bad):
    pol = FakePolicy(torque=(math.nan, -1.0, math.inf)) if bad == "nan_policy" else FakePolicy(ok=bad != "failed_policy")
    fm = started(pol)
    _, t = to_thrust(fm)
    m = meas(t + 0.002, 0.1, 2.0)
    if bad == "nan_voltage":
        m.battery_voltage = math.nan
    if bad == "nan_speed":
        m.hip_speed[0] = math.nan
    if bad == "nan_pitch":
        m.pitch = math.nan
    out = fm.step(m)
    assert out.motor_torque.shape == (6,) and np.all(np.isfinite(out.motor_torque))
    if bad in ("nan_policy", "failed_policy"):
        assert not out.thrust.ok and np.all(out.motor_torque == 0.0)   # legs coast, no braking
    if bad == "nan_pitch":
        assert fm.phase == Phase.ABORTED


def test_torque_within_motor_limits():
    fm = started(FakePolicy(torque=(-100.0, -100.0, -100.0)))
    out, _ = to_thrust(fm)
    from rhex_flip.model.motor import motor_torque_limits
    lo, hi = motor_torque_limits(R, np.zeros(6), 24.0)
    assert np.all(out.motor_torque >= lo - 1e-9) and np.all(out.motor_torque <= hi + 1e-9)


def test_pre_impact_pose_front_leg_vertical():
    fm = FlipMachine(R, FakePolicy())
    gamma = kin.toe_angles(fm.impact_pitch, fm.pre_impact_phi[::2])
    assert gamma[2] == pytest.approx(math.pi / 2)
    _, z_b = kin.com_from_tail(R, fm.impact_pitch)
    h = kin.toe_heights(R, fm.impact_pitch, z_b, gamma)
    assert h[2] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(h[:2], fm.cfg.impact_clearance, atol=1e-6) or np.all(h[:2] > 0.0)


def _rear_alone(a=0.8, compression=0.0, stuck=True):
    hip_z = (R.d + np.asarray(R.leg_offsets)) * math.sin(a) + R.h * math.cos(a)
    gamma = kin.touch_angle(R, np.clip(hip_z, R.toe_radius, R.l))
    gamma[1:] = 0.3
    m = meas(0.0, a, 2.0, phi=np.repeat(kin.hip_angles(a, gamma), 2), contact=(True, False, False), stuck=stuck)
    m.compression = np.array([compression, np.nan, np.nan])
    return m, np.array([True, False, False])


def test_the_legs_springs_bound_the_thrust_that_keeps_the_tail_down():
    """A rear leg compressed by Thrust I pushes the hip, and the tail near it, up whatever the torque:
    the spring-loaded tail row binds where the rigid model alone would thrust, and with a stiffly
    compressed leg no torque keeps the tail down (T(q) empty: the machine coasts). The row taken as exact
    (spring_sigmas 0; its give is the next test's)."""
    from rhex_flip.control.max_thrust import MaxThrust, MaxThrustConfig
    rigid = MaxThrust(R, S, MaxThrustConfig(spring_aware=False))
    aware = MaxThrust(R, S, MaxThrustConfig(spring_sigmas=0.0))
    m, rear = _rear_alone(a=0.5, compression=0.0)
    free, relaxed = rigid.thrust(m, rear, Phase.THRUST_II), aware.thrust(m, rear, Phase.THRUST_II)
    assert free.ok and relaxed.ok and relaxed.pair_torque[0] == pytest.approx(free.pair_torque[0])
    m, rear = _rear_alone(a=0.5, compression=0.008)
    loaded = aware.thrust(m, rear, Phase.THRUST_II)
    assert loaded.ok and loaded.active_constraints & 1024           # ACTIVE_TAIL_NORMAL_SPRING binds
    assert abs(loaded.pair_torque[0]) < 0.5 * abs(free.pair_torque[0])   # less thrust than the rigid model allows
    m, rear = _rear_alone(a=0.5, compression=0.012)
    assert not aware.thrust(m, rear, Phase.THRUST_II).ok and rigid.thrust(m, rear, Phase.THRUST_II).ok


def _tail_down_limit(policy, a=0.5) -> float:
    """The largest rear-leg compression at which the policy still finds a thrust with the rear legs alone."""
    lo, hi = 0.0, 0.03
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        m, rear = _rear_alone(a=a, compression=mid)
        lo, hi = (mid, hi) if policy.thrust(m, rear, Phase.THRUST_II).ok else (lo, mid)
    return lo


def test_the_spring_row_gives_way_by_its_error_and_no_further():
    """spring_sigmas: T(q) stays open to a stiffer compression than the exact row allows, and at its new limit
    the thrust is one whose tail force the exact spring-loaded model puts at minus the give,
    spring_sigmas x spring_sigma x |dF_zc/dC| (the pair's force error carried to the tail)."""
    from rhex_flip.control.max_thrust import SPRING_SIGMA, MaxThrust, MaxThrustConfig
    from rhex_flip.model import dynamics as dyn
    exact = _tail_down_limit(MaxThrust(R, S, MaxThrustConfig(spring_sigmas=0.0)))
    policy = MaxThrust(R, S, MaxThrustConfig(spring_sigmas=3.0))
    given = _tail_down_limit(policy)
    assert 0.0 < exact < given
    m, rear = _rear_alone(a=0.5, compression=given)
    tau = policy.thrust(m, rear, Phase.THRUST_II).pair_torque
    gamma = kin.toe_angles(m.pitch, m.pair_angle())
    spring = dyn.spring_loaded(R, S, m.pitch, m.pitch_rate, gamma, rear, m.compression, True)
    per_spring = dyn.tail_force_per_spring(R, S, m.pitch, m.pitch_rate, gamma, rear, m.compression, True)
    give = 3.0 * SPRING_SIGMA * float(np.linalg.norm(per_spring))
    assert give > 1.0 and dict(zip(spring.names, spring(tau)))["F_zc"] == pytest.approx(-give, rel=1e-3)


def test_a_flipped_machine_never_thrusts_a_robot_back_below_the_tip_over():
    """Put back on its back after a flip (by hand, or a sim reset), the robot is not thrust over again."""
    pol = FakePolicy()
    fm = started(pol)
    fm.step(meas(0.0, pitch=fm.tip_over_pitch + 0.1))
    assert fm.phase == Phase.FLIPPED and fm.result().success
    fm.step(meas(0.002, pitch=fm.tip_over_pitch + 0.2))       # still pushing with the toes down
    pushes = len(pol.phases)
    assert pushes >= 1 and set(pol.phases) == {Phase.FLIPPED}
    fm.release()
    for k in range(10):                                      # lying on its back again, toes down
        out = fm.step(meas(0.004 + 0.002 * k, pitch=0.0))
        assert out.thrust is None and fm.phase == Phase.FLIPPED
    assert len(pol.phases) == pushes


def test_missed_cycles_abort_a_thrust_only_after_the_stale_timeout():
    fm = started()
    _, t = to_thrust(fm)
    fm.missed(t + FlipConfig().stale_timeout - 0.002)   # a hiccup: rode out
    assert fm.phase == Phase.THRUST_I
    fm.missed(t + FlipConfig().stale_timeout + 0.002)
    assert fm.phase == Phase.ABORTED and "stale" in fm.result().message


def test_before_the_thrust_missed_cycles_abort_only_after_the_pose_timeout():
    cfg = FlipConfig()
    fm = started()
    fm.step(meas(0.0, phi=np.zeros(6)))
    fm.missed(cfg.stale_timeout + 0.01)
    fm.missed(cfg.pose_timeout - 0.002)
    assert fm.phase == Phase.POSE_I
    fm.missed(cfg.pose_timeout + 0.002)
    assert fm.phase == Phase.ABORTED and f"for over {cfg.pose_timeout} s" in fm.result().message


@pytest.mark.parametrize("phase", [Phase.POSE_I, Phase.POSE_II])
def test_a_gap_before_the_thrust_restarts_the_pose_phase_and_the_flip_goes_on(phase):
    cfg = FlipConfig()
    pol = FakePolicy()
    fm = started(pol)
    phi = np.zeros(6) if phase == Phase.POSE_I else np.repeat(fm.a.pose_i, 2)
    fm.step(meas(0.0, phi=phi))
    assert fm.phase == phase
    t = 0.0
    while t < cfg.preload_time / 2:   # partway into the phase, sample by sample
        t += 0.002
        fm.step(meas(t, phi=phi))
    t_gap = t + cfg.stale_timeout + 0.03
    fm.step(meas(t_gap, phi=phi))
    assert fm.phase == phase and fm.a.t_phase == t_gap and fm.a.posing_gaps == 1
    if phase == Phase.POSE_II:   # the preload is timed anew from the gap, then the thrust starts
        fm.step(meas(t_gap + cfg.preload_time - 0.002, phi=phi))
        assert fm.phase == Phase.POSE_II
        fm.step(meas(t_gap + cfg.preload_time + 0.002, phi=phi))
        assert fm.phase == Phase.THRUST_I and pol.begun == [Phase.THRUST_I]


def test_gaps_before_the_thrust_beyond_their_count_abort():
    cfg = FlipConfig()
    fm = started()
    t = 0.0
    for _ in range(cfg.posing_gaps):
        fm.step(meas(t, phi=np.zeros(6)))
        t += cfg.stale_timeout + 0.01
    fm.step(meas(t, phi=np.zeros(6)))
    assert fm.phase == Phase.POSE_I
    fm.step(meas(t + cfg.stale_timeout + 0.01, phi=np.zeros(6)))
    assert fm.phase == Phase.ABORTED and "stale" in fm.result().message


def test_time_going_back_before_the_thrust_aborts():
    fm = started()
    fm.step(meas(0.1, phi=np.zeros(6)))
    fm.step(meas(0.09, phi=np.zeros(6)))
    assert fm.phase == Phase.ABORTED and "stale" in fm.result().message


def flipped(pol=None):
    """A machine just past the tip-over (FLIPPED), with the rear toes down."""
    fm = started(pol)
    _, t = to_thrust(fm)
    t += 0.002
    fm.step(meas(t, fm.tip_over_pitch + fm.cfg.flip_margin + 0.001, 0.2, contact=(True, False, False)))
    assert fm.phase == Phase.FLIPPED and fm.done and fm.result().success
    return fm, t


def test_a_flip_is_final_only_once_past_the_tail_end_face():
    """FLIPPED is the tip-over about the tail corner; the outcome is final (finished) once the body is past
    the end face's far corner (landing), since until then it can still fall back."""
    fm, t = flipped()
    assert not fm.finished and np.isclose(fm.result().t_end, t)
    for k, p in enumerate(np.linspace(fm.tip_over_pitch + 0.1, fm.land_pitch + 0.01, 20)):
        fm.step(meas(t + 0.002 * (k + 1), p, 3.0, contact=(False, False, False)))
    assert fm.phase == Phase.FLIPPED and fm.finished and fm.result().success
    assert np.isclose(fm.result().t_end, t)          # the flip's time is the tip-over's


def test_a_flip_that_falls_back_over_the_tail_corner_before_the_landing_is_no_flip():
    """The apex just past the tip-over, the tail lifted: the body can rock back (carpet's random draw 189
    did). The machine then says so, and the attempt ends without success."""
    fm, t = flipped()
    fm.step(meas(t + 0.002, fm.tip_over_pitch - 0.5 * fm.cfg.flip_margin, -0.5, contact=(True, False, False)))
    assert fm.phase == Phase.FLIPPED and not fm.finished     # within the hysteresis: not yet
    out = fm.step(meas(t + 0.004, fm.tip_over_pitch - 1.5 * fm.cfg.flip_margin, -0.5, contact=(True, False, False)))
    assert fm.phase == Phase.ABORTED and fm.finished and not fm.result().success
    assert "fell back" in fm.result().message and out.thrust is None
    assert np.isclose(fm.result().t_end, t + 0.004)


def test_a_body_at_rest_on_its_tail_end_face_is_no_flip():
    fm, t = flipped()
    p = 0.5 * (fm.tip_over_pitch + fm.land_pitch)
    while fm.phase == Phase.FLIPPED:
        t += 0.002
        fm.step(meas(t, p, 0.0, contact=(False, False, False)))
        assert t < 2 * fm.cfg.phase_timeout
    assert t > fm.cfg.phase_timeout and "end face" in fm.result().message and not fm.result().success


def test_measurements_lost_between_the_tip_over_and_the_landing_leave_the_outcome_unknown():
    fm, t = flipped()
    fm.missed(t + fm.cfg.stale_timeout - 0.002)
    assert fm.phase == Phase.FLIPPED
    fm.missed(t + fm.cfg.stale_timeout + 0.002)
    assert fm.phase == Phase.ABORTED and "after the tip-over" in fm.result().message


def test_a_released_flip_keeps_its_outcome():
    """After the owner has gone (the goal answered), the robot put back on its back is not a fall-back."""
    fm, t = flipped()
    fm.release()
    fm.step(meas(t + 0.002, 0.0, -1.0))
    fm.missed(t + 1.0)
    assert fm.phase == Phase.FLIPPED and fm.result().success
