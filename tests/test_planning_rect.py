"""A 300 x 150 um silicon rectangle (examples/rect_300x150um.toml): every multiple of 90°
placed, the quarter turns by a tumble over a corner (planning/tumble.py) whose friction
needs depend on the edge lengths, checked against closed forms and simulated."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import test_planning_tumble as tumble_tests
from test_planning_tumble import assert_corner_cone_boundary

from microdex import design
from microdex.errors import PlanningError
from microdex.io import load_scene
from microdex.planning import Plan
from microdex.sim import simulate_plan

SCENE = load_scene(Path(__file__).resolve().parents[1] / "examples" / "rect_300x150um.toml")
W, H, T = 300e-6, 150e-6, 100e-6  # width (lying), height, thickness
MU, F_AD, F_R, R_D, A_FO = 0.25, 10e3, 225e-6, 3.5e-6, 20e-6
S, TILT = 20e-6, math.radians(20.0)  # the tumble's contact inset and corner-down tilt
A_C = F_AD * T * 1e-6  # the corner's pull-off: a 1 um strip of the face, eq. (14)


def planned(degrees: float, scene=SCENE) -> Plan:
    """The rectangle turned by `degrees` with a 100 µm translation."""
    return tumble_tests.planned(degrees, scene)


def check(p: Plan, rule: str) -> float:
    return next(c.value for c in p.checks if c.rule == rule)


def test_the_example_meets_the_design_rules_on_its_wide_face() -> None:
    """Lying on its 300 um face the pull-off is f_ad W h = 300 uN, eq. (14): the grasp
    needs N >= F_ad / (2 mu) = 600 uN (2); 620 uN stresses the 200 um fibres to
    4 F H_d / (pi R^3) = 3.68 GPa < 4.5 GPa (13a)."""
    assert SCENE.body.shape == "rectangle"
    assert SCENE.substrate_pull_off() == pytest.approx(F_AD * W * T)
    assert design(SCENE).feasible
    p = planned(0)
    limit = next(c.limit for c in p.checks if c.rule == "grasp normal force")
    assert limit == pytest.approx(F_AD * W * T / (2 * MU))
    sigma = 4 * 620e-6 * 200e-6 / (math.pi * R_D**3)
    assert sigma == pytest.approx(3.682e9, rel=1e-3) and sigma < 4.5e9


@pytest.fixture(scope="module", params=[0, 180, -180, 360, 90, 270, -90, -270, 450])
def placed(request: pytest.FixtureRequest) -> tuple[int, Plan]:
    return request.param, planned(request.param)


def test_every_multiple_of_90_is_placed_and_simulated_to_success(
        placed: tuple[int, Plan]) -> None:
    """After an odd quarter turn the rectangle stands on a 150 um edge, its centre W/2 up;
    after an even one it lies on a 300 um edge, H/2 up. The simulator (with the corner
    contact) ends within 1 um and 0.1° of that pose."""
    degrees, p = placed
    assert all(c.ok or c.warning for c in p.checks)
    names = [ph.name for ph in p.phases]
    odd = degrees % 180 != 0
    assert ("tumble" in names) == odd
    y = W / 2 if odd else H / 2
    x0 = SCENE.initial_pose.x
    assert p.target_pose == pytest.approx([x0 + 100e-6, y, math.radians(degrees)], abs=1e-11)
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    err = tr.outcome.pose_error
    assert err is not None
    assert math.hypot(err[0], err[1]) < 1e-6 and abs(err[2]) < math.radians(0.1)
    if odd:
        assert not tr.events_of("corner_on_substrate")
        assert len(tr.events_of("corner_contact")) == 1


@pytest.mark.parametrize("degrees", [90, 270])
def test_the_tumble_fingers_need_inset_over_their_edge_length(degrees: int) -> None:
    """Each finger on the corner pushes along the line from its contact to the pivot, so
    its T/N is its offset over that line's length, eq. (5): the side finger over W, the top
    one over H (the short lever). The top contact rolls by R_d (90° - 20°) away from its
    corner during the tumble: the need is (s + R_d (pi/2 - 20°)) / H = 0.162, twice the
    same inset over W (on a 220 um square it would be 0.110)."""
    p = planned(degrees)
    need = (S + R_D * (math.pi / 2 - TILT)) / H
    assert check(p, "tumble friction cone") == pytest.approx(need, rel=1e-6)
    assert need > 1.9 * (S + R_D * (math.pi / 2 - TILT)) / W


def _rot(th: float) -> np.ndarray:
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])


def _lean(th: float, f_stay: float, f_top: float, s_stay: float, s_top: float,
          extra: np.ndarray) -> float:
    """|R_t| / (R_n + A_c) of the corner's reaction R = -(sum of the finger forces), the side
    finger's line to the pivot W long, the top finger's H long, both offset by their insets."""
    u_stay = _rot(th) @ np.array([-W, -s_stay]) / math.hypot(W, s_stay)
    u_top = _rot(th) @ np.array([-s_top, -H]) / math.hypot(H, s_top)
    total = f_stay * u_stay + f_top * u_top + extra
    return abs(total[0]) / (-total[1] + A_C)


def test_corner_friction_need_in_closed_form_and_the_refusal_below_it() -> None:
    """The corner's friction need is the larger of: the instant the gripping finger beside
    the pivot lets go pulling with its pull-off A_fo (forces F sin 20°, F cos 20°), and the
    end of the tumble (F on the side finger, the floor 0.1 F on the top one), with the
    rectangle's two lever lengths. Just below it the plan is refused naming the corner's
    cone and the need; just above it the plan is made."""
    let_go = _lean(TILT, F_R * math.sin(TILT), F_R * math.cos(TILT), S - R_D * TILT, S,
                   A_FO * (_rot(TILT) @ [-1.0, 0.0]))
    end = _lean(math.pi / 2, F_R, 0.1 * F_R, S - R_D * math.pi / 2,
                S + R_D * (math.pi / 2 - TILT), np.zeros(2))
    need = max(let_go, end)
    assert check(planned(90), "corner friction cone") == pytest.approx(need, rel=1e-6)
    assert_corner_cone_boundary(SCENE, need)


@pytest.mark.parametrize(("degrees", "held"), [(630, "540°"), (-450, "-360°")])
def test_an_orientation_with_no_clear_gait_is_refused_with_its_numbers(
        degrees: int, held: str) -> None:
    """Beyond a turn and a half no gait of held turns is clear for this rectangle (nor
    with a placement in between): refused naming the rule, the turns and the edges."""
    with pytest.raises(PlanningError) as e:
        planned(degrees)
    assert e.value.rule == "support clearance"
    msg = str(e.value)
    assert f"release asked at {degrees}°" in msg and f"held turns by {held}" in msg
    assert "300 µm × 150 µm" in msg and "gripped on its 150 µm edges 300 µm apart" in msg


@pytest.mark.parametrize("degrees", [90, -90])
def test_the_rectangle_turns_on_its_corner_with_no_torque(degrees: int) -> None:
    """Through the tumble the lowest corner of the W x H outline stays on the substrate
    (the pivot), the two fingers' forces have no torque about it, and the corner pushes up."""
    p = planned(degrees)
    ph = next(ph for ph in p.phases if ph.name == "tumble")
    m = (p.samples.t >= ph.t_start) & (p.samples.t <= ph.t_end)
    pose, contact, force = (p.samples.object_pose[m], p.samples.contact_point[m],
                            p.samples.force[m])
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    a, b = W / 2, H / 2
    corners = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    wy = pose[:, 1, None] + s[:, None] * corners[None, :, 0] + c[:, None] * corners[None, :, 1]
    low = np.argmin(wy, axis=1)
    assert np.abs(wy.min(axis=1)).max() < 1e-12
    assert len(set(low.tolist())) == 1  # one corner all the way
    px = pose[:, 0] + c * corners[low, 0] - s * corners[low, 1]
    on = np.isfinite(contact[..., 0])
    f = np.where(on[..., None], force, 0.0)
    rx, ry = contact[..., 0] - px[:, None], contact[..., 1]
    torque = np.where(on, rx * f[..., 1] - ry * f[..., 0], 0.0).sum(axis=1)
    assert np.abs(torque).max() < 1e-15  # N m, against ~7e-8 for 225 uN at 300 um
    assert (-f.sum(axis=1)[:, 1] > 100e-6).all()
