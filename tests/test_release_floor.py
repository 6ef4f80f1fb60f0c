"""The floor of any release (issue 14, docs/planner.md "No release below A_fo/S"): one fibre
pulled off a resting paper_220 square, simulated, against the closed forms (R3)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_release import A_FO, FACE, NOISE, _release_start, scene_at

from microdex.planning import plan
from microdex.sim import POSITION_TOL, Perturbation, simulate_bases, simulate_plan
from microdex.sim.trace import Trace

SIDE = 220e-6


def hold_needed(phi: float, mu_s: float) -> float:
    """(R3): the least A_so that holds a pull A_fo along n = (cos phi, sin phi), n_y >= 0."""
    return A_FO * (math.sin(phi) + abs(math.cos(phi)) / mu_s)


def pull_off_at(kpa: float, phi_deg: float, mu_s: float = 0.25) -> Trace:
    """Finger 1 comes along -n onto the square (top edge at 90°, its top-left corner between
    90° and 180°, the left edge at 180°), presses 0.1 µm, and goes back along n until it
    lets go; the other fingers stay far away."""
    sc = scene_at(kpa * 1e3)
    sc = dataclasses.replace(sc, substrate=dataclasses.replace(sc.substrate, friction=mu_s))
    p0 = sc.initial_pose
    phi = math.radians(phi_deg)
    n = np.array([math.cos(phi), math.sin(phi)])
    corner = np.array([p0.x - SIDE / 2, p0.y + SIDE / 2])
    contact = {90.0: np.array([p0.x, corner[1]]),
               180.0: np.array([corner[0], p0.y + SIDE / 4])}.get(phi_deg, corner)
    touch = contact + sc.finger.radius * n
    u = np.linspace(0.0, 1.0, 201)
    out = np.concatenate([(1 - u) * 5e-6, -0.1e-6 * u, -0.1e-6 + u * 6e-6])
    base = np.zeros((len(out), 3, 2))
    base[:, 0] = touch[None] + out[:, None] * n[None]
    base[:, 1], base[:, 2] = (1e-3, 1e-3), (-1e-3, 1e-3)
    return simulate_bases(np.arange(len(out)) * 0.01, base, sc, target_pose=p0)


def _substrate_events(tr: Trace) -> list[str]:
    return [e.kind for e in tr.events if e.finger is None]


@pytest.mark.parametrize(("phi_deg", "mu_s"), [(90.0, 0.25), (90.0, 0.4), (135.0, 0.25),
                                                (135.0, 0.4), (180.0, 0.25), (180.0, 0.4)])
def test_a_pulled_off_fibre_needs_the_closed_form_hold(phi_deg: float, mu_s: float) -> None:
    need = hold_needed(math.radians(phi_deg), mu_s) / FACE / 1e3  # kPa
    above = pull_off_at(1.03 * need, phi_deg, mu_s)
    assert above.outcome.success, above.outcome.cause
    assert _substrate_events(above) == []  # the face never moves
    lost = [e for e in above.events if e.kind == "contact_lost"]
    assert len(lost) == 1 and lost[0].values["normal"] == pytest.approx(-A_FO, rel=1e-3)
    below = _substrate_events(pull_off_at(0.97 * need, phi_deg, mu_s))
    # the pull A_fo n leaves the face's hold: vertical, it lifts; with n_x, it slides first
    assert below[0] == ("substrate_detach" if phi_deg == 90.0 else "slip_start")


@pytest.mark.parametrize("phi_deg", [90.0, 120.0, 135.0, 160.0, 180.0])
def test_below_the_floor_no_pull_off_direction_holds(phi_deg: float) -> None:
    # A_so = 0.935 A_fo: the best direction (90°, R3) needs A_fo; at a corner the fibre
    # slips round towards the top and lets go there
    floor = A_FO / FACE / 1e3
    assert abs(floor - 0.90909) < 1e-4
    assert not pull_off_at(0.85, phi_deg).outcome.success
    if phi_deg == 90.0:
        assert pull_off_at(0.95, phi_deg).outcome.success


@pytest.mark.parametrize(("fraction", "ok"), [(0.97, False), (1.03, True)])
def test_the_press_release_sits_on_the_floor(fraction: float, ok: bool) -> None:
    p = plan(scene_at(fraction * A_FO / FACE, "press"))
    tr = simulate_plan(p, perturb=NOISE, seed=0)
    assert tr.outcome.success == ok, tr.outcome.cause
    t0 = _release_start(p)
    assert ok != any(e.kind == "substrate_detach" and e.t >= t0 for e in tr.events)


def test_the_symmetric_opening_holds_only_when_exactly_symmetric() -> None:
    # idea (2): at 0.5 kPa the slide's two opposite pull-offs cancel on a perfect station;
    # 1 nm between the bases and the last fibre carries the square off alone
    p = plan(scene_at(0.5e3, "slide"))
    assert simulate_plan(p, seed=0).outcome.success
    offset = Perturbation(base_offset=((1e-9, 0.0), (0.0, 0.0), (0.0, 0.0)))
    tr = simulate_plan(p, perturb=offset, seed=0)
    assert not tr.outcome.success
    err = tr.outcome.pose_error
    assert err is not None and math.hypot(err[0], err[1]) > 10 * POSITION_TOL
