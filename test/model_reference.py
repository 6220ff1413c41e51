"""Independent references for the planar flipping model's tests (no code shared with rhex_flip.model).

1. ``kkt``: constrained rigid-body dynamics in generalized coordinates
   q = (y, z, alpha, theta_legs...) with theta the absolute (CCW) angle of
   each leg in contact, mass matrix diag(m, m, I, 0...) (massless legs),
   contact Jacobians by complex-step differentiation of the world points,
   Coulomb friction along the tangent Jacobian, solved as one KKT system.
   The leg moment balance (5)/(10) is never written: it is the zero-inertia
   row of the leg coordinate. ``kkt_spring`` does the same for legs whose
   radial force is given (dynamics.spring_loaded): each leg adds a length
   coordinate loaded by its spring, and round toes roll.
2. MuJoCo models of the same planar robot (slide x, slide z, hinge pitch;
   legs as 1e-6 kg links on hinges; frictionless soft contacts, with the
   Coulomb sliding friction mu_bar F_n applied as external forces and the
   normal forces found as the fixed point F = T(F) by Newton steps). With
   the rear toe stuck the rear leg is the root of the tree (a hinge at its
   fixed toe), so its stiction is an exact joint reaction. Results at two
   contact impedances are extrapolated to rigid contacts (zero_softness).
   The spring-loaded variants give each leg a slide joint loaded by the
   spring force, and the toe its round radius.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

GRAVITY = 9.81


# ------------------------------------------------------------------ KKT
def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def points(robot, q, legs):
    """World (y, z) of the tail corner and the toes of ``legs`` at q (complex-safe)."""
    r = np.array([q[0], q[1]])
    R = _rot(q[2])
    out = {"tail": r + R @ np.array([-robot.d, -robot.h])}
    for j, i in enumerate(legs):
        hip = r + R @ np.array([robot.leg_offsets[i], 0.0])
        out[i] = hip + robot.l * np.array([np.cos(q[3 + j]), np.sin(q[3 + j])])
    return out


def jacobian(robot, q, legs, key, points_of=None):
    """d point / d q (2, n) by complex step (exact to rounding); points_of: points (default) or spring_points."""
    points_of = points_of or points
    n, h = len(q), 1e-30
    J = np.zeros((2, n))
    for k in range(n):
        qc = np.array(q, dtype=complex)
        qc[k] += 1j * h
        J[:, k] = np.imag(points_of(robot, qc, legs)[key]) / h
    return J


def _jdot_qdot(robot, q, qd, legs, key):
    """(d/dt J) qdot of a point: centripetal terms of the body rotation and of the leg rotation."""
    if key == "tail":
        return -qd[2] ** 2 * (_rot(q[2]) @ np.array([-robot.d, -robot.h]))
    j = legs.index(key)
    th = q[3 + j]
    return (-qd[2] ** 2 * (_rot(q[2]) @ np.array([robot.leg_offsets[key], 0.0]))
            - robot.l * qd[3 + j] ** 2 * np.array([np.cos(th), np.sin(th)]))


def _solve_contacts(M, Q, contacts, point_rows, stuck, mu_bar, mu_bar_b):
    """Solve M qdd = Q + W' lambda, C qdd + c0 = 0 for the contacts; (qdd, {force name: value}).

    point_rows(key) gives a contact point's Jacobian (2, n) and J_dot q_dot (2,). A stuck rear toe
    holds in y and z; every other contact holds in z and slides with Coulomb friction mu_bar F.
    """
    n = len(Q)
    W, C, c0, names = [], [], [], []
    for key in contacts:
        J, jd = point_rows(key)
        if stuck and key == 0:
            W += [J[1], J[0]]
            C += [J[1], J[0]]
            c0 += [jd[1], jd[0]]
            names += ["F_1", "F_y1"]
        else:
            mb = mu_bar_b if key == "tail" else mu_bar[key]
            W.append(J[1] + mb * J[0])
            C.append(J[1])
            c0.append(jd[1])
            names.append("F_zc" if key == "tail" else f"F_{key + 1}")
    k = len(names)
    K = np.zeros((n + k, n + k))
    K[:n, :n] = M
    K[:n, n:] = -np.array(W).T
    K[n:, :n] = np.array(C)
    x = np.linalg.solve(K, np.concatenate([Q, -np.array(c0)]))
    return x[:n], dict(zip(names, x[n:]))


def kkt(robot, q, qd, legs, tau, tail, stuck, mu_bar, mu_bar_b):
    """Accelerations and contact forces: dict with alpha_dd, y_b_dd, z_b_dd, F_zc, F_i, F_y1."""
    n = len(q)
    M = np.zeros((n, n))
    M[0, 0] = M[1, 1] = robot.m
    M[2, 2] = robot.I
    Q = np.zeros(n)
    Q[1] = -robot.m * GRAVITY
    for j, i in enumerate(legs):     # hip torque on the leg, reaction on the body
        Q[3 + j] += tau[i]
        Q[2] -= tau[i]
    contacts = (["tail"] if tail else []) + list(legs)
    qdd, out = _solve_contacts(M, Q, contacts, lambda key: (jacobian(robot, q, legs, key),
                                                            _jdot_qdot(robot, q, qd, legs, key)),
                               stuck, mu_bar, mu_bar_b)
    out.update(alpha_dd=qdd[2], y_b_dd=qdd[0], z_b_dd=qdd[1])
    return out


def constrained_velocity(robot, q, legs, fixed_values, rows):
    """qdot with the entries of fixed_values {index: value} set and the rest from J qdot = 0 (rows)."""
    n = len(q)
    Cv = np.array([jacobian(robot, q, legs, key)[axis] for key, axis in rows])
    fixed = sorted(fixed_values)
    free = [j for j in range(n) if j not in fixed]
    qd = np.zeros(n)
    for j, val in fixed_values.items():
        qd[j] = val
    qd[free] = np.linalg.solve(Cv[:, free], -Cv[:, fixed] @ qd[fixed])
    return qd


def contact_velocity(robot, q, qd, legs, key):
    return float(jacobian(robot, q, legs, key)[0] @ qd)



# ------------------------------------------------- KKT, spring-loaded legs
def spring_points(robot, q, legs):
    """Tail corner, and for each leg its toe centre and contact point, at q = (y, z, alpha, theta..., s...).

    theta: absolute (CCW) leg angle; s: hip -> toe-centre length (l - r - delta). The contact point is the
    toe's material point touching the ground, r below the centre: its y moves with r theta (rolling).
    """
    n = len(legs)
    r = np.array([q[0], q[1]])
    R = _rot(q[2])
    out = {"tail": r + R @ np.array([-robot.d, -robot.h])}
    for j, i in enumerate(legs):
        th, s = q[3 + j], q[3 + n + j]
        hip = r + R @ np.array([robot.leg_offsets[i], 0.0])
        centre = hip + s * np.array([np.cos(th), np.sin(th)])
        out[i] = centre + np.array([robot.toe_radius * th, -robot.toe_radius])
    return out


def _spring_jacobian(robot, q, legs, key):
    return jacobian(robot, q, legs, key, spring_points)


def _spring_jdot_qdot(robot, q, qd, legs, key):
    if key == "tail":
        return -qd[2] ** 2 * (_rot(q[2]) @ np.array([-robot.d, -robot.h]))
    n, j = len(legs), legs.index(key)
    th, s, thd, sd = q[3 + j], q[3 + n + j], qd[3 + j], qd[3 + n + j]
    u, du = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
    return -qd[2] ** 2 * (_rot(q[2]) @ np.array([robot.leg_offsets[key], 0.0])) + 2 * sd * thd * du - s * thd ** 2 * u


def kkt_spring(robot, q, qd, legs, tau, spring, stuck, mu_bar, mu_bar_b, rotor=1e-3):
    """Tail-down dynamics with legs of given radial force: dict alpha_dd, F_zc, y_t_dd.

    Each leg in contact has two coordinates, its angle theta and its length s;
    the hip torque acts on theta (reaction -tau on the body), the spring force
    spring[i] on s. Legs are massless; a sliding leg's angle carries a rotor
    inertia on its absolute angle (direct drive) so that a torque its toe force
    does not balance turns the rotor; the body results do not depend on it.
    """
    n_leg = len(legs)
    n = 3 + 2 * n_leg
    M = np.zeros((n, n))
    M[0, 0] = M[1, 1] = robot.m
    M[2, 2] = robot.I
    Q = np.zeros(n)
    Q[1] = -robot.m * GRAVITY
    for j, i in enumerate(legs):
        Q[3 + j] += tau[i]
        Q[2] -= tau[i]
        Q[3 + n_leg + j] += spring[i]
        if not (stuck and i == 0):
            M[3 + j, 3 + j] = rotor
    qdd, out = _solve_contacts(M, Q, ["tail"] + list(legs),
                               lambda key: (_spring_jacobian(robot, q, legs, key),
                                            _spring_jdot_qdot(robot, q, qd, legs, key)),
                               stuck, mu_bar, mu_bar_b)
    tail_acc = _spring_jacobian(robot, q, legs, "tail") @ qdd + _spring_jdot_qdot(robot, q, qd, legs, "tail")
    out.update(alpha_dd=qdd[2], y_t_dd=tail_acc[0])
    return out

# ------------------------------------------------------------------ MuJoCo
IMPEDANCES = (0.9999, 0.9998)   # MuJoCo's stiffest contact impedance d, and a softer one to extrapolate from
_OPTION = ('<option timestep="1e-4" gravity="0 0 -9.81" cone="elliptic" tolerance="1e-15" '
           'iterations="1000" ls_tolerance="1e-12"/>')
_FLOOR = '<geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="0"/>'
RHO = 1e-7        # contact sphere radius [m]: its offset of the contact point is an error of order RHO / 0.1 m
SINK = 1e-9       # initial penetration [m] so that every contact is active (no stiffness acts on it)
LEG_MASS = 1e-6   # [kg] "massless" legs
# [kg m^2] rotor on a spring-loaded leg's absolute angle: it takes the torque the toe force leaves over, and
# the larger it is the slower the leg swings, so the inertial forces of the 1e-6 kg links stay negligible
SPRING_ROTOR = 0.1


def _f(x):
    return repr(float(x))


def _pair(name, d):
    return f'<pair geom1="floor" geom2="{name}" condim="1" solref="-1e-12 -1" solimp="{d!r} {d!r} 0.001 0.5 2"/>'


def _link(pos_x):
    return (f'<inertial pos="{_f(pos_x)} 0 0" mass="{_f(LEG_MASS)}" '
            f'diaginertia="{_f(LEG_MASS * 1e-4)} {_f(LEG_MASS * 1e-4)} {_f(LEG_MASS * 1e-4)}"/>')


def _robot_body(robot, origin, legs):
    """Inertia, tail sphere and leg links of the robot body whose frame sits at midline offset ``origin``."""
    xml = (f'<inertial pos="{_f(-origin)} 0 0" mass="{_f(robot.m)}" diaginertia="0.1 {_f(robot.I)} 0.1"/>'
           f'<geom name="tail" type="sphere" size="{_f(RHO)}" pos="{_f(-robot.d - origin)} 0 {_f(-robot.h)}" '
           'contype="0" conaffinity="0"/>')
    for i in legs:
        xml += (f'<body name="leg{i}" pos="{_f(robot.leg_offsets[i] - origin)} 0 0">'
                f'<joint name="hip{i}" type="hinge" axis="0 -1 0"/>{_link(robot.l / 2)}'
                f'<geom name="toe{i}" type="sphere" size="{_f(RHO)}" pos="{_f(robot.l)} 0 0" '
                'contype="0" conaffinity="0"/></body>')
    return xml


def mujoco_sliding(robot, legs, impedance):
    """Free planar body (x, z, pitch about -y), legs ``legs`` as children; qpos = (y, z, alpha, psi_i)."""
    xml = (f'<mujoco>{_OPTION}<worldbody>{_FLOOR}<body name="body">'
           '<joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>'
           '<joint type="hinge" axis="0 -1 0"/>' + _robot_body(robot, 0.0, legs) + '</body></worldbody>'
           f'<contact>{_pair("tail", impedance)}{"".join(_pair(f"toe{i}", impedance) for i in legs)}</contact>'
           '</mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def mujoco_stuck_rear(robot, legs, toe_y, toe_z, impedance):
    """Rear leg rooted at its fixed toe: qpos = (beta = leg angle toe->hip, alpha - beta, psi_i of other legs)."""
    others = [i for i in legs if i != 0]
    xml = (f'<mujoco>{_OPTION}<worldbody>{_FLOOR}<body name="rear" pos="{_f(toe_y)} 0 {_f(toe_z)}">'
           f'<joint type="hinge" axis="0 -1 0"/>{_link(robot.l / 2)}'
           f'<body name="body" pos="{_f(robot.l)} 0 0"><joint type="hinge" axis="0 -1 0"/>'
           + _robot_body(robot, robot.leg_offsets[0], others) + '</body></body></worldbody>'
           f'<contact>{_pair("tail", impedance)}{"".join(_pair(f"toe{i}", impedance) for i in others)}</contact>'
           '</mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def _spring_legs(robot, origin, legs, lengths, rotor):
    """Legs with a hinge at the hip (rotor inertia on the leg's absolute angle) and a slide along the leg
    (qpos 0 at length lengths[i], hip -> toe centre), ending in a toe sphere of the robot's radius."""
    xml = ""
    for i in legs:
        xml += (f'<body name="leg{i}" pos="{_f(robot.leg_offsets[i] - origin)} 0 0">'
                f'<joint name="hip{i}" type="hinge" axis="0 -1 0"/>'
                f'<inertial pos="0 0 0" mass="{_f(LEG_MASS)}" diaginertia="{_f(rotor)} {_f(rotor)} {_f(rotor)}"/>'
                f'<body name="shank{i}"><joint name="len{i}" type="slide" axis="1 0 0"/>{_link(lengths[i])}'
                f'<geom name="toe{i}" type="sphere" size="{_f(robot.toe_radius)}" pos="{_f(lengths[i])} 0 0" '
                'contype="0" conaffinity="0"/></body></body>')
    return xml


def _spring_body(robot, origin, legs, lengths, rotor):
    xml = (f'<inertial pos="{_f(-origin)} 0 0" mass="{_f(robot.m)}" diaginertia="0.1 {_f(robot.I)} 0.1"/>'
           f'<geom name="tail" type="sphere" size="{_f(RHO)}" pos="{_f(-robot.d - origin)} 0 {_f(-robot.h)}" '
           'contype="0" conaffinity="0"/>')
    return xml + _spring_legs(robot, origin, legs, lengths, rotor)


def mujoco_spring_sliding(robot, legs, lengths, impedance, rotor=SPRING_ROTOR):
    """Free planar body, slide-jointed legs: qpos = (y, z, alpha, (psi_i, ds_i) per leg), qvel alike."""
    xml = (f'<mujoco>{_OPTION}<worldbody>{_FLOOR}<body name="body">'
           '<joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>'
           '<joint type="hinge" axis="0 -1 0"/>' + _spring_body(robot, 0.0, legs, lengths, rotor) +
           '</body></worldbody>'
           f'<contact>{_pair("tail", impedance)}{"".join(_pair(f"toe{i}", impedance) for i in legs)}</contact>'
           '</mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def mujoco_spring_stuck_rear(robot, legs, contact_y, contact_z, beta, length, lengths, impedance,
                             rotor=SPRING_ROTOR):
    """Rear toe rolling on the ground, rooted at its contact point: a hinge there (beta, the toe -> hip
    direction), the toe's radius up to its centre (rigid with the leg), a slide along the leg (qpos 0 at
    ``length``), the body on a hinge at hip 1. qpos = (beta, ds_1, alpha - beta, (psi_i, ds_i) others)."""
    r = robot.toe_radius
    others = [i for i in legs if i != 0]
    xml = (f'<mujoco>{_OPTION}<worldbody>{_FLOOR}<body name="rear" pos="{_f(contact_y)} 0 {_f(contact_z)}">'
           f'<joint type="hinge" axis="0 -1 0"/>{_link(0.0)}'
           f'<body name="rear_shank" pos="{_f(r * math.sin(beta))} 0 {_f(r * math.cos(beta))}">'
           f'<joint type="slide" axis="1 0 0"/>{_link(length)}'
           f'<body name="body" pos="{_f(length)} 0 0"><joint type="hinge" axis="0 -1 0"/>'
           + _spring_body(robot, robot.leg_offsets[0], others, lengths, rotor) + '</body></body></body></worldbody>'
           f'<contact>{_pair("tail", impedance)}{"".join(_pair(f"toe{i}", impedance) for i in others)}</contact>'
           '</mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def point_acceleration_y(m, d, geom):
    """World y acceleration of a geom's centre at rest (q_dot = 0): J qacc."""
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, None, d.geom_xpos[g], m.geom_bodyid[g])
    return float(jacp[0] @ d.qacc)


def _normal_forces(m, d):
    out = {}
    for k in range(d.ncon):
        c = d.contact[k]
        f = np.zeros(6)
        mujoco.mj_contactForce(m, d, k, f)
        out[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, c.geom2)] = float((c.frame.reshape(3, 3).T @ f[:3])[2])
    return out


