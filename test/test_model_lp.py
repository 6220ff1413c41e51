"""Maximal-thrust LP: the geometric, OSQP and HiGHS solvers agree; ties, infeasibility, active sets.

Agreement: 10,000 LPs from random operating-region states (both tail
configurations, random battery voltage, hip speeds, friction and per-pair
torque scale; roughly a fifth have no allowed torque). Status must match,
objectives to 1e-6 relative, torques to 1e-6 of the box size. OSQP runs with
eps_abs = eps_rel = 1e-10 and solution polishing, HiGHS with 1e-10
feasibility tolerances.
"""
import numpy as np
import pytest

from rhex_flip.bench.operating_region import random_state
from rhex_flip.model import dynamics as dy
from rhex_flip.model import kinematics as kin
from rhex_flip.model import thrust_lp as lp
from rhex_flip.model.dynamics import Contact
from rhex_flip.model.params import SurfaceParams, load_robot, load_surface
from rhex_flip.model.thrust_lp import LPStatus, ThrustProblem
from rhex_flip.spec import ParameterError

ROBOT = load_robot()
LINO = load_surface("linoleum")


def _random_problem(rng) -> ThrustProblem:
    contact = Contact.SLIDING if rng.random() < 0.5 else Contact.STUCK_REAR
    surf = SurfaceParams("random", rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.5), 0.67,
                         tuple(rng.choice([0.1, 0.2, 0.5, 1.0], 3)))
    st = random_state(ROBOT, rng, contact, alpha_dot_range=(0.0, 8.0))
    gamma = kin.toe_angles(st.alpha, st.phi)
    on = kin.legs_in_contact(ROBOT, st.alpha, kin.com_from_tail(ROBOT, st.alpha)[1], gamma)
    model = dy.build(ROBOT, surf, contact, st.alpha, st.alpha_dot, gamma, on)
    assert model.ok, model.detail
    lo, hi = lp.torque_box(ROBOT, surf, st.phi_dot + rng.normal(0, 5, 3), st.v_s)
    return lp.thrust_problem(model, lo, hi)


def test_three_solvers_agree_on_10000_random_problems():
    rng = np.random.default_rng(2024)
    n, statuses = 10_000, {s: 0 for s in LPStatus}
    for _ in range(n):
        pr = _random_problem(rng)
        res = {m: lp.solve(pr, m) for m in lp.METHODS}
        geo = res["geometric"]
        statuses[geo.status] += 1
        scale = float(np.max(pr.hi - pr.lo))
        for m in ("osqp", "highs"):
            r = res[m]
            assert r.status is geo.status, (m, r.status, geo.status, pr)
            if geo.ok:
                assert r.alpha_dd == pytest.approx(geo.alpha_dd, rel=1e-6, abs=1e-6), (m, pr)
                assert np.abs(r.tau - geo.tau).max() <= 1e-6 * scale, (m, r.tau, geo.tau, pr)
        if geo.ok:  # the optimum is in T(q) (Definition 1)
            assert (geo.tau >= pr.lo - 1e-9).all() and (geo.tau <= pr.hi + 1e-9).all()
            assert (pr.g0 + pr.G @ geo.tau >= -1e-7 * (1 + np.abs(pr.g0))).all()
    assert statuses[LPStatus.FAILED] == 0
    assert statuses[LPStatus.INFEASIBLE] > 1000 and statuses[LPStatus.OPTIMAL] > 5000, statuses


def _problem(c, G, g0, lo, hi, fixed=(False, False, False)):
    G = np.asarray(G, dtype=float).reshape(-1, 3)
    return ThrustProblem(0.0, np.asarray(c, float), G, np.asarray(g0, float), np.asarray(lo, float),
                         np.asarray(hi, float), tuple(f"g{j}>=0" for j in range(len(G))), np.array(fixed))


def test_geometric_optimum_beats_every_random_feasible_torque():
    rng = np.random.default_rng(5)
    for _ in range(200):
        pr = _random_problem(rng)
        res = lp.solve(pr)
        taus = rng.uniform(pr.lo, pr.hi, (2000, 3))
        feasible = (pr.g0 + taus @ pr.G.T >= 0).all(axis=1)
        if not res.ok:
            assert not feasible.any()
        elif feasible.any():
            assert (taus[feasible] @ pr.c).max() <= pr.c @ res.tau + 1e-9


def test_box_corner_when_no_plane_binds():
    pr = _problem([1.0, -2.0, 0.5], [[1.0, 1.0, 1.0]], [100.0], [-3, -3, -3], [2, 2, 2])
    for m in lp.METHODS:
        r = lp.solve(pr, m)
        assert r.status is LPStatus.OPTIMAL
        assert r.tau == pytest.approx([2, -3, 2], abs=1e-7)
        assert set(r.active) == {"tau_1<=max", "tau_2>=min", "tau_3<=max"}


def test_vertex_on_a_plane_and_two_box_faces():
    # max t1 + 2 t2 + 1.5 t3, t1 + t2 + t3 <= 1 (g0), t1 <= t2 (g1), box [-2, 2]: by hand (-2, 2, 1),
    # unique: c = 0.5 (-e1) + 0.5 e2 + 1.5 (1, 1, 1) with all multipliers > 0
    pr = _problem([1.0, 2.0, 1.5], [[-1, -1, -1], [-1, 1, 0]], [1.0, 0.0], [-2, -2, -2], [2, 2, 2])
    for m in lp.METHODS:
        r = lp.solve(pr, m)
        assert r.status is LPStatus.OPTIMAL
        assert r.tau == pytest.approx([-2.0, 2.0, 1.0], abs=1e-7) and r.alpha_dd == pytest.approx(3.5, abs=1e-7)
        assert set(r.active) == {"tau_1>=min", "tau_2<=max", "g0>=0"}


