"""The contact-configuration dynamics against independent formulations, hand cases and typed failures.

Tolerances: against the independent KKT formulation (test/model_reference.py)
the model must agree to 1e-9 relative (both are exact linear algebra; the
observed error is ~4e-14). Against MuJoCo to 2e-5 of the largest compared
value: MuJoCo's contacts are soft even at its stiffest impedance d = 0.9999,
which regularises each constraint force by R = (1 - d)/d * A (a ~1.5e-3
error here), so each case runs at d = 0.9999 and 0.9998 and is extrapolated
linearly in (1 - d)/d to rigid contacts, leaving O(((1 - d)/d)^2) and the
1e-7 m contact spheres' offset (observed <= 3e-6). MuJoCo drops the
J_dot q_dot term of its constraints, so the MuJoCo states are at rest
(q_dot = 0, sliding directions imposed); velocity terms are covered by the
KKT check.
"""
import math

import numpy as np
import pytest

import model_reference as ref
from rhex_flip.model import dynamics as dy
from rhex_flip.model import kinematics as kin
from rhex_flip.model.dynamics import Contact, ModelStatus, Sliding
from rhex_flip.model.params import SurfaceParams, load_robot, load_surface
from rhex_flip.spec import ParameterError

ROBOT = load_robot()
LINO = load_surface("linoleum")
ALL = np.array([True, True, True])
MUJOCO_TOL = 2e-5


def _surface(mu_t, mu_b):
    return SurfaceParams("test", mu_t, mu_b, 0.67, (1.0, 1.0, 1.0))


def _tail_state(rng, stuck):
    """An operating-region state with the tail down; None when its velocities leave the region."""
    alpha, alpha_dot = rng.uniform(0.0, 1.4), rng.uniform(-1.0, 6.0)
    ez = ROBOT.d * math.sin(alpha) + ROBOT.h * math.cos(alpha)
    hip_z = ez + np.array(ROBOT.leg_offsets) * math.sin(alpha)
    legs = [i for i in range(3) if hip_z[i] < ROBOT.l]
    gamma = ref.contact_toe_angles(ROBOT, alpha, rng, hip_z)
    q = np.array([0.0, ez, alpha] + [-gamma[i] for i in legs])
    rows = [("tail", 1)] + [(i, 1) for i in legs] + ([(0, 0)] if stuck else [])
    fixed = {2: alpha_dot} if stuck else {0: rng.uniform(0.05, 1.0), 2: alpha_dot}
    qd = ref.constrained_velocity(ROBOT, q, legs, fixed, rows)
    if np.abs(qd).max() > 60.0 or ref.contact_velocity(ROBOT, q, qd, legs, "tail") <= 1e-3:
        return None
    for i in legs:
        v = ref.contact_velocity(ROBOT, q, qd, legs, i)
        if not (stuck and i == 0) and v * dy.OPERATING_REGION.toes[i] <= 1e-3:
            return None
    return alpha, alpha_dot, gamma, np.array([i in legs for i in range(3)]), legs, q, qd


def _compare_with_kkt(contact, n_states, seed):
    rng = np.random.default_rng(seed)
    stuck = contact is Contact.STUCK_REAR
    mu_bar = -LINO.mu_t * np.array(dy.OPERATING_REGION.toes, dtype=float)
    checked, worst = 0, 0.0
    while checked < n_states:
        state = _tail_state(rng, stuck)
        if state is None:
            continue
        alpha, alpha_dot, gamma, on, legs, q, qd = state
        model = dy.build(ROBOT, LINO, contact, alpha, alpha_dot, gamma, on)
        assert model.ok, model.detail
        for tau in rng.uniform(-10.0, 10.0, (2, 3)):
            want = ref.kkt(ROBOT, q, qd, legs, tau, True, stuck, mu_bar, -LINO.mu_b)
            v, acc = model.v(tau), model.body_acc(tau)
            got = dict(zip(model.v.names, v))
            got.update(y_b_dd=acc[0], z_b_dd=acc[1])
            keys = ["alpha_dd", "F_zc", "y_b_dd", "z_b_dd"] + [k for k in want if k.startswith("F_")]
            for key in keys:
                err = abs(got[key] - want[key]) / (1.0 + abs(want[key]))
                worst = max(worst, err)
                assert err < 1e-9, (key, got[key], want[key], state[:3])
            for i in range(3):
                if not on[i]:
                    assert got[f"F_{i + 1}"] == pytest.approx(0.0, abs=1e-12)
        checked += 1
    return worst


