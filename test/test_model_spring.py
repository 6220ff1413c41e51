"""The spring-loaded tail-down model (dynamics.spring_loaded) against an independent formulation.

Reference: test/model_reference.kkt_spring, constrained dynamics in
generalized coordinates with each touching leg's angle and length, the
length loaded by its spring, round toes rolling (no code shared with
rhex_flip.model). Both are exact linear algebra: agreement to 1e-9 relative.
MuJoCo: the same planar robot with slide-jointed legs, as the rigid models
are checked in test_model_dynamics.py (soft contacts extrapolated to rigid).
"""
import copy
import dataclasses
import math

import numpy as np
import pytest

import model_reference as ref
from rhex_flip.model import dynamics as dy
from rhex_flip.model.dynamics import Contact
from rhex_flip.model.params import load_robot, load_surface

ROBOT = load_robot()
LINO = load_surface("linoleum")
N_K = ROBOT.motors_per_pair * ROBOT.leg_stiffness   # [N/m] radial stiffness of a leg pair


def _legs_on_ground(rng, robot, hip_z, s, stuck, sink):
    """Legs whose hip is in reach of their length s (hip -> toe centre), and toe angles putting each toe
    centre sink[i] below r (rear toe ahead of its hip, the others either side); None without a rear leg
    when it must be stuck."""
    r = robot.toe_radius
    legs = [i for i in range(3) if r + 1e-3 < hip_z[i] < r + s[i] - 1e-3]
    if stuck and 0 not in legs:
        return None
    gamma = np.full(3, 0.5)
    for i in legs:
        g = math.asin((hip_z[i] - r + sink[i]) / s[i])
        gamma[i] = g if (i == 0 or rng.random() < 0.5) else math.pi - g
    return legs, gamma


def _state(rng, stuck, robot=ROBOT, max_compression=0.02):
    """Tail corner on the ground; legs whose hip is in reach of their compressed length touch it."""
    alpha, alpha_dot = rng.uniform(0.02, 1.4), rng.uniform(-1.0, 6.0)
    r = robot.toe_radius
    ez = robot.d * math.sin(alpha) + robot.h * math.cos(alpha)
    hip_z = ez + np.array(robot.leg_offsets) * math.sin(alpha)
    delta = rng.uniform(0.0, max_compression, 3)
    s = robot.l - r - delta
    found = _legs_on_ground(rng, robot, hip_z, s, stuck, sink=(0.0, 0.0, 0.0))
    if found is None:
        return None
    legs, gamma = found
    on = np.array([i in legs for i in range(3)])
    delta = np.where(on, delta, 0.0)
    q = np.array([0.0, ez, alpha] + [-gamma[i] for i in legs] + [s[i] for i in legs])
    qd = np.concatenate([[rng.uniform(0.05, 1.0), 0.0, alpha_dot], rng.uniform(-5.0, 5.0, 2 * len(legs))])
    qd[1] = -(ref._spring_jacobian(robot, q, legs, "tail")[1] @ qd)   # tail at rest vertically
    return alpha, alpha_dot, gamma, on, delta, legs, q, qd


@pytest.mark.parametrize("stuck", [False, True], ids=["sliding_toes", "stuck_rear_toe"])
def test_spring_loaded_matches_independent_constrained_dynamics(stuck):
    rng = np.random.default_rng(11 + stuck)
    mu_bar = -LINO.mu_t * np.array(dy.OPERATING_REGION.toes, dtype=float)
    checked = 0
    while checked < 200:
        state = _state(rng, stuck)
        if state is None:
            continue
        alpha, alpha_dot, gamma, on, delta, legs, q, qd = state
        model = dy.spring_loaded(ROBOT, LINO, alpha, alpha_dot, gamma, on, delta, stuck)
        for tau in rng.uniform(-10.0, 10.0, (2, 3)):
            got = dict(zip(model.names, model(tau)))
            for rotor in (1e-4, 1e-1):     # a sliding leg's rotor takes what its toe force leaves: no effect
                want = ref.kkt_spring(ROBOT, q, qd, legs, tau, N_K * delta, stuck, mu_bar, -LINO.mu_b, rotor)
                for key in dy.SPRING_NAMES:
                    err = abs(got[key] - want[key]) / (1.0 + abs(want[key]))
                    assert err < 1e-9, (key, got[key], want[key], state[:5])
        checked += 1


