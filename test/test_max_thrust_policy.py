"""The maximal-thrust policy as thrust_optimizer runs it: measurement -> tau*, refusals, bad input."""
import dataclasses
import math

import numpy as np
import pytest

from rhex_flip.bench.operating_region import random_state
from rhex_flip.control.flip_machine import Measurement, Phase
from rhex_flip.control.max_thrust import MODEL_CODE, MaxThrust, MaxThrustConfig, contact_model
from rhex_flip.model import kinematics as kin
from rhex_flip.model.dynamics import Contact, ModelStatus
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.model.thrust_lp import LPStatus, METHODS, torque_box
from rhex_flip.spec import ParameterError

ROBOT = load_robot()
LINO = load_surface("linoleum")


def _measurement(alpha=0.3, alpha_dot=1.0, phi=(math.pi,) * 3, phi_dot=(0.0,) * 3, v_s=24.0, stuck=False):
    return Measurement(0.0, alpha, alpha_dot, 0.0, np.repeat(np.asarray(phi, float), 2),
                       np.repeat(np.asarray(phi_dot, float), 2), v_s, np.ones(3, bool), stuck, np.zeros(3))


@pytest.mark.parametrize("contact", [Contact.SLIDING, Contact.STUCK_REAR])
def test_allowed_torques_keep_the_tail_down_in_both_models(contact):
    rng = np.random.default_rng(11)
    policy = MaxThrust(ROBOT, LINO)
    accepted = 0
    for _ in range(200):
        st = random_state(ROBOT, rng, contact)
        m = st.measurement()
        cmd = policy.thrust(m, st.in_contact, Phase.THRUST_I)
        assert cmd.contact_model == MODEL_CODE[contact] == MODEL_CODE[contact_model(m, st.in_contact)]
        if not cmd.ok:
            assert cmd.status == LPStatus.INFEASIBLE.value and not np.any(cmd.pair_torque)
            continue
        accepted += 1
        lo, hi = torque_box(ROBOT, LINO, st.phi_dot, st.v_s)
        assert (cmd.pair_torque >= lo - 1e-9).all() and (cmd.pair_torque <= hi + 1e-9).all()
        assert cmd.pair_torque[~st.in_contact] == pytest.approx(0.0)
        assert cmd.predicted_tail_normal_force >= -1e-9 and math.isfinite(cmd.predicted_pitch_acceleration)
        problem = policy.problem(m, st.in_contact, contact)
        assert "F_zc,spring>=0" in problem.names   # the spring-loaded tail row is there, uncompressed legs
    assert accepted > 100


def test_solvers_agree():
    rng = np.random.default_rng(12)
    for _ in range(50):
        st = random_state(ROBOT, rng, Contact.SLIDING)
        cmds = [MaxThrust(ROBOT, LINO, MaxThrustConfig(method=k)).thrust(st.measurement(), st.in_contact, Phase.THRUST_I)
                for k in METHODS]
        assert len({c.ok for c in cmds}) == 1
        if cmds[0].ok:
            for c in cmds[1:]:
                assert c.pair_torque == pytest.approx(cmds[0].pair_torque, abs=1e-5)


def test_a_jamming_state_is_refused_with_zero_torque():
    alpha = 0.5                                    # rear toe steep ahead of its hip: inside the friction cone
    phi = kin.hip_angles(alpha, [1.45, -0.5, -0.5])
    cmd = MaxThrust(ROBOT, LINO).thrust(_measurement(alpha=alpha, phi=phi), np.array([True, False, False]),
                                        Phase.THRUST_I)
    assert not cmd.ok and cmd.status == ModelStatus.JAMMING.value and not np.any(cmd.pair_torque)


def test_a_state_whose_tail_must_lift_has_no_allowed_torque():
    rng = np.random.default_rng(13)
    st = random_state(ROBOT, rng, Contact.SLIDING, alpha_dot_range=(14.0, 15.0))
    cmd = MaxThrust(ROBOT, LINO).thrust(st.measurement(), st.in_contact, Phase.THRUST_I)
    assert not cmd.ok and cmd.status == LPStatus.INFEASIBLE.value


@pytest.mark.parametrize("field, value", [("pitch", float("nan")), ("battery_voltage", 0.0),
                                          ("hip_speed", np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]))])
def test_bad_measurements_give_zero_torque_and_say_why(field, value):
    rng, policy = np.random.default_rng(15), MaxThrust(ROBOT, LINO)
    st = random_state(ROBOT, rng, Contact.SLIDING)
    while not policy.thrust(st.measurement(), st.in_contact, Phase.THRUST_I).ok:   # a state with a thrust
        st = random_state(ROBOT, rng, Contact.SLIDING)
    cmd = policy.thrust(dataclasses.replace(st.measurement(), **{field: value}), st.in_contact, Phase.THRUST_I)
    assert not cmd.ok and cmd.status.startswith("bad input") and not np.any(cmd.pair_torque), cmd.status


def test_an_unknown_solver_is_refused_at_construction():
    with pytest.raises(ParameterError, match="cplex"):
        MaxThrustConfig(method="cplex")


def test_a_tail_free_thrust_spends_the_tail_constraint():
    """The machine's retry (begin(tail_free=True)): the rigid model's T(q) alone, no spring-loaded row; the rear
    legs alone get the motor limit (14); a tail-constrained thrust begun after it has both rows again."""
    rng, policy = np.random.default_rng(16), MaxThrust(ROBOT, LINO)
    st = random_state(ROBOT, rng, Contact.SLIDING)
    m = st.measurement()
    policy.begin(m, Phase.THRUST_I, tail_free=True)
    assert "F_zc,spring>=0" not in policy.problem(m, st.in_contact, Contact.SLIDING).names
    rear = np.array([True, False, False])
    cmd = policy.thrust(m, rear, Phase.THRUST_II)
    lo, _ = torque_box(ROBOT, LINO, m.pair_speed(), m.battery_voltage)
    assert cmd.ok and cmd.status == "tail_free" and cmd.pair_torque == pytest.approx([lo[0], 0.0, 0.0])
    policy.begin(m, Phase.FALLBACK)
    assert "F_zc,spring>=0" in policy.problem(m, st.in_contact, Contact.SLIDING).names
    assert policy.thrust(m, rear, Phase.FALLBACK).status != "tail_free"