def test_sliding_toes_match_independent_constrained_dynamics():
    assert _compare_with_kkt(Contact.SLIDING, 250, 1) < 1e-9


def test_stuck_rear_toe_matches_independent_constrained_dynamics():
    assert _compare_with_kkt(Contact.STUCK_REAR, 250, 2) < 1e-9


def test_free_body_matches_independent_constrained_dynamics():
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 100:
        alpha = rng.uniform(-0.3, 1.4)
        z_b = ROBOT.d * abs(math.sin(alpha)) + ROBOT.h * abs(math.cos(alpha)) + rng.uniform(1e-3, 0.08)
        hip_z = z_b + np.array(ROBOT.leg_offsets) * math.sin(alpha)
        legs = [i for i in range(3) if hip_z[i] < ROBOT.l]
        if not legs:
            continue
        gamma = ref.contact_toe_angles(ROBOT, alpha, rng, hip_z)
        q = np.array([0.0, z_b, alpha] + [-gamma[i] for i in legs])
        qd = ref.constrained_velocity(ROBOT, q, legs, {0: rng.uniform(-1, 1), 1: rng.uniform(-1, 1),
                                                       2: rng.uniform(-3, 6)}, [(i, 1) for i in legs])
        v_toe = [ref.contact_velocity(ROBOT, q, qd, legs, i) if i in legs else -1.0 for i in range(3)]
        if np.abs(qd).max() > 60.0 or min(abs(v) for v in v_toe) < 1e-3:
            continue
        sliding = Sliding(tail=1, toes=tuple(int(np.sign(v)) for v in v_toe))
        on = np.array([i in legs for i in range(3)])
        model = dy.free_body(ROBOT, LINO, alpha, qd[2], gamma, on, sliding)
        if model.status is ModelStatus.JAMMING:
            continue
        assert model.ok, model.detail
        tau = rng.uniform(-10.0, 10.0, 3)
        mu_bar = -LINO.mu_t * np.array(sliding.toes, dtype=float)
        want = ref.kkt(ROBOT, q, qd, legs, tau, False, False, mu_bar, 0.0)
        v, acc = model.v(tau), model.body_acc(tau)
        assert v[3] == pytest.approx(want["alpha_dd"], rel=1e-9, abs=1e-9)
        assert acc == pytest.approx([want["y_b_dd"], want["z_b_dd"]], rel=1e-9, abs=1e-9)
        for i in legs:
            assert v[i] == pytest.approx(want[f"F_{i + 1}"], rel=1e-9, abs=1e-9)
        checked += 1


def _mujoco_case(rng, stuck):
    alpha = rng.uniform(0.02, 1.4)
    ez = ROBOT.d * math.sin(alpha) + ROBOT.h * math.cos(alpha)
    hip_z = ez + np.array(ROBOT.leg_offsets) * math.sin(alpha)
    legs = [i for i in range(3) if hip_z[i] < ROBOT.l]
    gamma = ref.contact_toe_angles(ROBOT, alpha, rng, hip_z)
    on = np.array([i in legs for i in range(3)])
    model = dy.build(ROBOT, LINO, Contact.STUCK_REAR if stuck else Contact.SLIDING, alpha, 0.0, gamma, on)
    for _ in range(200):  # a torque for which every contact pushes, as MuJoCo's unilateral contacts need
        tau = rng.uniform(-8.0, 8.0, 3) * on
        v = model.v(tau)
        if all(v[i] > 0.5 for i in legs) and v[4] > 0.5:
            return alpha, ez, gamma, legs, model, tau, v
    return None


