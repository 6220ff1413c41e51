"""MJCF of the simulated RHex 1.5, generated from RobotParams, SurfaceParams and SimParams.

No physical number is typed here: geometry and masses come from the robot's
constants through rhex_flip.sim.physical, contact and solver settings from
config/sim.yaml. Numbers are written with repr() so the compiled model holds
exactly the Python floats (bitwise-reproducible runs).

Model (base_link frame, CONVENTIONS: x nose, y left, z top; the robot starts
upside down, rolled pi about x):
- body: a rigid box 2d x width x 2h (Table II's h is the contact half-height;
  the 15 cm shell of Sec. V includes parts that never touch the ground, and
  h = 0.05 is what puts the energy barrier of tipping over the tail corner at
  m g (sqrt(d^2 + h^2) - h) ~ 17 J), mass m - 6 leg_mass, pitch inertia such
  that the whole robot's is I (physical.body_inertia);
- six legs beside the body at (d_i, +-leg_lateral_offset, 0): a hip hinge
  about base_link y (rotor inertia reflected as armature), then a radial
  slide along the leg (stiffness leg_stiffness, damping legs.leg_damping,
  positive = compression) carrying the toe mass and a contact sphere;
- root: planar (slide x, slide z, hinge y: the sagittal plane) or free (3d).
Contacts: only the explicit pairs ground-body and ground-toe exist (every geom
has contype = conaffinity = 0), so legs never collide with the body or with
each other, and each pair's friction (mu_b, mu_t), condim, solref, solimp and
solreffriction are used exactly as given (no max/solmix mixing of geom values).
"""
from __future__ import annotations

from rhex_flip.model import legs
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import RobotParams, SurfaceParams

from . import physical
from .sim_params import SimParams

# No automatic collisions: contacts come only from the <pair>s of pairs_xml.
_NONE = 'contype="0" conaffinity="0"'
# Point masses are given this tiny rotational inertia (MuJoCo needs one); it
# is 1e-5 of the smallest inertia the dynamics feel (the reflected rotor).
_POINT_INERTIA = 1e-8


def _f(*xs) -> str:
    return " ".join(repr(float(x)) for x in xs)


def option_xml(sim: SimParams, gravity=(0.0, 0.0, -GRAVITY)) -> str:
    """The <option> element: integrator, friction cone, solver (sim.yaml).

    Island discovery is off: the robot and the floor are one island, so it
    would only cost time (~6 % of a step).
    """
    return (f'<option timestep="{sim.timestep!r}" integrator="{sim.integrator}" cone="{sim.cone}" '
            f'impratio="{sim.impratio!r}" noslip_iterations="{sim.noslip_iterations}" solver="Newton" '
            f'iterations="{sim.solver_iterations}" tolerance="{sim.solver_tolerance!r}" gravity="{_f(*gravity)}">'
            '<flag island="disable"/></option>')


def pair_xml(sim: SimParams, geom: str, mu: float, friction_timeconst: float) -> str:
    """The contact pair ground-geom: Coulomb friction mu (sliding only, condim 3) and sim.yaml's softness."""
    return (f'<pair geom1="ground" geom2="{geom}" condim="3" friction="{_f(mu, mu, 0.0, 0.0, 0.0)}" '
            f'solref="{_f(sim.contact_timeconst, sim.contact_dampratio)}" solimp="{_f(*sim.contact_solimp)}" '
            f'solreffriction="{_f(friction_timeconst, 1.0)}"/>')


def ground_xml() -> str:
    """The floor: the plane z = 0."""
    return f'<geom name="ground" type="plane" size="0 0 1" {_NONE} rgba="0.8 0.8 0.7 1"/>'


def body_geom_xml(robot: RobotParams, name: str = "body") -> str:
    """The body's contact box, half sizes (d, width/2, h)."""
    return (f'<geom name="{name}" type="box" size="{_f(robot.d, robot.width / 2, robot.h)}" {_NONE} '
            f'rgba="0.2 0.2 0.25 1"/>')


