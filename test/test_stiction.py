"""Toe contact and rear-toe stiction (control.contact_state, control.stiction), fed synthetic states."""
import math

import numpy as np
import pytest

from rhex_flip.control.contact_state import ContactConfig, ToeContactDetector, chain
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot, load_surface

R = load_robot()
DT = 0.002


def hips_for(pitch, gamma3):
    return np.repeat(kin.hip_angles(pitch, np.asarray(gamma3, float)), 2)


def touching_gamma(pitch, leg, compression=0.0):
    """Toe angle at which leg ``leg`` touches the ground with the tail down, compressed by ``compression``."""
    _, z_b = kin.com_from_tail(R, pitch)
    hip_z = z_b + R.leg_offsets[leg] * math.sin(pitch)
    return math.asin((hip_z - R.toe_radius) / (R.l - R.toe_radius - compression))


def _armed_state(pitch=0.6):
    """Front and middle legs folded away (toe angle ~0: toes far above the ground); rear toe down."""
    return hips_for(pitch, [touching_gamma(pitch, 0), 0.0, 0.0])


def update(det, pitch, rate, acc, hips, speeds=np.zeros(6), v=(0.0, 0.0, 0.0), sigma=0.01):
    return det.update(pitch, rate, acc, np.asarray(v, float), sigma, hips, speeds, DT)


def test_contacts_from_kinematics():
    det = ToeContactDetector(R)
    a = 0.1
    g = [touching_gamma(a, i) for i in range(3)]
    assert det.contacts(a, hips_for(a, g)).all()
    g_up = list(g)                     # front toe lifted 5 cm (toe angle smaller): out of contact
    g_up[2] = math.asin(max(math.sin(g[2]) - 0.05 / R.l, 0.0))
    assert det.contacts(a, hips_for(a, g_up)).tolist() == [True, True, False]


def test_compression_is_read_from_the_toe_angle_with_the_tail_down():
    a = 0.5
    for delta in (0.0, 0.006, 0.015):
        hips = hips_for(a, [touching_gamma(a, 0, delta), 0.0, 0.0])
        comp, _, _ = chain(R, a, 0.0, np.zeros(3), 0.0, hips, np.zeros(6), DT, 0.0)
        assert comp[0] == pytest.approx(delta, abs=1e-9)