def _mujoco_values(stuck, case, impedance):
    """MuJoCo's values of what the model predicts (list of (mujoco, model) pairs) at one impedance."""
    alpha, ez, gamma, legs, model, tau, v = case
    mu_bar = {"tail": -LINO.mu_b}
    mu_bar.update({f"toe{i}": -LINO.mu_t * dy.OPERATING_REGION.toes[i] for i in legs if not (stuck and i == 0)})
    guess = {"tail": v[4], **{f"toe{i}": v[i] for i in legs}}
    lift = ref.RHO - ref.SINK
    if stuck:
        toe = kin.toe_positions(ROBOT, alpha, 0.0, ez, gamma)[0]
        m, d = ref.mujoco_stuck_rear(ROBOT, legs, toe[0], lift, impedance)
        beta = math.pi - gamma[0]
        d.qpos[:] = [beta, alpha - beta] + [-gamma[i] - alpha for i in legs if i]
        d.qfrc_applied[:] = [0.0, -tau[0]] + [tau[i] for i in legs if i]   # the body gets -tau_1 at hip 1
        normal, residual = ref.mujoco_forward(m, d, mu_bar, guess)
        f_y1, f_1 = ref.rear_toe_reaction(m, d)
        pairs = [(f_1, v[0]), (f_y1, v[5]), (d.qacc[0] + d.qacc[1], v[3])]
    else:
        m, d = ref.mujoco_sliding(ROBOT, legs, impedance)
        d.qpos[:] = [0.0, ez + lift, alpha] + [-gamma[i] - alpha for i in legs]
        d.qfrc_applied[:] = [0.0, 0.0, 0.0] + [tau[i] for i in legs]
        normal, residual = ref.mujoco_forward(m, d, mu_bar, guess)
        acc = model.body_acc(tau)
        pairs = [(normal[f"toe{i}"], v[i]) for i in legs] + [(d.qacc[0], acc[0]), (d.qacc[1], acc[1]),
                                                            (d.qacc[2], v[3])]
    assert residual < 1e-8
    return pairs + [(normal["tail"], v[4])]


@pytest.mark.parametrize("stuck", [False, True], ids=["sliding_toes", "stuck_rear_toe"])
def test_tail_configurations_match_mujoco(stuck):
    rng = np.random.default_rng(7 + stuck)
    done = 0
    while done < 25:
        case = _mujoco_case(rng, stuck)
        if case is None:
            continue
        runs = {d: _mujoco_values(stuck, case, d) for d in ref.IMPEDANCES}
        want = np.array([w for _, w in runs[ref.IMPEDANCES[0]]])
        got = ref.zero_softness({d: [g for g, _ in pairs] for d, pairs in runs.items()})
        assert np.abs(got - want).max() <= MUJOCO_TOL * (1.0 + np.abs(want)).max(), (stuck, case[:4], got, want)
        done += 1


def test_free_fall_with_legs_in_flight():
    off = np.array([False, False, False])
    model = dy.free_body(ROBOT, LINO, 0.3, 2.0, np.full(3, 0.5), off)
    assert model.ok
    for tau in ([0.0, 0.0, 0.0], [5.0, -5.0, 3.0]):
        v, acc = model.v(tau), model.body_acc(tau)
        assert v[:4] == pytest.approx([0, 0, 0, 0], abs=1e-12)            # no forces, alpha_dd = 0
        assert acc == pytest.approx([0.0, -dy.GRAVITY], abs=1e-12)
    assert not model.v.gain.any()                                          # massless legs in flight