def radial_leg_xml(robot: RobotParams, sim: SimParams, name: str) -> str:
    """The leg's radial spring and toe: a body on a slide along the leg (positive = compression).

    Its frame is the hip's, the leg along -z; the toe mass sits at l, the
    contact sphere's far surface at l, so an unloaded straight leg reaches l.
    """
    _, m_toe = legs.leg_masses(robot)
    c = legs.leg_damping(robot)
    r = robot.toe_radius
    return (f'<body name="toe_{name}">'
            f'<joint name="leg_{name}" type="slide" axis="0 0 1" stiffness="{robot.leg_stiffness!r}" '
            f'damping="{c!r}" springref="0"/>'
            f'<inertial pos="{_f(0, 0, -robot.l)}" mass="{m_toe!r}" diaginertia="{_f(*[_POINT_INERTIA] * 3)}"/>'
            f'<geom name="toe_{name}" type="sphere" size="{r!r}" pos="{_f(0, 0, -(robot.l - r))}" {_NONE} '
            f'rgba="0.9 0.5 0.1 1"/>'
            f'<site name="toe_{name}" pos="{_f(0, 0, -(robot.l - r))}"/>'
            f'</body>')


def _leg_xml(robot: RobotParams, sim: SimParams, name: str, hip) -> str:
    m_hip, _ = legs.leg_masses(robot)
    return (f'<body name="leg_{name}" pos="{_f(*hip)}">'
            f'<joint name="hip_{name}" type="hinge" axis="0 1 0" armature="{physical.hip_armature(robot)!r}"/>'
            f'<inertial pos="0 0 0" mass="{m_hip!r}" diaginertia="{_f(*[_POINT_INERTIA] * 3)}"/>'
            f'<geom name="shank_{name}" type="capsule" size="0.006" fromto="{_f(0, 0, 0, 0, 0, -(robot.l - robot.toe_radius))}" '
            f'{_NONE} group="1" rgba="0.3 0.6 0.3 1"/>'
            f'{radial_leg_xml(robot, sim, name)}'
            f'</body>')


def _root_joints(sim: SimParams) -> str:
    if sim.dimension == "3d":
        return '<freejoint name="root"/>'
    # In base_link's reference frame (rolled pi about world x): local +x is
    # world +x, local -z is world +z. The pitch hinge about base_link +y turns
    # the nose up: its angle is the paper's alpha while upside down.
    return ('<joint name="root_x" type="slide" axis="1 0 0"/>'
            '<joint name="root_z" type="slide" axis="0 0 -1"/>'
            '<joint name="root_pitch" type="hinge" axis="0 1 0"/>')


def _actuator_xml(robot: RobotParams, sim: SimParams, k: int, name: str) -> str:
    gain, damping = physical.motor_coefficients(robot, sim.battery_voltage)
    dyn = ""
    if sim.motor_inductance > 0.0:
        tau_e = physical.electrical_time_constant(robot, sim.motor_inductance)
        dyn = f'dyntype="filterexact" dynprm="{tau_e!r}" '
    # Each motor in its own actuator group k, so a rejected command can switch
    # exactly that motor off (mjOption.disableactuator bit k).
    return (f'<general name="motor_{name}" joint="hip_{name}" group="{k}" {dyn}gaintype="fixed" '
            f'gainprm="{gain!r}" biastype="affine" biasprm="{_f(0.0, 0.0, -damping)}" ctrlrange="-1 1"/>')


