"""Mechanics against closed forms: cantilever, friction cone, polygon geometry."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microdex.mechanics import (
    ContactForce,
    circle_distance,
    closest_point,
    friction_margin,
    holds,
    polygons_overlap,
    pull_off,
    root_stress,
    split_force,
    sticks,
    stiffness,
)
from microdex.model import Body, Finger, Pose


def test_cantilever_deflection_closed_form() -> None:
    f = Finger(radius=3.5e-6, length=250e-6, young_modulus=400e9)
    force = 100e-6
    # delta = F L^3 / (3 E I), I = pi d^4 / 64 with d = 7 um
    inertia = math.pi * (7e-6) ** 4 / 64
    delta = force * (250e-6) ** 3 / (3 * 400e9 * inertia)
    assert force / stiffness(f) == pytest.approx(delta, rel=1e-12)


def test_root_stress_closed_form() -> None:
    f = Finger(radius=3.5e-6, length=250e-6)
    # sigma = M c / I = 32 F L / (pi d^3)
    assert root_stress(450e-6, f) == pytest.approx(32 * 450e-6 * 250e-6 / (math.pi * 7e-6**3))


def test_split_force_and_cone() -> None:
    # a finger on the right edge (outward normal +x) pushing left and up
    c = split_force([-4.0, 1.0], [1.0, 0.0])
    assert c.normal == pytest.approx(4.0) and c.tangential == pytest.approx(1.0)
    assert sticks(c, 0.25) and friction_margin(c, 0.25) == pytest.approx(0.0)
    assert not sticks(ContactForce(4.0, 1.01), 0.25)
    assert sticks(ContactForce(4.0, 1.01), 0.25, adhesion=0.1)
    assert holds(ContactForce(-0.5, 0.0), adhesion=1.0)
    assert not holds(ContactForce(-1.5, 0.0), adhesion=1.0)


def test_pull_off_eq14() -> None:
    assert pull_off(10e3, 5e4 * 1e-12) == pytest.approx(500e-6)


square = Body.square(220e-6, 100e-6)


def test_point_and_circle_distance_to_square() -> None:
    c = closest_point(square.points, [200e-6, 0.0])
    assert c.signed_distance == pytest.approx(90e-6)
    assert c.edge == 1 and np.allclose(c.normal, [1, 0])
    corner = closest_point(square.points, [120e-6, 120e-6])
    assert corner.signed_distance == pytest.approx(math.hypot(10e-6, 10e-6))
    inside = closest_point(square.points, [100e-6, 0.0])
    assert inside.signed_distance == pytest.approx(-10e-6) and inside.edge == 1
    assert circle_distance(square.points, [113.5e-6, 5e-6], 3.5e-6) == pytest.approx(0, abs=1e-18)


@settings(max_examples=100, deadline=None)
@given(st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3), st.floats(-4, 4))
def test_distance_is_rigid_invariant(x: float, y: float, theta: float) -> None:
    pose = Pose(x, y, theta)
    q = np.array([150e-6, -40e-6])
    d0 = closest_point(square.points, q).signed_distance
    d1 = closest_point(pose.to_world(square.points), pose.to_world(q)).signed_distance
    assert d1 == pytest.approx(d0, rel=1e-9, abs=1e-15)


def test_lowest_vertex_height_closed_forms() -> None:
    """`Body.lowest_y`: a w x h rectangle's lowest vertex lies h/2 below its centre, w/2
    turned by 90°; a square of side a turned by 45° stands on a corner a/√2 below it; the
    centre's x does not matter."""
    w, h = 4e-6, 2e-6
    r = Body.rectangle(w, h, 1e-6)
    assert r.lowest_y(Pose(3e-6, 5e-6, 0.0)) == pytest.approx(5e-6 - h / 2, abs=1e-18)
    assert r.lowest_y(Pose(-7e-6, 5e-6, math.pi / 2)) == pytest.approx(5e-6 - w / 2,
                                                                        abs=1e-18)
    a = 2e-6
    sq = Body.square(a, 1e-6)
    assert sq.lowest_y(Pose(theta=math.pi / 4)) == pytest.approx(-a / math.sqrt(2), abs=1e-18)
    assert sq.lowest_y(Pose(theta=0.3)) > -a / math.sqrt(2)  # only the diagonal reaches it


def test_pose_round_trip_and_matrix() -> None:
    pose = Pose(1e-4, 2e-4, 0.7)
    p = np.array([[3e-5, -4e-5], [1e-6, 2e-6]])
    assert np.allclose(pose.to_object(pose.to_world(p)), p, atol=1e-18)
    h = pose.matrix() @ np.array([3e-5, -4e-5, 1.0])
    assert np.allclose(h[:2], pose.to_world(p[0]))


def test_polygons_overlap() -> None:
    other = Body.square(100e-6, 1e-6).points + [150e-6, 0]
    assert polygons_overlap(square.points, other)
    assert not polygons_overlap(square.points, other + [11e-6, 0])


def test_polygon_is_recentred_and_convex_checked() -> None:
    b = Body.polygon([(0, 0), (2e-4, 0), (2e-4, 1e-4), (0, 1e-4)], 1e-4)
    assert np.allclose(b.points.mean(axis=0), 0, atol=1e-18)
    with pytest.raises(ValueError, match="convex"):
        Body((( 0, 0), (1, 0), (0.2, 0.2), (0, 1)), 1.0)