@pytest.mark.parametrize("contact", [Contact.SLIDING, Contact.STUCK_REAR], ids=["sliding_toes", "stuck_rear_toe"])
def test_rigid_model_is_the_spring_model_at_the_compression_its_forces_settle_to(contact):
    """Given the springs the rigid model's toe forces would compress (stiff legs: delta ~ 0), the
    spring-loaded model predicts the rigid model's pitch acceleration and tail force. Point toes: the
    rigid models are the paper's, whose toe is the leg's end."""
    stiff = copy.copy(dataclasses.replace(ROBOT, toe_radius=0.0))
    object.__setattr__(stiff, "leg_stiffness", 1e12)  # the rigid limit: past robot.leg_stiffness's sane range
    rng = np.random.default_rng(5)
    stuck = contact is Contact.STUCK_REAR
    checked = 0
    while checked < 50:
        state = _state(rng, stuck, stiff, max_compression=0.0)
        if state is None:
            continue
        alpha, alpha_dot, gamma, on = state[:4]
        rigid = dy.build(stiff, LINO, contact, alpha, alpha_dot, gamma, on)
        if not rigid.ok:
            continue
        tau = rng.uniform(-8.0, 8.0, 3) * on
        v = dict(zip(rigid.v.names, rigid.v(tau)))
        mu_bar = -LINO.mu_t * np.array(dy.OPERATING_REGION.toes, dtype=float)
        radial = np.zeros(3)
        for i in range(3):
            if on[i]:
                f_y = v["F_y1"] if (stuck and i == 0) else mu_bar[i] * v[f"F_{i + 1}"]
                radial[i] = math.sin(gamma[i]) * v[f"F_{i + 1}"] - math.cos(gamma[i]) * f_y
        if (radial[on] <= 0.0).any():      # a spring only pushes
            continue
        spring = dy.spring_loaded(stiff, LINO, alpha, alpha_dot, gamma, on, radial / (2 * stiff.leg_stiffness), stuck)
        got = dict(zip(spring.names, spring(tau)))
        assert got["alpha_dd"] == pytest.approx(v["alpha_dd"], rel=1e-6, abs=1e-6)
        assert got["F_zc"] == pytest.approx(v["F_zc"], rel=1e-6, abs=1e-6)
        checked += 1


def test_uncompressed_legs_carry_nothing():
    """No compression: the body rests on its tail alone and each touching leg's torque is a pure moment."""
    gamma, on = np.array([0.6, 2.0, 2.5]), np.array([True, True, False])
    spring = dy.spring_loaded(ROBOT, LINO, 0.4, 1.0, gamma, on, np.zeros(3), False)
    free = dy.spring_loaded(ROBOT, LINO, 0.4, 1.0, gamma, np.zeros(3, dtype=bool), np.zeros(3), False)
    tau = np.array([-3.0, -2.0, 0.0])
    assert spring(np.zeros(3)) == pytest.approx(free(np.zeros(3)), abs=1e-12)
    a = dict(zip(spring.names, spring(tau)))
    b = dict(zip(free.names, free(np.zeros(3))))
    assert a["alpha_dd"] > b["alpha_dd"]          # negative tau thrusts the nose up
    assert spring.gain[:, 2] == pytest.approx(np.zeros(3), abs=1e-15)   # a leg in flight adds nothing


def _mujoco_case(rng, stuck):
    """A state at rest with compressed touching legs and a torque for which every contact pushes."""
    r, lift = ROBOT.toe_radius, ref.RHO - ref.SINK
    alpha = rng.uniform(0.05, 1.3)
    ez = ROBOT.d * math.sin(alpha) + ROBOT.h * math.cos(alpha)
    hip_z = ez + lift + np.array(ROBOT.leg_offsets) * math.sin(alpha)
    delta = rng.uniform(0.002, 0.02, 3)
    s = ROBOT.l - r - delta
    sink = (0.0 if stuck else ref.SINK, ref.SINK, ref.SINK)   # the rooted rear toe needs no penetration
    found = _legs_on_ground(rng, ROBOT, hip_z, s, stuck, sink)
    if found is None:
        return None
    legs, gamma = found
    on = np.array([i in legs for i in range(3)])
    delta = np.where(on, delta, 0.0)
    model = dy.spring_loaded(ROBOT, LINO, alpha, 0.0, gamma, on, delta, stuck)
    sliders = [i for i in legs if not (stuck and i == 0)]
    mu_bar = -LINO.mu_t * np.array(dy.OPERATING_REGION.toes, dtype=float)
    g_z = {i: N_K * delta[i] / (math.sin(gamma[i]) - mu_bar[i] * math.cos(gamma[i])) for i in sliders}
    if any(v <= 0.5 for v in g_z.values()):
        return None
    for _ in range(200):
        tau = rng.uniform(-8.0, 8.0, 3) * on
        want = model(tau)
        if want[1] > 0.5:
            return alpha, ez, gamma, legs, delta, s, tau, want, g_z
    return None


