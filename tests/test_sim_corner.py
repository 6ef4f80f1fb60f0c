"""The corner-substrate contact (sim/corner.py) against closed forms: the symmetric
corner-down state, the cone boundary, the pull-off, and a held square lowered onto its
corner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_sim_contacts import SCENE, lifted_then

from microdex.mechanics import stiffness
from microdex.mechanics.contact import CORNER_WIDTH
from microdex.sim import simulate_bases
from microdex.sim.corner import corner_pull_off, solve_pivot
from microdex.sim.geometry import SimGeometry, geometry_of
from microdex.sim.modes import violations
from microdex.sim.state import PIVOT, STICK, FingerMode, Modes, Sol

A = 110e-6  # half side
RD = SCENE.finger.radius
K = stiffness(SCENE.finger)
C = 1 / math.sqrt(2)
TH = math.radians(45.0)
PX = 300e-6  # where the corner rests
A_C = SCENE.substrate.adhesion * SCENE.body.thickness * CORNER_WIDTH  # f_ad h w_c


def corner_down(u: float, n1: float, n2: float) -> tuple[list[float], Modes]:
    """Square at 45 deg on its lowest vertex (0) at x = PX; fingers 1 and 2 stick on the
    upper edges 1 (upper right) and 2 (upper left), `u` along each edge past its middle,
    their bases pressed along the inward normals for normal forces n1, n2; finger 3 free."""
    centre = (PX, math.sqrt(2) * A)
    normals = ((C, C), (-C, C))
    tangents = ((-C, C), (-C, -C))
    base: list[float] = []
    for n, t, force in zip(normals, tangents, (n1, n2), strict=True):
        contact = (centre[0] + A * n[0] + u * t[0], centre[1] + A * n[1] + u * t[1])
        tip = (contact[0] + RD * n[0], contact[1] + RD * n[1])
        base += [tip[0] - force / K * n[0], tip[1] - force / K * n[1]]
    base += [PX + 600e-6, 0.0]
    fingers = (FingerMode(STICK, 1, A + u, TH), FingerMode(STICK, 2, A + u, TH), FingerMode())
    modes = Modes(fingers, PIVOT, 0.0, PX, 0.0, TH, 0, pivot=0)
    return base, modes


def geometry(mu_s: float) -> SimGeometry:
    g = geometry_of(SCENE)
    return SimGeometry(**{**g.__dict__, "mu_s": mu_s})


def solved(g: SimGeometry, base: list[float], modes: Modes) -> Sol:
    sol = solve_pivot(g, modes, base, None)
    assert sol is not None
    return sol


def test_corner_pull_off_is_the_adhesion_of_a_thin_strip() -> None:
    # 10 kPa x 100 um x 1 um = 1 uN, against 220 uN for the 220 um face lying flat
    assert corner_pull_off(geometry_of(SCENE)) == pytest.approx(1e-6, rel=1e-12)


def test_symmetric_corner_down_state() -> None:
    """Mid-edge fingers pressing with N each: the square stays at 45 deg, the fingers'
    horizontal components cancel and the corner carries the sum of their vertical
    components, 2 N cos 45 (DESIGN.md §5)."""
    n = 200e-6
    g = geometry(0.25)
    base, modes = corner_down(0.0, n, n)
    sol = solved(g, base, modes)
    assert sol.th == pytest.approx(TH, abs=1e-12)
    assert sol.x == pytest.approx(PX, abs=1e-15) and sol.y == pytest.approx(math.sqrt(2) * A)
    assert sol.fx[0] == pytest.approx(-n * C, rel=1e-9)
    assert sol.fx[1] == pytest.approx(n * C, rel=1e-9)
    fx, fy = sol.force_sum()
    assert abs(fx) < 1e-9 * n
    assert -fy == pytest.approx(2 * n * C, rel=1e-9)  # the corner's reaction
    assert sol.T[0] == pytest.approx(0.0, abs=1e-9 * n)
    assert violations(g, modes, sol, sol, base) == []


@pytest.mark.parametrize("u", [10e-6, 20e-6, -30e-6])
def test_corner_cone_boundary(u: float) -> None:
    """Contacts `u` past mid-edge: with normal forces only, torque about the corner
    N1 (a + u) = N2 (a - u); then sum f_x = (N2 - N1) cos 45 and the corner needs
    mu_s >= |N2 - N1| cos 45 / ((N1 + N2) cos 45 + A_c). Just above it sticks, just below
    the corner slides."""
    n2 = 200e-6
    n1 = n2 * (A - u) / (A + u)
    need = abs(n2 - n1) * C / ((n1 + n2) * C + A_C)
    for mu_s, expect in ((need * 1.001, []), (need * 0.999, [(-1, "corner_slide")])):
        g = geometry(mu_s)
        base, modes = corner_down(u, n1, n2)
        sol = solved(g, base, modes)
        assert sol.th == pytest.approx(TH, abs=1e-11)  # the closed-form state is exact
        assert sol.N[0] == pytest.approx(n1, rel=1e-9)
        assert sol.N[1] == pytest.approx(n2, rel=1e-9)
        assert violations(g, modes, sol, sol, base) == expect


def test_corner_lifts_off_beyond_its_pull_off() -> None:
    """Pulled up (negative normal forces) the corner holds down to -A_c, then lifts."""
    g = geometry(10.0)
    for pull, expect in ((0.99 * A_C, []), (1.01 * A_C, [(-1, "corner_lift")])):
        base, modes = corner_down(0.0, -pull / (2 * C), -pull / (2 * C))
        sol = solved(g, base, modes)
        assert sol.force_sum()[1] == pytest.approx(pull, rel=1e-9)
        assert [v for v in violations(g, modes, sol, sol, base) if v[1] != "lost"] == expect


def test_a_held_square_lowered_onto_its_corner_rests_on_it() -> None:
    """Turned to 45 deg, then lowered 3 um past the touch: the corner meets the substrate
    under the centre and sticks; the object keeps its angle (the touch is no failure)."""
    seq = lifted_then(TH, 0.0)
    a = seq.now
    lift = 60e-6
    touch_drop = A + lift - math.sqrt(2) * A  # centre height above the touch
    seq.move("lower", 1.0, {1: (a[1, 0], a[1, 1] - touch_drop - 3e-6),
                            2: (a[2, 0], a[2, 1] - touch_drop - 3e-6)})
    t, base = seq.arrays()
    tr = simulate_bases(t, base, SCENE, require_resting=False)
    touch = tr.events_of("corner_contact")
    assert len(touch) == 1
    assert abs(touch[0].values["tilt"]) == pytest.approx(TH, abs=1e-3)
    assert not tr.events_of("corner_on_substrate")
    assert tr.substrate[-1] == "corner"
    assert tr.obj_pose[-1, 2] == pytest.approx(TH, abs=math.radians(0.2))
    assert tr.obj_pose[-1, 1] == pytest.approx(math.sqrt(2) * A, abs=1e-9)
    # the corner carries the fingers' push: -sum f_y > 0, within its cone
    fx, fy = tr.force[-1].sum(axis=0)
    assert -fy > 0 and abs(fx) <= SCENE.substrate.friction * (-fy + A_C)
    assert tr.outcome.success, tr.outcome
    assert np.all(tr.mode[-1, 1:] == "stick")
