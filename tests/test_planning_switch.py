"""The pair switch against the substrate: its intended statics against closed forms and
against the simulator's corner contact, and its refusals (substrate friction, supports)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.errors import PlanningError
from microdex.mechanics import stiffness
from microdex.model import Scene
from microdex.planning.pair_switch import corner_pull_off, refuse_switch
from microdex.planning.switch_statics import corner_state, switch_frame, switch_states
from microdex.sim.corner import solve_pivot
from microdex.sim.geometry import geometry_of
from microdex.sim.state import PIVOT, STICK, FingerMode, Modes

SCENE = paper220()
A = 110e-6
C = 1 / math.sqrt(2)
FR = SCENE.task.rotation_force
AFO = SCENE.contact.finger_pull_off


def cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


@pytest.mark.parametrize("sign", [1, -1])
def test_three_contact_state_closed_form(sign: int) -> None:
    """Mid-edge contacts, the two upper fingers pressing with F_s each: the corner carries
    the sum of their vertical components, 2 F_s cos 45°, and their horizontal components
    cancel (DESIGN.md §5); no friction is needed anywhere."""
    frame = switch_frame(A, 0.0, 300e-6, sign, {})
    assert frame.centre == pytest.approx([300e-6, math.sqrt(2) * A], abs=1e-15)
    fs = 180e-6
    s = corner_state(frame, "switch_leave", {"up": fs, "top": fs})
    fy = sum(f[1] for f in s.force.values())
    assert s.corner_normal == pytest.approx(-fy, rel=1e-12)
    assert s.corner_normal == pytest.approx(2 * fs * C, rel=1e-12)
    assert abs(s.corner_tangential) < 1e-12 * fs
    assert s.ratio == pytest.approx(0.0, abs=1e-12)
    # the landing: the upper gripping finger presses harder by F_s, the reaction stays
    # vertical and as large: (N_up - N_low) n_up + N_top n_top = F_s (n_up + n_top)
    land = corner_state(frame, "switch_land", {"low": FR, "up": FR + fs, "top": fs})
    assert land.reaction == pytest.approx([0.0, 2 * fs * C], abs=1e-12 * fs)


def test_every_state_balances_forces_and_torque_about_the_corner() -> None:
    """With rolled contacts the designed normal forces leave a torque about the corner; the
    fingers' tangential forces (common ratio T/N) cancel it, and the corner takes the rest."""
    y = SCENE.finger.radius * math.pi / 4  # rolled by 45°, eq. (6)
    frame = switch_frame(A, 0.0, 0.0, 1, {"low": y, "up": -y})
    for s in switch_states(frame, FR, FR, AFO):
        total = sum(s.force.values()) + s.reaction
        assert np.abs(total).max() < 1e-15
        torque = sum(cross(frame.edges[r][0] - frame.corner, f) for r, f in s.force.items())
        assert abs(torque) < 1e-18  # N m, against ~5e-8 for one finger's force at mid-edge
        for role, f in s.force.items():  # the tangential part is ratio * N for pushers
            _, n, t = frame.edges[role]
            n_force = s.normal[role]
            assert -float(f @ n) == pytest.approx(n_force, rel=1e-12)
            assert abs(float(f @ t)) == pytest.approx(abs(s.ratio) * max(n_force, 0.0),
                                                      abs=1e-15)


def test_the_planned_three_contact_state_is_the_simulators_equilibrium() -> None:
    """The bases that make the planned forces, given to the simulator's corner contact
    (an independent Newton solve with the springs, eq. (1)): the square stays at 45° and
    every force is the planned one."""
    frame = switch_frame(A, 0.0, 300e-6, 1, {})
    s = corner_state(frame, "switch_leave", {"up": FR, "top": FR})
    k, rd = stiffness(SCENE.finger), SCENE.finger.radius
    base: list[float] = []
    for role in ("up", "top"):
        p, n, _ = frame.edges[role]
        base += list(p + rd * n + s.force[role] / k)
    base += [1e-3, 0.0]
    g = geometry_of(SCENE)
    # object frame of the simulator: edge 1 (+x) is the planner's right (upper at +45°)
    # edge 2 (+y) its top; abscissae at mid-edge
    fingers = (FingerMode(STICK, 1, A, math.pi / 4), FingerMode(STICK, 2, A, math.pi / 4),
               FingerMode())
    modes = Modes(fingers, PIVOT, 0.0, 300e-6, 0.0, math.pi / 4, 0, pivot=0)
    sol = solve_pivot(g, modes, base, None)
    assert sol is not None
    assert sol.th == pytest.approx(math.pi / 4, abs=1e-12)
    for i, role in enumerate(("up", "top")):
        assert [sol.fx[i], sol.fy[i]] == pytest.approx(list(s.force[role]), rel=1e-9)
    assert -sum(sol.fy) == pytest.approx(s.corner_normal, rel=1e-9)


def with_friction(mu_s: float) -> Scene:
    return dataclasses.replace(SCENE, substrate=dataclasses.replace(SCENE.substrate,
                                                                    friction=mu_s))


def need(sign: int) -> float:
    """The corner's friction need of the route at turn `sign` * 45°, from the states."""
    # rolled by sign * 45°, eq. (6): the left contact by +R_d dtheta, the right by -R_d
    # dtheta; the lower gripped edge is the left one at +45°, the right one at -45°
    y = SCENE.finger.radius * math.pi / 4
    frame = switch_frame(A, 0.0, SCENE.object_x, sign, {"low": y, "up": -y})
    states = switch_states(frame, FR, FR, AFO)[1:5]
    a_c = corner_pull_off(SCENE)
    return max(abs(s.corner_tangential) / (s.corner_normal + a_c) for s in states)


def test_switch_refused_when_the_substrate_friction_is_too_small() -> None:
    """Below the smaller of the two turns' needs, the refusal names the corner's cone and
    its numbers; just above it the statics pass and the supports decide."""
    lowest = min(need(1), need(-1))
    assert 0.01 < lowest < 0.05  # a few µN of pull-off and offsets on ~300 µN
    task = dataclasses.replace(SCENE.task, rotation=math.radians(90))
    with pytest.raises(PlanningError) as e:
        refuse_switch(with_friction(0.99 * lowest), task)
    assert e.value.rule == "switch corner friction cone"
    assert f"{0.99 * lowest:.4g}" in str(e.value) and "90°" in str(e.value)
    with pytest.raises(PlanningError) as e:
        refuse_switch(with_friction(1.01 * lowest), task)
    assert e.value.rule == "support clearance"


@pytest.mark.parametrize("degrees", [90, -90])
def test_switch_refused_when_the_supports_block_the_only_route(degrees: int) -> None:
    """With the default supports (2 mm triangles) the finger that must go from one lower
    edge to the other over the top overlaps the supports of the two fingers pressing the
    corner on every route tried: the switch is refused with the fingers and the numbers
    (the planner tumbles the square instead, tumble.py)."""
    task = dataclasses.replace(SCENE.task, rotation=math.radians(degrees),
                               translation=(100e-6, 0.0))
    with pytest.raises(PlanningError) as e:
        refuse_switch(SCENE, task)
    msg = str(e.value)
    assert e.value.rule == "support clearance"
    assert f"release asked at {degrees}°" in msg and "µm" in msg and "finger" in msg
    overlap = float(msg.split("overlap by at least ")[1].split(" µm")[0])
    assert overlap > 10.0