def build_mjcf(robot: RobotParams, surface: SurfaceParams, sim: SimParams) -> str:
    """The robot's MJCF. base_link starts upside down, its contact face on z = 0, legs at phi = 0."""
    if robot.motors_per_pair != 2:
        raise ValueError("the simulated RHex has six hips (motors_per_pair = 2)")
    roll, pitch, yaw = physical.body_inertia(robot)
    legs = "".join(_leg_xml(robot, sim, n, hip)
                   for n, hip in zip(physical.HIP_NAMES, physical.hip_positions(robot)))
    acts = "".join(_actuator_xml(robot, sim, k, n) for k, n in enumerate(physical.HIP_NAMES))
    toe_pairs = "".join(pair_xml(sim, f"toe_{n}", surface.mu_t, sim.toe_friction_timeconst)
                        for n in physical.HIP_NAMES)
    # World-frame velocity of each toe sphere's centre (ground truth: toe slip).
    toe_sensors = "".join(f'<framelinvel name="toe_v_{n}" objtype="site" objname="toe_{n}"/>'
                          f'<frameangvel name="toe_w_{n}" objtype="site" objname="toe_{n}"/>'
                          for n in physical.HIP_NAMES)
    return (
        '<mujoco model="rhex_1_5">'
        '<compiler angle="radian" autolimits="true"/>'
        f'{option_xml(sim)}'
        '<worldbody>'
        f'{ground_xml()}'
        f'<body name="base_link" pos="{_f(0, 0, robot.h)}" quat="0 1 0 0">'
        f'{_root_joints(sim)}'
        f'<inertial pos="{_f(physical.body_com_x(robot), 0, 0)}" mass="{physical.body_mass(robot)!r}" '
        f'diaginertia="{_f(roll, pitch, yaw)}"/>'
        f'{body_geom_xml(robot)}'
        '<site name="imu" pos="0 0 0"/>'
        f'{legs}'
        '</body>'
        '</worldbody>'
        f'<contact>{pair_xml(sim, "body", surface.mu_b, sim.body_friction_timeconst)}{toe_pairs}</contact>'
        f'<actuator>{acts}</actuator>'
        f'<sensor><gyro name="gyro" site="imu"/><accelerometer name="accel" site="imu"/>{toe_sensors}</sensor>'
        '</mujoco>')


def contact_probe_mjcf(robot: RobotParams, surface: SurfaceParams, sim: SimParams, kind: str,
                       load: float, gravity=(0.0, 0.0, -GRAVITY), pitch_inertia: float | None = None) -> str:
    """A calibration world with the robot's exact contact model, for stiction and incline checks.

    kind "body": the body's contact box alone, of mass ``load``; with
    ``pitch_inertia`` [kg m^2] it may also pitch (hinge "pitch" about y,
    positive nose-up as the paper's alpha: the box's -z face is its contact
    face here, the robot's is +z upside down).
    kind "toe": a sled of mass ``load`` on one vertical leg: the robot's radial
    spring, damper, toe mass and toe contact sphere (radial_leg_xml), the hip
    locked.
    Both move in the x-z plane (slides "x", "z"; "leg_probe" for the toe)
    with tilted ``gravity`` standing in for an incline.
    """
    joints = '<joint name="x" type="slide" axis="1 0 0"/><joint name="z" type="slide" axis="0 0 1"/>'
    inertia = (1e-3, 1e-3, 1e-3)
    if pitch_inertia is not None:
        if kind != "body":
            raise ValueError("only the body probe pitches")
        joints += '<joint name="pitch" type="hinge" axis="0 -1 0"/>'
        inertia = (pitch_inertia, pitch_inertia, pitch_inertia)
    planar = f'{joints}<inertial pos="0 0 0" mass="{load!r}" diaginertia="{_f(*inertia)}"/>'
    if kind == "body":
        z0, inner = robot.h, body_geom_xml(robot, name="probe")
        pair = pair_xml(sim, "probe", surface.mu_b, sim.body_friction_timeconst)
    elif kind == "toe":
        z0, inner = robot.l, radial_leg_xml(robot, sim, "probe")
        pair = pair_xml(sim, "toe_probe", surface.mu_t, sim.toe_friction_timeconst)
    else:
        raise ValueError(f"unknown probe kind {kind!r}")
    return (
        '<mujoco model="contact_probe">'
        '<compiler angle="radian" autolimits="true"/>'
        f'{option_xml(sim, gravity)}'
        f'<worldbody>{ground_xml()}'
        f'<body name="probe" pos="{_f(0, 0, z0)}">{planar}{inner}</body>'
        f'</worldbody><contact>{pair}</contact></mujoco>')