def _normal_map(m, d, mu_bar, names, fn):
    """Normal forces MuJoCo finds when friction mu_bar * fn acts at each contact point."""
    d.xfrc_applied[:] = 0.0
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    for name, f_n in zip(names, fn):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        b = m.geom_bodyid[g]
        point = d.geom_xpos[g] - np.array([0.0, 0.0, m.geom_size[g][0]])
        force = np.array([mu_bar[name] * f_n, 0.0, 0.0])
        d.xfrc_applied[b, :3] += force
        d.xfrc_applied[b, 3:] += np.cross(point - d.xipos[b], force)
    mujoco.mj_forward(m, d)
    nf = _normal_forces(m, d)
    return np.array([nf.get(n, 0.0) for n in names])


def mujoco_forward(m, d, mu_bar: dict, guess: dict):
    """Forward dynamics with Coulomb sliding friction; returns (normal forces by geom, fixed-point residual)."""
    names = list(mu_bar)
    x = np.array([guess[n] for n in names], dtype=float)
    for _ in range(3):
        t0 = _normal_map(m, d, mu_bar, names, x)
        J = np.column_stack([_normal_map(m, d, mu_bar, names, x + e) - t0 for e in np.eye(len(names))])
        x = x + np.linalg.solve(np.eye(len(names)) - J, t0 - x)
    residual = float(np.abs(_normal_map(m, d, mu_bar, names, x) - x).max())
    return dict(zip(names, x)), residual


def zero_softness(values_by_impedance):
    """Extrapolate results linearly in MuJoCo's regularisation eps = (1 - d)/d to eps = 0 (rigid contacts).

    Soft constraints scale each force by ~1/(1 + eps); the first-order term cancels, leaving O(eps^2).
    """
    (d1, f1), (d2, f2) = values_by_impedance.items()
    e1, e2 = (1 - d1) / d1, (1 - d2) / d2
    return (e2 * np.asarray(f1) - e1 * np.asarray(f2)) / (e2 - e1)


def rear_toe_reaction(m, d):
    """World force (y, z) of the ground on the fixed rear toe (the root joint's reaction)."""
    mujoco.mj_rnePostConstraint(m, d)
    f = d.cfrc_int[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rear")][3:]
    return float(f[0]), float(f[2])


def contact_toe_angles(robot, alpha, rng, hip_z):
    """Random toe angles with the toe on the ground for hips below l; rear toe ahead of its hip."""
    g = np.arcsin(np.clip(hip_z / robot.l, -1.0, 1.0))
    g = np.where(rng.random(3) < 0.5, g, math.pi - g)
    g[0] = min(g[0], math.pi - g[0])
    return g
