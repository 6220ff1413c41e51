"""The start gate the node and the closed loop share: upside down, on its back, at rest."""
import math

import pytest

from rhex_flip.control.start_gate import StartGate, StartGateConfig, propped_pitch
from rhex_flip.model.params import load_robot

R = load_robot()
DT = 0.002


def _feed(gate, seconds, pitch=0.0, rate=0.0, up_z=-1.0, t0=0.0):
    n = int(round(seconds / DT))
    for k in range(n):
        gate.update(t0 + k * DT, pitch, rate, up_z, DT)
    return t0 + n * DT


def test_refuses_before_data_and_before_rest_time():
    gate = StartGate(R)
    assert gate.refusal() == "no sensor data yet"
    _feed(gate, 0.1)
    assert gate.refusal() == "not at rest"
    _feed(gate, 0.2, t0=0.1)
    assert gate.refusal() == ""


def test_motion_restarts_the_rest_time():
    gate = StartGate(R)
    t = _feed(gate, 0.5)
    t = _feed(gate, 0.2, rate=1.0, t0=t)     # the low-passed rate rises above rest_rate
    assert gate.refusal() == "not at rest"
    t = _feed(gate, 0.15, t0=t)
    assert gate.refusal() == "not at rest"   # the low-pass decays, then 0.2 s of rest are needed again
    _feed(gate, 0.4, t0=t)
    assert gate.refusal() == ""


@pytest.mark.parametrize("pitch, up_z", [(0.0, 0.9), (0.0, -0.5), (0.5, -1.0), (-0.5, -1.0),
                                          (math.nan, -1.0), (0.0, math.nan)])
def test_refuses_unless_on_its_back(pitch, up_z):
    gate = StartGate(R)
    _feed(gate, 0.5, pitch=pitch, up_z=up_z)
    assert gate.refusal().startswith("not lying on its back")


def test_a_robot_propped_on_its_front_legs_may_start():
    """A fall can leave it propped up to a front leg's length: asin(l / (d + front hip offset))."""
    limit = propped_pitch(R)
    assert limit == pytest.approx(math.asin(R.l / (R.d + R.leg_offsets[2])))
    gate = StartGate(R)
    _feed(gate, 0.5, pitch=limit - 0.01)
    assert gate.refusal() == ""
    strict = StartGate(R, StartGateConfig(max_pitch=0.1))
    _feed(strict, 0.5, pitch=0.15)
    assert "at most 0.10" in strict.refusal()


@pytest.mark.parametrize("pitch, up_z, on_back", [(0.0, -1.0, True), (0.0, 1.0, False), (0.0, -0.5, False),
                                                  (math.pi, 1.0, False), (math.nan, -1.0, False)],
                         ids=["on its back", "upright", "on its side", "flipped", "no estimate"])
def test_on_back_and_at_rest_are_what_auto_right_reads(pitch, up_z, on_back):
    gate = StartGate(R)
    assert not gate.on_back() and not gate.at_rest()
    _feed(gate, 0.5, pitch=pitch, up_z=up_z)
    assert gate.on_back() is on_back and gate.at_rest()
    assert (gate.refusal() == "") is on_back
