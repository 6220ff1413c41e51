"""Planar kinematics: conventions, eqs. (1)-(2), toe velocities and the pitch reset from a leg angle."""
import dataclasses
import math

import numpy as np
import pytest

from rhex_flip.model import kinematics as kin
from rhex_flip.model.params import load_robot
from rhex_flip.spec import ParameterError

P = load_robot()


def test_toe_and_hip_angles_are_inverses():
    rng = np.random.default_rng(0)
    for _ in range(200):
        alpha, phi = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi, 3)
        back = kin.hip_angles(alpha, kin.toe_angles(alpha, phi))
        assert np.allclose(np.angle(np.exp(1j * (back - phi))), 0.0, atol=1e-12)
        assert (back > -math.pi).all() and (back <= math.pi).all()


def test_leg_pointing_at_the_ground_has_phi_pi_at_zero_pitch():
    assert kin.toe_angles(0.0, [math.pi] * 3) == pytest.approx([math.pi / 2] * 3)
    toes = kin.toe_positions(P, 0.0, 0.0, 1.0, kin.toe_angles(0.0, [math.pi] * 3))
    assert toes == pytest.approx(np.column_stack((P.leg_offsets, [1.0 - P.l] * 3)), abs=1e-12)


def test_toe_is_the_lowest_point_of_the_round_toe_along_the_leg():
    """Lowest point: the sphere's centre at l - r along (cos gamma, -sin gamma), then r straight down."""
    alpha, y_b, z_b, gamma = 0.4, 0.3, 0.2, np.array([0.2, 1.0, 2.5])
    hips = kin.hip_positions(P, alpha, y_b, z_b)
    for i in range(3):
        assert hips[i] == pytest.approx(kin.body_point(P, alpha, y_b, z_b, P.leg_offsets[i], 0.0))
    toes = kin.toe_positions(P, alpha, y_b, z_b, gamma)
    centre = (P.l - P.toe_radius) * np.column_stack((np.cos(gamma), -np.sin(gamma)))
    assert toes - hips == pytest.approx(centre - [0.0, P.toe_radius])
    point_toe = dataclasses.replace(P, toe_radius=0.0)   # the paper's point toe at l
    assert kin.toe_positions(point_toe, alpha, y_b, z_b, gamma) - hips == pytest.approx(
        P.l * np.column_stack((np.cos(gamma), -np.sin(gamma))))


def test_corners_rotate_nose_up_with_positive_alpha():
    assert kin.tail_corner(P, 0.0, 0.0, 0.0) == pytest.approx([-P.d, -P.h])
    assert kin.nose_corner(P, 0.0, 0.0, 0.0) == pytest.approx([P.d, -P.h])
    a = 0.3
    assert kin.nose_corner(P, a, 0.0, 0.0)[1] > kin.tail_corner(P, a, 0.0, 0.0)[1]
    ey, ez = kin.com_from_tail(P, a)
    assert kin.tail_corner(P, a, 1.0, ez) == pytest.approx([1.0 - ey, 0.0], abs=1e-15)


@pytest.mark.parametrize("alpha", [0.0, 0.3, -0.3, 1.2, 2.0, -2.5])
def test_body_clearance_is_the_lowest_corner_eq1(alpha):
    z_b = 0.4
    corners = [kin.body_point(P, alpha, 0.0, z_b, a, b)[1] for a in (-P.d, P.d) for b in (-P.h, P.h)]
    assert kin.body_clearance(P, alpha, z_b) == pytest.approx(min(corners), abs=1e-15)
    if 0.0 <= alpha <= math.pi / 2:   # the paper's form of (1) with the tail corner lowest
        assert kin.body_clearance(P, alpha, z_b) == pytest.approx(z_b - P.d * math.sin(alpha) - P.h * math.cos(alpha))


def test_legs_reach_the_ground_when_hips_are_within_l_eq2():
    alpha = 0.3
    hip_z = lambda z_b: z_b + np.array(P.leg_offsets) * math.sin(alpha)  # noqa: E731
    for z_b in (0.06, 0.1, 0.15, 0.2, 0.3):
        assert (kin.legs_reach(P, alpha, z_b) == (hip_z(z_b) <= P.l)).all()
    ez = kin.com_from_tail(P, alpha)[1]     # tail down at 0.3 rad: rear and middle reach, the front not
    assert kin.legs_reach(P, 0.6, kin.com_from_tail(P, 0.6)[1]).tolist() == [True, False, False]
    assert kin.legs_reach(P, alpha, ez).tolist() == [True, True, False]


def test_legs_in_contact_use_the_toe_height_and_tolerance():
    alpha = 0.1
    z_b = kin.com_from_tail(P, alpha)[1]
    hip_z = z_b + np.array(P.leg_offsets) * math.sin(alpha)
    gamma = kin.touch_angle(P, hip_z)
    assert kin.toe_heights(P, alpha, z_b, gamma) == pytest.approx([0, 0, 0], abs=1e-15)
    assert kin.legs_in_contact(P, alpha, z_b, gamma).all()
    lifted = gamma - np.array([0.0, 0.2, 0.0])            # middle toe ~3 cm up
    assert kin.legs_in_contact(P, alpha, z_b, lifted).tolist() == [True, False, True]
    assert kin.legs_in_contact(P, alpha, z_b, lifted, tol=0.05).all()