def test_body_sliding_on_its_tail_matches_the_closed_form_rod():
    """alpha = 0, at rest, legs in flight: a rod on one end with sliding friction (hand derivation).

    z: F_zc - m g = m d alpha_dd; moment: -(d + mu_b h) F_zc = I alpha_dd, so
    F_zc = m g I / (I + m d (d + mu_b h)).
    """
    p = ROBOT
    model = dy.sliding_toes(p, LINO, 0.0, 0.0, np.full(3, 0.5), np.array([False] * 3))
    v = model.v(np.zeros(3))
    f_zc = p.m * dy.GRAVITY * p.I / (p.I + p.m * p.d * (p.d + LINO.mu_b * p.h))
    assert v[4] == pytest.approx(f_zc, rel=1e-12)
    assert v[3] == pytest.approx(-(p.d + LINO.mu_b * p.h) * f_zc / p.I, rel=1e-12)
    assert model.body_acc(np.zeros(3))[0] == pytest.approx(-LINO.mu_b * f_zc / p.m, rel=1e-12)


def test_static_balance_on_tail_and_front_toe():
    """alpha = 0, near-frictionless, front toe on the ground: the lever rule holds the body at rest.

    Toe at y = d_3 + l cos g from the COM: F_3 = m g d / (d + d_3 + l cos g),
    F_zc = m g - F_3, and the hip torque tau_3 = -l cos g F_3 (eq. 5, mu -> 0).
    """
    p, surf = ROBOT, _surface(1e-12, 1e-12)
    g3 = math.asin(p.h / p.l)
    lever = p.leg_offsets[2] + p.l * math.cos(g3)
    f3 = p.m * dy.GRAVITY * p.d / (p.d + lever)
    tau = np.array([0.0, 0.0, -p.l * math.cos(g3) * f3])
    gamma = np.array([0.5, 0.5, g3])
    model = dy.sliding_toes(p, surf, 0.0, 0.0, gamma, np.array([False, False, True]))
    v, acc = model.v(tau), model.body_acc(tau)
    assert v[2] + v[4] == pytest.approx(p.m * dy.GRAVITY, rel=1e-9)
    assert v[2] == pytest.approx(f3, rel=1e-9)
    assert v[3] == pytest.approx(0.0, abs=1e-8)
    assert acc == pytest.approx([0.0, 0.0], abs=1e-8)


def test_pure_torque_through_one_frictionless_leg():
    """Free body, alpha = 0, front toe down at angle g, mu -> 0: F_3 = -tau/(l cos g),
    alpha_dd = (d_3 F_3 - tau)/I, z_b_dd = F_3/m - g, y_b_dd = 0 (eq. 5-6 by hand)."""
    p, surf, g3, tau3 = ROBOT, _surface(1e-12, 1e-12), 0.7, -2.0
    model = dy.free_body(p, surf, 0.0, 0.0, np.array([0.5, 0.5, g3]), np.array([False, False, True]))
    f3 = -tau3 / (p.l * math.cos(g3))
    v, acc = model.v([0.0, 0.0, tau3]), model.body_acc([0.0, 0.0, tau3])
    assert v[2] == pytest.approx(f3, rel=1e-9)
    assert v[3] == pytest.approx((p.leg_offsets[2] * f3 - tau3) / p.I, rel=1e-9)
    assert acc == pytest.approx([0.0, f3 / p.m - dy.GRAVITY], rel=1e-9, abs=1e-9)


def test_negative_torque_on_a_leading_leg_thrusts_the_nose_up():
    model = dy.free_body(ROBOT, LINO, 0.0, 0.0, np.array([0.5, 0.5, 0.7]), np.array([False, False, True]),
                         Sliding(toes=(1, -1, -1)))
    assert model.v.gain[3, 2] < 0.0 and model.v.gain[2, 2] < 0.0   # alpha_dd and F_3 grow as tau_3 < 0


def test_jamming_reported_for_toe_sliding_forward_inside_friction_cone():
    gamma = np.array([1.4, 0.5, 0.5])              # cot(1.4) = 0.17 < mu_t = 0.39, toe ahead
    model = dy.sliding_toes(ROBOT, LINO, 0.1, 0.0, gamma, np.array([True, False, False]), Sliding(toes=(1, -1, -1)))
    assert model.status is ModelStatus.JAMMING and "eq. (12)" in model.detail and "rear" in model.detail
    outside = dy.sliding_toes(ROBOT, LINO, 0.1, 0.0, np.array([1.0, 0.5, 0.5]), np.array([True, False, False]))
    assert outside.ok                              # cot(1.0) = 0.64 > mu_t: outside the cone
    backward = dy.sliding_toes(ROBOT, LINO, 0.1, 0.0, gamma, np.array([True, False, False]), Sliding(toes=(-1, -1, -1)))
    assert backward.ok