def test_toe_speed_is_the_contact_points_velocity_along_the_ground():
    """The chain's toe speed equals the finite difference of the rolling toe's material contact point."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, ad = rng.uniform(0.2, 1.0), rng.uniform(-2, 5)
        vy, phid = rng.uniform(-0.5, 0.5), rng.uniform(-20, 5)
        delta = rng.uniform(0.0, 0.015)
        e_y = R.d * math.cos(a) - R.h * math.sin(a)
        vz = ad * e_y           # tail down: the COM rises with the pitch about the tail corner

        def rear(t):
            """Rear toe centre x and leg angle at time t (tail sliding at vy - ..., COM on the tail chain)."""
            al = a + ad * t
            ey, ez = kin.com_from_tail(R, al)
            hip = np.array([vy * t + R.leg_offsets[0] * math.cos(al), ez + R.leg_offsets[0] * math.sin(al)])
            g0 = touching_gamma(a, 0, delta)
            phi = float(kin.hip_angles(a, g0)) + phid * t
            g = float(kin.toe_angles(al, phi))
            l_c = (hip[1] - R.toe_radius) / math.sin(g)
            return hip[0] + l_c * math.cos(g), g

        (x1, g1), (x0, g0) = rear(1e-6), rear(-1e-6)
        gd = (g1 - g0) / 2e-6
        fd = (x1 - x0) / 2e-6 - R.toe_radius * gd     # the centre's speed, then the rolling toe's contact point
        hips = hips_for(a, [touching_gamma(a, 0, delta), 0.0, 0.0])
        _, speed, sigma = chain(R, a, ad, np.array([vy, 0.0, vz]), 0.01, hips, np.full(6, phid), DT, 0.0)
        assert speed[0] == pytest.approx(fd, abs=1e-5)
        assert sigma[0] > 0.01


def test_after_a_lost_sample_the_encoder_speed_is_extrapolated_half_a_period_not_a_whole_one():
    """The encoders' speed is their mean over the last period; moved to the sample's time along the slope
    since the previous sample. After a lost sample (two periods since it) the slope spans two periods: on a
    hip speed ramp the toe speed is then that of the true hip speed, as without the loss, and the sigma the
    same up to the smaller extrapolation (it used to extrapolate a whole period and halve both sigmas)."""
    a, ramp = 0.6, 500.0                      # [rad/s^2] the hips accelerating, as in a thrust
    hips = _armed_state(a)
    reference = []
    for lose in (False, True):
        det, t = ToeContactDetector(R), 0.0
        for k in range(1, 6):
            t = k * DT
            if lose and k == 4:
                continue
            mean = np.full(6, -ramp * (t - DT / 2))   # the count difference over the last period
            e = det.update(a, 1.0, 0.0, np.zeros(3), 0.01, hips, mean, 2 * DT if lose and k == 5 else DT)
        reference.append(e)
    _, true_speed, true_sigma = chain(R, a, 1.0, np.zeros(3), 0.01, hips, np.full(6, -ramp * t), DT,
                                      R.gyro_noise_density / math.sqrt(2 * DT))
    regular, after_gap = reference
    assert regular.toe_speed[0] == pytest.approx(true_speed[0], abs=1e-9)
    assert after_gap.toe_speed[0] == pytest.approx(true_speed[0], abs=1e-9)
    assert after_gap.toe_speed_sigma[0] == pytest.approx(regular.toe_speed_sigma[0], rel=0.15)


def test_sigma_grows_with_the_velocity_sigma():
    a, hips = 0.6, _armed_state(0.6)
    low = chain(R, a, 1.0, np.zeros(3), 0.001, hips, np.zeros(6), DT, 0.01)[2][0]
    high = chain(R, a, 1.0, np.zeros(3), 0.05, hips, np.zeros(6), DT, 0.01)[2][0]
    assert high > 5 * low > 0.0


def test_kinematic_stick_needs_debounce_samples_at_rest_and_slides_again():
    """With the middle legs down too: debounce samples to stick, as many to slide."""
    det = ToeContactDetector(R, ContactConfig(method="kinematic", debounce=3, latched_debounce=10))
    a = 0.2
    hips = hips_for(a, [touching_gamma(a, 0), touching_gamma(a, 1), 0.0])
    # The toe at rest: v_b = 0, no pitch rate, no hip speed.
    seen = [update(det, a, 0.0, 0.0, hips).rear_toe_stuck for _ in range(4)]
    assert seen == [False, False, True, True]
    # Sliding forward at 0.3 m/s (10 sigma): two samples are not enough, the third switches.
    seen = [update(det, a, 0.0, 0.0, hips, v=(0.3, 0.0, 0.0)).rear_toe_stuck for _ in range(3)]
    assert seen == [True, True, False]
    e = update(det, a, 0.0, 0.0, hips, v=(0.3, 0.0, 0.0))
    assert e.evidence > e.threshold and e.toe_speed[0] == pytest.approx(0.3, abs=1e-6) and e.armed


def test_a_stick_with_the_rear_legs_alone_is_latched_against_stick_slip_chatter():
    """The paper latches its detector once the rear toes stick; here a slip must outlast latched_debounce."""
    det = ToeContactDetector(R, ContactConfig(method="kinematic", debounce=3, latched_debounce=10))
    a, hips = 0.6, _armed_state(0.6)
    assert [update(det, a, 0.0, 0.0, hips).rear_toe_stuck for _ in range(3)][-1] and det.latched
    burst = [update(det, a, 0.0, 0.0, hips, v=(0.3, 0.0, 0.0)).rear_toe_stuck for _ in range(9)]
    assert all(burst)                                  # a 9-sample slip burst: still the stuck-toe model
    assert update(det, a, 0.0, 0.0, hips).rear_toe_stuck
    slide = [update(det, a, 0.0, 0.0, hips, v=(0.3, 0.0, 0.0)).rear_toe_stuck for _ in range(10)]
    assert slide[-2] and not slide[-1] and not det.latched   # the tenth sliding sample ends the stick


def test_kinematic_stick_forgotten_when_the_rear_leg_leaves_the_ground():
    det = ToeContactDetector(R, ContactConfig(debounce=1))
    a, hips = 0.6, _armed_state(0.6)
    assert update(det, a, 0.0, 0.0, hips).rear_toe_stuck
    e = update(det, a, 0.0, 0.0, hips_for(a, [0.0, 0.0, 0.0]))
    assert not e.rear_toe_stuck and not e.in_contact.any() and np.isnan(e.toe_speed).all()


def test_acceleration_unarmed_below_arming_pitch_or_with_legs_down():
    cfg = ContactConfig(method="acceleration")
    det = ToeContactDetector(R, cfg)
    low = cfg.arming_pitch - 0.05
    update(det, low, 2.0, 0.0, _armed_state(low))
    e = update(det, low, 2.0, 500.0, _armed_state(low))
    assert not e.armed and not e.rear_toe_stuck and e.evidence == 0.0
    a = cfg.arming_pitch + 0.05      # beyond the pitch but the middle leg still on the ground: not armed
    hips = hips_for(a, [touching_gamma(a, 0), touching_gamma(a, 1), 0.0])
    update(det, a, 2.0, -10.0, hips)
    assert not update(det, a, 2.0, 500.0, hips).rear_toe_stuck


def test_acceleration_switches_on_a_sharp_rise_of_pitch_acceleration_and_latches():
    cfg = ContactConfig(method="acceleration")
    det = ToeContactDetector(R, cfg)
    a, hips = 0.6, _armed_state(0.6)
    jump = cfg.alpha_dd_jump
    for acc in (-20.0, -25.0, -22.0):
        e = update(det, a, 3.0, acc, hips)
        assert e.armed and not e.rear_toe_stuck
    e = update(det, a, 3.0, -25.0 + 0.9 * jump, hips)
    assert not e.rear_toe_stuck and e.evidence == pytest.approx(0.9 * jump)
    assert update(det, a, 3.0, -25.0 + 1.1 * jump, hips).rear_toe_stuck
    assert update(det, a, 3.0, -30.0, hips).rear_toe_stuck        # chatter does not toggle the model
    e = update(det, a, -1.0, 0.0, hips)                            # pitch rate negative: the thrust is over
    assert not e.armed and not e.rear_toe_stuck


def test_no_surface_carries_a_stiction_threshold():
    """The paper hand-tunes its detector per surface; here no surface file holds detector settings."""
    for name in ("linoleum", "carpet", "asphalt", "packed_dirt", "linoleum_scaled", "thin_grass", "thick_grass"):
        assert not any("stiction" in f for f in vars(load_surface(name)))


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="stiction_method"):
        ContactConfig(method="magic")