def test_objective_independent_of_a_torque_breaks_the_tie_toward_zero():
    # alpha_dd does not depend on tau_2; the plane t1 + t2 <= 1 leaves tau_2 in [-3, 1 - tau_1*]
    cases = [
        (_problem([1.0, 0.0, -1.0], [[-1, -1, 0]], [1.0], [-3, -3, -3], [2, 2, 2]), [2.0, -1.0, -3.0]),
        (_problem([1.0, 0.0, -1.0], [[-1, -1, 0]], [-1.0], [-3, -3, -3], [0.5, 2, 2]), [0.5, -1.5, -3.0]),
        (_problem([0.0, 0.0, 0.0], [[-1, -1, -1]], [-1.0], [-3, -3, -3], [2, 2, 2]), [0.0, 0.0, -1.0]),
    ]
    for pr, want in cases:
        for m in lp.METHODS:
            r = lp.solve(pr, m)
            assert r.status is LPStatus.DEGENERATE, (m, r)
            assert r.tau == pytest.approx(want, abs=1e-6), (m, r.tau, want)
    pinned = _problem([1.0, 0.0, -1.0], [[-1, -1, 0]], [1.0], [-3, -1, -3], [2, 2, 2])  # tau_2 = -1 at the optimum
    for m in lp.METHODS:
        r = lp.solve(pinned, m)
        assert r.status is LPStatus.OPTIMAL and r.tau == pytest.approx([2.0, -1.0, -3.0], abs=1e-6), (m, r)


def test_infeasible_problems_are_reported_by_every_solver():
    pr = _problem([1.0, 1.0, 1.0], [[1.0, 1.0, 1.0]], [-10.0], [-3, -3, -3], [2, 2, 2])  # needs sum >= 10
    bound = _problem([1.0, 1.0, 1.0], [[0.0, 2.0, 0.0]], [-5.0], [-3, -3, -3], [2, 2, 2])  # tau_2 >= 2.5
    for m in lp.METHODS:
        for p in (pr, bound):
            r = lp.solve(p, m)
            assert r.status is LPStatus.INFEASIBLE and r.tau is None and not r.ok


def test_legs_in_flight_keep_zero_torque():
    alpha = 0.9                                     # only the rear toe reaches the ground
    ez = kin.com_from_tail(ROBOT, alpha)[1]
    g1 = np.arcsin((ez + ROBOT.leg_offsets[0] * np.sin(alpha)) / ROBOT.l)
    model = dy.sliding_toes(ROBOT, LINO, alpha, 1.0, np.array([g1, -0.5, -0.5]), np.array([True, False, False]))
    lo, hi = lp.torque_box(ROBOT, LINO, np.zeros(3), 24.0)
    for m in lp.METHODS:
        r = lp.solve(lp.thrust_problem(model, lo, hi), m)
        assert r.ok and r.tau[1:] == pytest.approx([0.0, 0.0])
        assert "tau_2=0 (in flight)" in r.active and r.forces["F_2"] == pytest.approx(0.0, abs=1e-12)


def test_lp_forces_and_objective_come_from_the_model():
    rng = np.random.default_rng(9)
    pr = _random_problem(rng)
    while not lp.solve(pr).ok:
        pr = _random_problem(rng)
    r = lp.solve(pr)
    v = pr.v(r.tau)
    assert r.alpha_dd == pytest.approx(v[pr.v.names.index("alpha_dd")])
    assert r.forces["F_zc"] == pytest.approx(v[pr.v.names.index("F_zc")]) and r.forces["F_zc"] >= -1e-9
    assert r.solve_time > 0.0


def test_bad_method_problem_and_box_raise():
    pr = _problem([1.0, 1.0, 1.0], [], [], [-1, -1, -1], [1, 1, 1])
    with pytest.raises(ParameterError, match="method"):
        lp.solve(pr, "simplex")
    with pytest.raises(ParameterError, match="problem"):
        lp.solve("problem")
    model = dy.sliding_toes(ROBOT, LINO, 0.3, 0.0, np.full(3, 0.5), np.array([False] * 3))
    with pytest.raises(ParameterError, match="lo"):
        lp.thrust_problem(model, [1, 1, 1], [0, 0, 0])
    with pytest.raises(ParameterError, match="hi"):
        lp.thrust_problem(model, [0, 0, 0], [1, 1])
    with pytest.raises(ParameterError, match="v_s"):
        lp.torque_box(ROBOT, LINO, np.zeros(3), 0.0)


def test_general_planes_agree_with_highs_and_osqp():
    """Up to four dense constraint planes (every candidate kind, incl. three-plane vertices)."""
    rng = np.random.default_rng(17)
    failed = 0
    for _ in range(1500):
        m = int(rng.integers(1, 5))
        pr = _problem(rng.normal(size=3), rng.normal(size=(m, 3)), 2.0 * rng.normal(size=m),
                      -rng.uniform(0.5, 3.0, 3), rng.uniform(0.5, 3.0, 3))
        geo, osqp, highs = (lp.solve(pr, method) for method in ("geometric", "osqp", "highs"))
        assert geo.status is highs.status
        if geo.ok:
            assert geo.tau == pytest.approx(highs.tau, abs=1e-7) and geo.alpha_dd == pytest.approx(highs.alpha_dd)
        if osqp.status is LPStatus.FAILED:   # ADMM can stall on an LP; it must say so, not answer wrongly
            failed += 1
            continue
        assert osqp.status is geo.status
        if geo.ok:
            assert osqp.tau == pytest.approx(geo.tau, abs=1e-6)
    assert failed <= 5
