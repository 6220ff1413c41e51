"""Coulomb friction of the simulated contacts: hold below the friction limit, slide above it.

The probes are built by rhex_flip.sim.mjcf.contact_probe_mjcf from the same
pair, geometry and leg generators as the robot: the body's contact box, and a
sled on one of the robot's legs (radial spring, damper, toe mass, toe sphere).
An incline of angle theta is gravity tilted by theta.
"""
import math

import mujoco
import numpy as np
import pytest

from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim import load_sim_params
from rhex_flip.sim.mjcf import contact_probe_mjcf

ROBOT = load_robot()
SURFACE = load_surface("linoleum")
PARAMS = load_sim_params()
G = 9.81


def incline_run(kind: str, tan_theta: float, load: float, hold=1.0):
    """Settle the probe on the flat, tilt to the incline, then return (x(t) samples [m], dt).

    Settling first keeps the landing transient of the sled on its leg spring
    (its normal force oscillates and it slips, physically) out of the measure.
    """
    m = mujoco.MjModel.from_xml_string(contact_probe_mjcf(ROBOT, SURFACE, PARAMS, kind, load))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, nstep=int(1.5 / m.opt.timestep))
    theta = math.atan(tan_theta)
    m.opt.gravity[:] = (G * math.sin(theta), 0.0, -G * math.cos(theta))
    mujoco.mj_step(m, d, nstep=int(0.2 / m.opt.timestep))
    xs = []
    n = int(0.01 / m.opt.timestep)
    for _ in range(int(hold / 0.01)):
        mujoco.mj_step(m, d, nstep=n)
        xs.append(float(d.qpos[0]))
    return xs, 0.01


@pytest.mark.parametrize("kind, mu", [("body", SURFACE.mu_b), ("toe", SURFACE.mu_t)])
def test_incline_holds_below_the_friction_angle(kind, mu):
    load = ROBOT.m if kind == "body" else ROBOT.m / 6
    xs, _ = incline_run(kind, 0.9 * mu, load)
    creep = (xs[-1] - xs[0]) / (len(xs) - 1) / 0.01
    assert abs(creep) < 1e-4   # < 0.1 mm/s


@pytest.mark.parametrize("kind, mu", [("body", SURFACE.mu_b), ("toe", SURFACE.mu_t)])
def test_incline_slides_above_the_friction_angle_at_the_coulomb_rate(kind, mu):
    load = ROBOT.m if kind == "body" else ROBOT.m / 6
    xs, dt = incline_run(kind, 1.2 * mu, load, hold=0.3)
    theta = math.atan(1.2 * mu)
    expected = G * (math.sin(theta) - mu * math.cos(theta))
    t = dt * (len(xs) - 1)
    v0 = (xs[1] - xs[0]) / dt
    accel = 2 * (xs[-1] - xs[0] - v0 * t) / t ** 2
    assert accel == pytest.approx(expected, rel=0.15)


def test_rear_toe_sticks_at_90_percent_of_its_friction_limit():
    """The stuck-toe model of the paper (Sec. III-F) needs a toe that truly sticks.

    A sled carrying the robot's weight share of two rear toes' worth (m/3) on
    one leg, at 90 % of mu_t: its creep must be far below a sliding toe's
    cm/s and below 0.1 mm/s.
    """
    xs, dt = incline_run("toe", 0.9 * SURFACE.mu_t, ROBOT.m / 3, hold=1.0)
    creep = abs(xs[-1] - xs[0]) / (dt * (len(xs) - 1))
    print(f"rear toe creep at 90 % of mu_t: {creep * 1e3:.4f} mm/s")
    assert creep < 1e-4


def test_toe_friction_is_the_surfaces_not_the_bodys():
    """Pairs carry their own friction: the toe slides at mu_t < angle < mu_b, the body holds."""
    surface = load_surface("linoleum")
    assert surface.mu_t < surface.mu_b
    between = 0.5 * (surface.mu_t + surface.mu_b)
    toe, _ = incline_run("toe", between, ROBOT.m / 6, hold=0.3)
    body, _ = incline_run("body", between, ROBOT.m, hold=0.3)
    assert toe[-1] - toe[0] > 1e-3
    assert abs(body[-1] - body[0]) < 1e-5


def _tail_pivot_ode(alpha0: float, t_end: float):
    """Independent reference: a rigid body (m, I) on its tail corner (-d, -h), Coulomb friction mu_b.

    The paper's sliding-body contact (Sec. III-E) without legs: unknowns x_c''
    (corner), alpha'', N, F per instant; sticking while |F| <= mu N, else F = -mu N sign(x_c').
    """
    from scipy.integrate import solve_ivp

    m, inertia, d, h, mu = ROBOT.m, ROBOT.I, ROBOT.d, ROBOT.h, SURFACE.mu_b

    def accelerations(a, ad, xcd):
        xr, zr = d * math.cos(a) - h * math.sin(a), d * math.sin(a) + h * math.cos(a)   # COM from corner
        rows = [[m, -m * zr, 0.0, -1.0], [0.0, m * xr, -1.0, 0.0], [0.0, inertia, xr, -zr]]
        rhs = [m * xr * ad ** 2, m * zr * ad ** 2 - m * G, 0.0]

        def solve(last):
            return np.linalg.solve(np.array(rows + [last]), np.array(rhs + [0.0]))
        if abs(xcd) > 1e-9:
            return solve([0.0, 0.0, mu * np.sign(xcd), 1.0])
        stuck = solve([1.0, 0.0, 0.0, 0.0])
        if abs(stuck[3]) <= mu * stuck[2]:
            return stuck
        return solve([0.0, 0.0, -mu * np.sign(stuck[3]), 1.0])

    def f(_, y):
        a, ad, _, xcd = y
        acc = accelerations(a, ad, xcd)
        return [ad, acc[1], xcd, acc[0]]
    return solve_ivp(f, (0.0, t_end), [alpha0, 0.0, 0.0, 0.0], max_step=2e-4, rtol=1e-9, atol=1e-12,
                     dense_output=True).sol


def test_body_falling_on_its_sliding_tail_follows_coulomb_dynamics():
    """MuJoCo's sliding contact chatters per physics step, but the motion is Coulomb's."""
    alpha0 = 0.6
    reference = _tail_pivot_ode(alpha0, 0.2)
    m = mujoco.MjModel.from_xml_string(contact_probe_mjcf(ROBOT, SURFACE, PARAMS, "body", ROBOT.m,
                                                          pitch_inertia=ROBOT.I))
    d = mujoco.MjData(m)
    d.qpos[2] = alpha0
    mujoco.mj_kinematics(m, d)
    g = m.geom("probe").id

    def corner():
        return d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ np.array([-ROBOT.d, 0.0, -ROBOT.h])
    d.qpos[1] = -corner()[2]
    mujoco.mj_forward(m, d)
    x0 = corner()[0]
    for t in (0.05, 0.1, 0.15, 0.2):
        mujoco.mj_step(m, d, nstep=int(round((t - d.time) / m.opt.timestep)))
        alpha, rate, slide, _ = reference(t)
        assert d.qpos[2] == pytest.approx(alpha, abs=3e-3)
        assert d.qvel[2] == pytest.approx(rate, rel=0.01, abs=0.02)
        assert corner()[0] - x0 == pytest.approx(slide, abs=5e-4)
    assert abs(slide) > 0.02   # it did slide, several cm
