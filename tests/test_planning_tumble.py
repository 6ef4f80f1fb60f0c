"""A quarter turn placed by tumbling the square over a corner (planning/tumble.py): planned,
checked against closed forms, and simulated with the corner contact (sim/corner.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.errors import PlanningError
from microdex.model import Scene
from microdex.planning import Plan, plan
from microdex.sim import simulate_plan

SCENE = paper220()
A = 110e-6
TUMBLE_PHASES = ("corner_down", "corner_land", "corner_leave", "tumble")


def planned(degrees: float, scene=SCENE) -> Plan:
    task = dataclasses.replace(scene.task, rotation=math.radians(degrees),
                               translation=(100e-6, 0.0))
    return plan(scene, task)


def assert_corner_cone_boundary(scene: Scene, need: float) -> None:
    """A 90° tumble of `scene` is made at 1.01 × the corner's friction need and refused at
    0.99 × with the rule and the need in its message."""
    for mu_s, ok in ((0.99 * need, False), (1.01 * need, True)):
        sub = dataclasses.replace(scene, substrate=dataclasses.replace(scene.substrate,
                                                                       friction=mu_s))
        if ok:
            assert all(c.ok or c.warning for c in planned(90, sub).checks)
        else:
            with pytest.raises(PlanningError) as e:
                planned(90, sub)
            assert e.value.rule == "corner friction cone"
            assert f"{need:.4g}" in str(e.value)


@pytest.fixture(scope="module", params=[90, -90, 270, -270])
def tumbled(request: pytest.FixtureRequest) -> tuple[int, Plan]:
    return request.param, planned(request.param)


def test_quarter_turns_are_planned_by_a_tumble(tumbled: tuple[int, Plan]) -> None:
    degrees, p = tumbled
    names = [ph.name for ph in p.phases]
    for name in TUMBLE_PHASES:
        assert name in names
    assert names.index("corner_down") < names.index("tumble") < names.index("retract")
    assert all(c.ok or c.warning for c in p.checks)
    assert {c.rule for c in p.checks} >= {"corner friction cone", "corner normal force",
                                          "tumble friction cone"}
    x0 = SCENE.initial_pose.x
    assert p.target_pose == pytest.approx([x0 + 100e-6, A, math.radians(degrees)], abs=1e-12)


def _phase(p: Plan, name: str) -> np.ndarray:
    ph = next(ph for ph in p.phases if ph.name == name)
    return (p.samples.t >= ph.t_start) & (p.samples.t <= ph.t_end)


def test_the_tumble_turns_on_the_corner_with_no_torque_and_a_nearly_vertical_reaction(
        tumbled: tuple[int, Plan]) -> None:
    """On the corner, the intended finger forces have no torque about the pivot (both push
    along the lines from their contacts to it) and the corner's reaction -sum f leans by at
    most s / L plus the top finger's floor (0.1 F, pushing sideways at the end) from the
    vertical, s = 20 um the contacts' inset from the corners (plus their rolling)."""
    _, p = tumbled
    m = _phase(p, "tumble")
    pose, contact, force = (p.samples.object_pose[m], p.samples.contact_point[m],
                            p.samples.force[m])
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    corners = np.array([[-A, -A], [A, -A], [A, A], [-A, A]])
    wy = pose[:, 1, None] + s[:, None] * corners[None, :, 0] + c[:, None] * corners[None, :, 1]
    low = np.argmin(wy, axis=1)
    px = pose[:, 0] + c * corners[low, 0] - s * corners[low, 1]
    assert np.abs(wy.min(axis=1)).max() < 1e-12  # the pivot stays on the substrate
    on = np.isfinite(contact[..., 0])
    f = np.where(on[..., None], force, 0.0)
    rx = contact[..., 0] - px[:, None]
    ry = contact[..., 1]
    torque = np.nansum(np.where(on, rx * f[..., 1] - ry * f[..., 0], 0.0), axis=1)
    assert np.abs(torque).max() < 1e-15  # N m, against ~5e-8 for 225 uN at 220 um
    reaction = -f.sum(axis=1)
    assert (reaction[:, 1] > 100e-6).all()
    lean = np.abs(reaction[:, 0]) / reaction[:, 1]
    assert lean.max() <= 0.1 + (20e-6 + 3.5e-6 * math.pi / 2) / 220e-6
    assert lean[: len(lean) // 2].max() <= (20e-6 + 3.5e-6 * math.pi / 2) / 220e-6


def test_tumbles_are_placed_and_simulated_to_success(tumbled: tuple[int, Plan]) -> None:
    """The simulator (corner contact with friction and adhesion) takes the corner, turns
    the square on it and seats it: final pose within 1 um and 0.1 deg of the target."""
    _, p = tumbled
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    assert not tr.events_of("corner_on_substrate")
    assert len(tr.events_of("corner_contact")) == 1
    seat = tr.events_of("substrate_attach")
    assert seat and abs(seat[-1].values["tilt"]) < math.radians(1.0)
    err = tr.outcome.pose_error
    assert err is not None
    assert math.hypot(err[0], err[1]) < 1e-6 and abs(err[2]) < math.radians(0.1)


def test_tumble_refused_when_the_substrate_friction_is_too_small() -> None:
    """The corner's friction need, in closed form, is largest either the instant the
    gripping finger beside the pivot lets go and pulls with its pull-off A_fo, or at the end
    of the tumble where the top finger keeps its floor of 0.1 F: just below the need the
    plan is refused naming the corner's cone and the numbers, just above it it is made."""
    need = next(c.value for c in planned(90).checks if c.rule == "corner friction cone")
    th0, f, a_fo, rd, s, L = math.radians(20), 225e-6, 20e-6, 3.5e-6, 20e-6, 220e-6
    a_c = 10e3 * 100e-6 * 1e-6

    def rot(th: float) -> np.ndarray:
        return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])

    def lean(th: float, f_stay: float, f_top: float, s_stay: float, s_top: float,
             extra: np.ndarray) -> float:
        u_stay = rot(th) @ np.array([-L, -s_stay]) / math.hypot(L, s_stay)
        u_top = rot(th) @ np.array([-s_top, -L]) / math.hypot(L, s_top)
        total = f_stay * u_stay + f_top * u_top + extra
        return abs(total[0]) / (-total[1] + a_c)

    # let go: at the tilt, forces F sin 20, F cos 20 along the lines to the pivot, A_fo
    # outward on the left edge; the stay contact rolled by R_d * 20 deg during the tilt
    let_go = lean(th0, f * math.sin(th0), f * math.cos(th0), s - rd * th0, s,
                  a_fo * (rot(th0) @ [-1.0, 0.0]))
    # the end: F on the stay finger, the floor 0.1 F on the top one, contacts rolled on
    end = lean(math.pi / 2, f, 0.1 * f, s - rd * math.pi / 2, s + rd * (math.pi / 2 - th0),
               np.zeros(2))
    assert need == pytest.approx(max(let_go, end), rel=1e-6)
    assert_corner_cone_boundary(SCENE, need)


@pytest.mark.parametrize("degrees", [450, -450])
def test_long_odd_quarter_turns_are_placed_then_tumbled(degrees: int) -> None:
    """Beyond 270° the held turns (rolling, three regrasps) are placed and released in
    place as usual, then the square is picked up low again and tumbled to the target."""
    p = planned(degrees)
    names = [ph.name for ph in p.phases]
    assert names.count("grasp") == 2 and names.index("release") < names.index("tumble")
    assert all(c.ok or c.warning for c in p.checks)
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    assert tr.outcome.pose_error is not None
    assert abs(tr.outcome.pose_error[2]) < math.radians(0.1)


@pytest.mark.parametrize("degrees", [90, -90, 630])
def test_su8_400um_quarter_turns_are_placed(degrees: int) -> None:
    """The 400 um SU-8 square tumbles the same way (contacts 20 um from its corners)."""
    from pathlib import Path

    from microdex.io import load_scene

    scene = load_scene(Path(__file__).resolve().parents[1] / "examples" / "su8_400um.toml")
    p = planned(degrees, scene)
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    assert tr.outcome.pose_error is not None
    assert abs(tr.outcome.pose_error[2]) < math.radians(0.1)
