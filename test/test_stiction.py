"""Toe-contact and rear-toe stiction detector (paper Sec. V-C), fed synthetic signals."""
import math

import numpy as np
import pytest

from rhex_flip.control.stiction import StictionDetector
from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot, load_surface

R = load_robot()
S = load_surface("linoleum")


def hips_for(pitch, gamma3):
    return np.repeat(kin.hip_angles(pitch, np.asarray(gamma3, float)), 2)


def touching_gamma(pitch, leg):
    """Toe angle at which leg ``leg`` just touches the ground with the tail down."""
    _, z_b = kin.com_from_tail(R, pitch)
    hip_z = z_b + R.leg_offsets[leg] * math.sin(pitch)
    return math.asin(min(hip_z / R.l, 1.0))


def test_contacts_from_kinematics():
    det = StictionDetector(R, S)
    a = 0.1
    g = [touching_gamma(a, i) for i in range(3)]
    assert det.contacts(a, hips_for(a, g)).all()
    # Front toe lifted 5 cm (toe angle smaller): out of contact; others still down.
    g_up = list(g)
    g_up[2] = math.asin(max(math.sin(g[2]) - 0.05 / R.l, 0.0))
    assert det.contacts(a, hips_for(a, g_up)).tolist() == [True, True, False]


def _armed_state(pitch=0.6):
    """Front and middle legs folded away (toe angle ~0: toes far above the ground); rear toe down."""
    return hips_for(pitch, [touching_gamma(pitch, 0), 0.0, 0.0])


def test_unarmed_below_stiction_pitch_or_with_legs_down():
    det = StictionDetector(R, S)
    low = S.stiction_pitch - 0.05
    e = det.update(low, 2.0, 0.0, _armed_state(low))
    e = det.update(low, 2.0, 500.0, _armed_state(low))
    assert not e.armed and not e.rear_toe_stuck and e.evidence == 0.0
    # Beyond the pitch but the middle leg still on the ground: not armed.
    a = S.stiction_pitch + 0.05
    hips = hips_for(a, [touching_gamma(a, 0), touching_gamma(a, 1), 0.0])
    det.update(a, 2.0, -10.0, hips)
    assert not det.update(a, 2.0, 500.0, hips).rear_toe_stuck


def test_switch_on_sharp_rise_of_pitch_acceleration_and_latch():
    det = StictionDetector(R, S)
    a, hips = 0.6, _armed_state(0.6)
    jump = S.stiction_alpha_dd_jump
    for acc in (-20.0, -25.0, -22.0):
        e = det.update(a, 3.0, acc, hips)
        assert e.armed and not e.rear_toe_stuck
    e = det.update(a, 3.0, -25.0 + 0.9 * jump, hips)
    assert not e.rear_toe_stuck and e.evidence == pytest.approx(0.9 * jump)
    e = det.update(a, 3.0, -25.0 + 1.1 * jump, hips)
    assert e.rear_toe_stuck
    # Stick-slip chatter (acceleration falling back) must not toggle the model.
    assert det.update(a, 3.0, -30.0, hips).rear_toe_stuck


def test_disarm_resets_when_falling_back():
    det = StictionDetector(R, S)
    a, hips = 0.6, _armed_state(0.6)
    det.update(a, 3.0, -30.0, hips)
    assert det.update(a, 3.0, 0.0, hips).rear_toe_stuck
    e = det.update(a, -1.0, 0.0, hips)          # pitch rate negative: the thrust is over
    assert not e.armed and not e.rear_toe_stuck


def test_per_surface_thresholds_are_read():
    for name in ("linoleum", "carpet", "asphalt", "packed_dirt"):
        s = load_surface(name)
        e = StictionDetector(R, s).update(0.0, 0.0, 0.0, np.zeros(6))
        assert e.threshold == s.stiction_alpha_dd_jump > 0.0
        assert 0.0 < s.stiction_pitch < 0.6