def test_toe_velocities_match_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, ad = rng.uniform(0, 1.2), rng.uniform(-3, 3)
        g, gd = rng.uniform(0.2, 2.8, 3), rng.uniform(-5, 5, 3)
        y_t, y_t_dot, h = 0.1, rng.uniform(-1, 1), 1e-6

        def toes(t):
            alpha, gamma = a + ad * t, g + gd * t
            ey, ez = kin.com_from_tail(P, alpha)
            return kin.toe_positions(P, alpha, y_t + y_t_dot * t + ey, ez, gamma)[:, 0]

        fd = (toes(h) - toes(-h)) / (2 * h)   # the lowest point, which moves with the toe's centre
        rolling = -P.toe_radius * gd           # the material point there: the toe turns with its leg
        assert kin.toe_velocities(P, a, ad, g, gd, y_t_dot) == pytest.approx(fd + rolling, abs=1e-7)
        stuck = kin.tail_velocity_stuck_rear(P, a, ad, g, gd)
        assert kin.toe_velocities(P, a, ad, g, gd, stuck)[0] == pytest.approx(0.0, abs=1e-12)


def test_pitch_from_leg_recovers_the_pitch_with_tail_and_toe_down():
    rng = np.random.default_rng(2)
    done = 0
    while done < 300:
        alpha, leg = rng.uniform(0.0, math.pi / 2), int(rng.integers(3))
        hip_z = (P.d + P.leg_offsets[leg]) * math.sin(alpha) + P.h * math.cos(alpha)
        if hip_z >= P.l:
            continue
        g = float(kin.touch_angle(P, hip_z))
        g = g if rng.random() < 0.5 else math.pi - g
        phi = float(kin.hip_angles(alpha, g))
        assert kin.pitch_from_leg(P, leg, phi) == pytest.approx(alpha, abs=1e-12)
        done += 1


def test_pitch_from_leg_returns_none_without_a_solution():
    assert kin.pitch_from_leg(P, 0, 0.0) is None          # phi = 0: the leg points up, away from the ground
    assert kin.pitch_from_leg(P, 2, math.pi / 2) is None  # leg along the body: no pitch puts its toe down
    for phi in np.linspace(-math.pi, math.pi, 73):
        a = kin.pitch_from_leg(P, 2, phi)
        if a is not None:
            ez = kin.com_from_tail(P, a)[1]
            gamma = kin.toe_angles(a, [phi] * 3)
            assert kin.toe_heights(P, a, ez, gamma)[2] == pytest.approx(0.0, abs=1e-12)
            assert 0.0 <= a <= math.pi / 2


@pytest.mark.parametrize("call, name", [
    (lambda: kin.pitch_from_leg(P, 3, 1.0), "leg"),
    (lambda: kin.pitch_from_leg(P, 0, float("nan")), "phi"),
    (lambda: kin.toe_positions(P, 0.0, 0.0, 0.1, [1.0, 2.0]), "gamma"),
    (lambda: kin.toe_velocities(P, 0.0, 0.0, [1.0] * 3, [1.0, np.inf, 0.0], 0.0), "gamma_dot"),
])
def test_bad_inputs_raise_model_input_error(call, name):
    with pytest.raises(ParameterError, match=name):
        call()


def test_pair_angles_are_circular_means_across_the_pi_seam():
    from rhex_flip.model.kinematics import pair_angles
    phi = [3.1, -3.1, 0.2, 0.4, -1.0, -1.0]  # the rear pair straddles +-pi
    out = pair_angles(phi)
    assert abs(abs(out[0]) - np.pi) < 1e-12 and out[1] == pytest.approx(0.3) and out[2] == pytest.approx(-1.0)


def test_pitch_from_legs_is_the_highest_propping_pair():
    from rhex_flip.model.kinematics import hip_angles, pitch_from_leg, pitch_from_legs
    p = load_robot()
    phi = np.repeat([hip_angles(0.0, [0.3])[0], hip_angles(0.3, [np.pi / 2])[0], hip_angles(0.25, [np.pi / 2])[0]], 2)
    each = [pitch_from_leg(p, i, float(phi[2 * i])) for i in range(3)]
    assert sum(a is not None for a in each) >= 2  # a real choice between pairs
    assert pitch_from_legs(p, phi) == pytest.approx(max(a for a in each if a is not None), abs=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.3])
def test_swing_through_air_never_points_the_toe_straight_down_on_the_way(alpha):
    rng = np.random.default_rng(7)
    phi, target = rng.uniform(-np.pi, np.pi, 200), rng.uniform(-np.pi, np.pi, 200)
    delta = kin.swing_through_air(alpha, phi, target)
    np.testing.assert_allclose(kin.wrap(phi + delta - target), 0.0, atol=1e-12)  # it ends at the target
    for p0, d in zip(phi, delta):
        gamma = kin.toe_angles(alpha, p0 + np.linspace(0.0, d, 400)[1:-1])
        assert np.all(np.abs(kin.wrap(gamma - np.pi / 2)) > np.abs(d) / 400), (p0, d)  # never straight down
    short = np.abs(kin.wrap(target - phi))
    assert np.all((np.abs(delta) == short) | (np.abs(delta) == 2 * np.pi - short))
    assert 50 < np.sum(np.abs(delta) > short + 1e-12) < 150  # the long way round where the short one crosses


def test_swing_through_air_from_a_toe_resting_behind_the_hip_goes_over_the_top():
    # upside down, toe resting tail-side (gamma ~ pi - 0.25), target toe ahead (gamma 0.3): not through pi/2
    assert kin.swing_through_air(0.0, 1.82, -1.87) == pytest.approx(-1.87 - 1.82)
    assert kin.swing_through_air(0.0, -1.82, -1.87) == pytest.approx(-0.05)  # same side: the short way
