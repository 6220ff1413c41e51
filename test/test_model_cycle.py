"""The full control cycle: measured state -> tau* and duties, refusals, and bad input."""
import math

import numpy as np
import pytest

from rhex_flip.bench.operating_region import random_state
from rhex_flip.model import kinematics as kin
from rhex_flip.model import motor
from rhex_flip.model.cycle import MeasuredState, maximal_thrust
from rhex_flip.model.dynamics import Contact, ModelStatus
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.model.thrust_lp import LPStatus, METHODS, torque_box
from rhex_flip.spec import ParameterError

ROBOT = load_robot()
LINO = load_surface("linoleum")


def _state(**kw):
    base = dict(alpha=0.3, alpha_dot=1.0, phi=np.full(3, math.pi), phi_dot=np.zeros(3), v_s=24.0)
    base.update(kw)
    return MeasuredState(**base)


@pytest.mark.parametrize("contact", [Contact.SLIDING, Contact.STUCK_REAR])
def test_cycle_gives_allowed_torques_and_their_duties(contact):
    rng = np.random.default_rng(11)
    accepted = 0
    for _ in range(200):
        st = random_state(ROBOT, rng, contact)
        res = maximal_thrust(ROBOT, LINO, st, contact)
        if not res.ok:
            assert res.lp_status is LPStatus.INFEASIBLE and res.tau is None and res.duty is None
            continue
        accepted += 1
        lo, hi = torque_box(ROBOT, LINO, st.phi_dot, st.v_s)
        assert (res.tau >= lo - 1e-9).all() and (res.tau <= hi + 1e-9).all()
        assert res.thrust.forces["F_zc"] >= -1e-9
        assert all(res.thrust.forces[f"F_{i + 1}"] >= -1e-9 for i in range(3))
        assert res.tau[~res.model.in_contact] == pytest.approx(0.0)
        n = ROBOT.motors_per_pair
        back = motor.torque_from_duty(ROBOT, res.duty, np.repeat(st.phi_dot, n), st.v_s)
        assert back == pytest.approx(np.repeat(res.tau / n, n), abs=1e-9)
        assert (np.abs(res.duty) <= 1.0).all()
    assert accepted > 100


def test_cycle_methods_agree():
    rng = np.random.default_rng(12)
    for _ in range(50):
        st = random_state(ROBOT, rng, Contact.SLIDING)
        results = [maximal_thrust(ROBOT, LINO, st, Contact.SLIDING, method=m) for m in METHODS]
        assert len({r.ok for r in results}) == 1
        if results[0].ok:
            for r in results[1:]:
                assert r.tau == pytest.approx(results[0].tau, abs=1e-5)


def test_cycle_with_the_body_in_the_air_needs_its_height():
    alpha, gamma = 0.2, np.full(3, 0.5)             # rear toe ahead of its hip, outside the friction cone
    z_b = ROBOT.l * math.sin(0.5) - ROBOT.leg_offsets[0] * math.sin(alpha) + 0.001   # rear toe 1 mm up
    st = _state(alpha=alpha, z_b=z_b, phi=kin.hip_angles(alpha, gamma))
    res = maximal_thrust(ROBOT, LINO, st, Contact.FREE)
    assert res.ok and res.model.contact is Contact.FREE and res.model.in_contact.tolist() == [True, False, False]
    assert "F_zc>=0" not in res.thrust.active
    # its ground force acts behind the COM: pushing would pitch the nose down, so the LP leaves it idle
    assert res.tau[0] == pytest.approx(0.0, abs=1e-12) and "F_1>=0" in res.thrust.active
    with pytest.raises(ParameterError, match="z_b"):
        maximal_thrust(ROBOT, LINO, _state(alpha=alpha), Contact.FREE)
    with pytest.raises(ParameterError, match="z_b"):
        maximal_thrust(ROBOT, LINO, _state(alpha=alpha, z_b=0.01), Contact.FREE)   # body below the ground


def test_cycle_refuses_a_jamming_state():
    alpha = 0.5                                    # rear toe steep ahead of its hip: inside the cone
    ez = kin.com_from_tail(ROBOT, alpha)[1]
    hip_z = ez + ROBOT.leg_offsets[0] * math.sin(alpha)
    phi = kin.hip_angles(alpha, [1.45, -0.5, -0.5])
    res = maximal_thrust(ROBOT, LINO, _state(alpha=alpha, phi=phi), Contact.SLIDING, contact_tol=0.2)
    assert hip_z - ROBOT.l * math.sin(1.45) < 0.2
    assert not res.ok and res.model_status is ModelStatus.JAMMING and "eq. (12)" in res.detail
    assert res.tau is None and res.duty is None and res.thrust is None


def test_cycle_refuses_when_the_tail_must_lift():
    rng = np.random.default_rng(13)
    st = random_state(ROBOT, rng, Contact.SLIDING, alpha_dot_range=(14.0, 15.0))
    res = maximal_thrust(ROBOT, LINO, st, Contact.SLIDING)
    assert not res.ok and res.lp_status is LPStatus.INFEASIBLE and "Definition 1" in res.detail


def test_cycle_reports_stiction_outside_the_cone_without_refusing():
    rng = np.random.default_rng(14)
    seen = 0
    for _ in range(200):
        st = random_state(ROBOT, rng, Contact.STUCK_REAR)
        res = maximal_thrust(ROBOT, LINO, st, Contact.STUCK_REAR)
        if res.ok:
            f1, fy1 = res.thrust.forces["F_1"], res.thrust.forces["F_y1"]
            assert bool(res.violations) == (abs(fy1) > LINO.mu_t * f1 + 1e-6)
            seen += bool(res.violations)
    assert seen > 0


@pytest.mark.parametrize("kw, name", [
    (dict(alpha=float("nan")), "alpha"), (dict(alpha_dot=1e3), "alpha_dot"), (dict(phi=[1.0, 2.0]), "phi"),
    (dict(phi_dot=[0.0, np.inf, 0.0]), "phi_dot"), (dict(v_s=0.0), "v_s"), (dict(v_s=float("nan")), "v_s"),
    (dict(phi=[[1.0, 2.0, 3.0]]), "phi"), (dict(phi="abc"), "phi"),
])
def test_cycle_bad_measurements_raise_model_input_error(kw, name):
    with pytest.raises(ParameterError, match=name):
        maximal_thrust(ROBOT, LINO, _state(**kw), Contact.SLIDING)


def test_cycle_bad_arguments_raise_model_input_error():
    with pytest.raises(ParameterError, match="state"):
        maximal_thrust(ROBOT, LINO, {"alpha": 0.1}, Contact.SLIDING)
    with pytest.raises(ParameterError, match="contact"):
        maximal_thrust(ROBOT, LINO, _state(), "sliding")
    with pytest.raises(ParameterError, match="robot"):
        maximal_thrust(None, LINO, _state(), Contact.SLIDING)
    with pytest.raises(ParameterError, match="method"):
        maximal_thrust(ROBOT, LINO, _state(), Contact.SLIDING, method="cplex")