def _mujoco_values(stuck, case, impedance):
    alpha, ez, gamma, legs, delta, s, tau, want, g_z = case
    lift = ref.RHO - ref.SINK
    mu_bar = {"tail": -LINO.mu_b}
    mu_bar.update({f"toe{i}": -LINO.mu_t * dy.OPERATING_REGION.toes[i] for i in g_z})
    guess = {"tail": want[1], **{f"toe{i}": v for i, v in g_z.items()}}
    others = [i for i in legs if not (stuck and i == 0)]
    leg_q = [x for i in others for x in (-gamma[i] - alpha, 0.0)]
    leg_f = [x for i in others for x in (tau[i], N_K * delta[i])]
    if stuck:
        c, sa = math.cos(alpha), math.sin(alpha)
        hip = np.array([ROBOT.leg_offsets[0] * c, ez + lift + ROBOT.leg_offsets[0] * sa])
        beta = math.pi - gamma[0]
        centre = hip - s[0] * np.array([math.cos(beta), math.sin(beta)])
        m, d = ref.mujoco_spring_stuck_rear(ROBOT, legs, centre[0], centre[1] - ROBOT.toe_radius, beta, s[0], s,
                                            impedance)
        d.qpos[:] = [beta, 0.0, alpha - beta] + leg_q
        d.qfrc_applied[:] = [0.0, N_K * delta[0], -tau[0]] + leg_f
        normal, residual = ref.mujoco_forward(m, d, mu_bar, guess)
        alpha_dd = d.qacc[0] + d.qacc[2]
    else:
        m, d = ref.mujoco_spring_sliding(ROBOT, legs, s, impedance)
        d.qpos[:] = [0.0, ez + lift, alpha] + leg_q
        d.qfrc_applied[:] = [0.0, 0.0, 0.0] + leg_f
        normal, residual = ref.mujoco_forward(m, d, mu_bar, guess)
        alpha_dd = d.qacc[2]
    assert residual < 1e-8
    return [alpha_dd, normal["tail"], ref.point_acceleration_y(m, d, "tail")]


@pytest.mark.parametrize("stuck", [False, True], ids=["sliding_toes", "stuck_rear_toe"])
def test_spring_loaded_matches_mujoco(stuck):
    rng = np.random.default_rng(17 + stuck)
    done = 0
    while done < 15:
        case = _mujoco_case(rng, stuck)
        if case is None:
            continue
        runs = {d: _mujoco_values(stuck, case, d) for d in ref.IMPEDANCES}
        got = ref.zero_softness(runs)
        want = np.asarray(case[7])
        assert np.abs(got - want).max() <= 2e-5 * (1.0 + np.abs(want)).max(), (stuck, case[:5], got, want)
        done += 1


def test_a_leg_pushes_with_its_spring_and_its_damper_never_pulling():
    k, c = dy.pair_stiffness(ROBOT), dy.pair_damping(ROBOT)
    assert dy.spring_force(ROBOT, 0.01) == pytest.approx(k * 0.01)
    assert dy.spring_force(ROBOT, 0.01, 0.2) == pytest.approx(k * 0.01 + c * 0.2)     # compressing: the damper adds
    assert dy.spring_force(ROBOT, 0.01, -0.1) == pytest.approx(k * 0.01 - c * 0.1)    # extending: it takes away
    assert dy.spring_force(ROBOT, 0.01, -10.0) == 0.0    # extending faster than the damper lets go: the toe lifts
    assert dy.spring_force(ROBOT, -0.001, 5.0) == 0.0    # not compressed: nothing


@pytest.mark.parametrize("stuck", [False, True])
def test_each_legs_force_moves_the_tail_force_by_its_sensitivity(stuck):
    """tail_force_per_spring is dF_zc/dC_i: the dampers' force c delta_dot_i on top of the springs' moves the
    spring-loaded model's F_zc by exactly that sum, and none of its torque gains; a leg off the ground adds
    nothing."""
    gamma, on = np.array([0.6, 2.0, 2.5]), np.array([True, True, True])
    delta, rate = np.array([0.010, 0.006, 0.004]), np.array([0.3, -0.2, 0.1])
    at_rest = dy.spring_loaded(ROBOT, LINO, 0.4, 1.0, gamma, on, delta, stuck)
    moving = dy.spring_loaded(ROBOT, LINO, 0.4, 1.0, gamma, on, delta, stuck, compression_rate=rate)
    per_spring = dy.tail_force_per_spring(ROBOT, LINO, 0.4, 1.0, gamma, on, delta, stuck)
    shift = moving.row("F_zc")[0] - at_rest.row("F_zc")[0]
    assert abs(shift) > 1.0 and shift == pytest.approx(float(per_spring @ (dy.pair_damping(ROBOT) * rate)), rel=1e-9)
    assert moving.gain == pytest.approx(at_rest.gain, abs=1e-12)
    lifted = dy.tail_force_per_spring(ROBOT, LINO, 0.4, 1.0, gamma, np.array([True, False, True]), delta, stuck)
    assert lifted[1] == 0.0 and lifted[[0, 2]] == pytest.approx(per_spring[[0, 2]])