def test_singular_when_a_frictionless_leg_is_vertical():
    surf = _surface(1e-12, 0.4)
    model = dy.sliding_toes(ROBOT, surf, 0.1, 0.0, np.array([0.5, 0.5, math.pi / 2]), np.array([False, False, True]))
    assert model.status is ModelStatus.SINGULAR and model.v is None and model.cond > dy.COND_MAX


def test_stuck_rear_toe_with_vertical_leg_is_locked():
    model = dy.stuck_rear_toe(ROBOT, LINO, 0.3, 1.0, np.array([math.pi / 2, 0.5, 0.5]), np.array([True, False, False]))
    assert model.status is ModelStatus.SINGULAR and "locked" in model.detail


def test_stuck_rear_toe_without_rear_contact_is_inconsistent():
    model = dy.stuck_rear_toe(ROBOT, LINO, 0.3, 1.0, np.full(3, 0.5), np.array([False, True, False]))
    assert model.status is ModelStatus.INCONSISTENT and "rear" in model.detail


def test_sliding_check_flags_velocities_against_the_assumption():
    alpha, alpha_dot = 0.7, 3.0
    gamma = np.array([0.4, 0.5, 0.5])
    on = np.array([True, False, False])
    model = dy.sliding_toes(ROBOT, LINO, alpha, alpha_dot, gamma, on)
    assert dy.check_sliding(ROBOT, model, alpha, alpha_dot, gamma, np.zeros(3), dy.OPERATING_REGION).ok  # unknown
    backward = dy.check_sliding(ROBOT, model, alpha, alpha_dot, gamma, np.zeros(3), dy.OPERATING_REGION, y_t_dot=-0.5)
    assert backward.status is ModelStatus.INCONSISTENT and "tail" in backward.detail
    stuck = dy.stuck_rear_toe(ROBOT, LINO, alpha, alpha_dot, gamma, on)
    y_t = kin.tail_velocity_stuck_rear(ROBOT, alpha, alpha_dot, gamma, np.array([5.0, 0.0, 0.0]))
    flagged = dy.check_sliding(ROBOT, stuck, alpha, alpha_dot, gamma, np.array([5.0, 0.0, 0.0]), dy.OPERATING_REGION)
    assert (flagged.status is ModelStatus.INCONSISTENT) == (y_t < -1e-3)


@pytest.mark.parametrize("kwargs, name", [
    (dict(alpha=float("nan")), "alpha"), (dict(alpha=4.0), "alpha"), (dict(alpha_dot=float("inf")), "alpha_dot"),
    (dict(gamma=[0.1, 0.2]), "gamma"), (dict(gamma=[0.1, float("nan"), 0.2]), "gamma"),
    (dict(in_contact=[1, 1, 1]), "in_contact"), (dict(robot="robot"), "robot"), (dict(surface=3), "surface"),
])
def test_bad_inputs_raise_model_input_error(kwargs, name):
    args = dict(robot=ROBOT, surface=LINO, alpha=0.2, alpha_dot=0.0, gamma=[0.3, 0.4, 0.5], in_contact=ALL)
    args.update(kwargs)
    with pytest.raises(ParameterError, match=name):
        dy.sliding_toes(**args)


def test_bad_sliding_and_contact_raise():
    with pytest.raises(ParameterError, match="sliding"):
        Sliding(toes=(1, 0, -1))
    with pytest.raises(ParameterError, match="contact"):
        dy.build(ROBOT, LINO, "sliding", 0.2, 0.0, np.full(3, 0.5), ALL)
