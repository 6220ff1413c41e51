"""RHex's compliant legs as point masses on a damped radial spring (Sec. V), from RobotParams.

Both the simulator's legs (sim/mjcf.py) and the controller's force model (the
online friction fit) use these, so that the plant and the model share one
description of the legs.
"""
from __future__ import annotations

import math

from rhex_flip.model.params import RobotParams

# --- Mass distribution ------------------------------------------------------
# A leg is 80 g of fibreglass, ~uniform along its length l (Sec. V). Two point
# masses reproduce the two things the dynamics feel: m/3 at the toe, on the
# radial spring, is the Rayleigh effective mass of a uniform spring's free end,
# and it alone gives the uniform rod's inertia about the hip, (m/3) l^2; the
# remaining 2m/3 sits on the hip axis, rotating with the hip fixture and adding
# no inertia about it. (The rod's first moment m l/2 becomes m l/3: the
# gravity torque of a leg, ~0.05 N m, is 1 % of a motor's stall torque.)
TOE_MASS_FRACTION = 1.0 / 3.0


def leg_masses(p: RobotParams) -> tuple[float, float]:
    """(hip, toe) point masses of one leg [kg]."""
    return (1.0 - TOE_MASS_FRACTION) * p.leg_mass, TOE_MASS_FRACTION * p.leg_mass


# --- Damping from the paper's front-leg impact ------------------------------
def damping_ratio_for_restitution(e: float) -> float:
    """Damping ratio of a linear spring-damper impact with restitution e.

    A mass landing on a spring-damper leaves at e = exp(-pi zeta / sqrt(1 -
    zeta^2)) times its landing speed (half a damped period of contact).
    """
    le = math.log(e)
    return -le / math.sqrt(math.pi ** 2 + le * le)


def front_impact(p: RobotParams) -> tuple[float, float]:
    """(pitch alpha_i, effective mass per front leg [kg]) of the paper's collision (16).

    The robot, pivoting on its tail corner (-d, -h), lands on its vertical
    front legs: the front hip (d3, 0) is then at height l, i.e.
    (d + d3) sin a + h cos a = l. The effective mass of the body seen by one
    front leg is I_tail / (r^2 motors_per_pair), with I_tail = I + m (d^2 + h^2)
    the pitch inertia about the tail corner and r the horizontal lever from
    the tail corner to the front hip at that pitch.
    """
    dx = p.d + p.leg_offsets[2]
    rad = math.hypot(dx, p.h)
    if p.l >= rad:
        raise ValueError("a front leg longer than its hip's distance to the tail cannot land vertical")
    alpha = math.asin(p.l / rad) - math.atan2(p.h, dx)
    lever = dx * math.cos(alpha) - p.h * math.sin(alpha)
    i_tail = p.I + p.m * (p.d ** 2 + p.h ** 2)
    return alpha, i_tail / (lever * lever * p.motors_per_pair)


def leg_damping(p: RobotParams) -> float:
    """Radial damping of one leg [N s/m]: c = 2 zeta sqrt(k m_eff) at the front-leg impact, zeta the robot's
    leg_damping_ratio."""
    _, m_eff = front_impact(p)
    return 2.0 * p.leg_damping_ratio * math.sqrt(p.leg_stiffness * m_eff)
