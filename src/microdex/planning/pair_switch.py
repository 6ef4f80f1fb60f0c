"""Can the gripped pair be switched against the substrate? Statics and supports of the route
of `switch_statics`, searched over the pick-up pairs and both corner-down turns; the first
rule that fails for every choice refuses the release, with its numbers.

A released square needs its gripped edges vertical, so a release after an odd multiple of
90° needs the grip moved to the other pair of edges (docs/planner.md, "Release orientation").
On the way, the finger that leaves the lower gripped edge must reach the bottom edge on the
other side of the corner: the corner sits on the substrate, so it must pass over the top,
around the two fingers pressing there, and its support must stay clear of theirs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from microdex.errors import PlanningError
from microdex.mechanics.contact import corner_pull_off as mech_corner_pull_off
from microdex.mechanics.fibre import scene_fibre_law
from microdex.mechanics.supports import support_gaps
from microdex.model import FINGER_COUNT, Scene, Task
from microdex.planning import gait
from microdex.planning.checks import Check
from microdex.planning.grasp import rolled_contacts
from microdex.planning.planner import grasp_force
from microdex.planning.switch_statics import (
    CornerState,
    SwitchFrame,
    corner_cone,
    switch_frame,
    switch_states,
)

Array = NDArray[np.float64]

ROUTE_STEP = 10e-6  # m between the points of a route tested for support clearance
DETOUR_STEP = 0.5e-3  # m between the radii of the detours tried over the top
CORNER_NEEDED = slice(1, 5)  # states in which the corner is one of the three supports


def corner_pull_off(scene: Scene) -> float:
    """Pull-off of a corner on the substrate, eq. (14) on the strip h x w_c."""
    return mech_corner_pull_off(scene.substrate.adhesion, scene.body.thickness)


def statics_checks(scene: Scene, task: Task, states: list[CornerState]) -> list[Check]:
    """The switch's checks: the corner's cone with `substrate_friction` and its normal force
    where it is one of three supports, the fingers' cones (5), the force peak (IV.D), (13a),
    (13b), and the new grip against the last old fibre's pull-off (5)."""
    mu, mu_s = scene.contact.friction, scene.substrate.friction
    a_c, a_fo = corner_pull_off(scene), scene.contact.finger_pull_off
    law = scene_fibre_law(scene)
    needed = states[CORNER_NEEDED]
    peak = max(float(np.hypot(*f)) for s in states for f in s.force.values())
    n_peak = max(n for s in states for n in s.normal.values())
    return [
        Check("switch corner friction cone", "(5)",
              max(corner_cone(s, a_c) for s in needed), mu_s),
        Check("switch corner normal force", "(14)", min(s.corner_normal for s in needed),
              -a_c, "N", False),
        Check("switch friction cone", "(5)", max(abs(s.ratio) for s in states), mu),
        Check("switch force peak below F_grasping", "IV.D", n_peak, grasp_force(scene, task),
              "N"),
        Check("switch fibre stress", "(13a)", float(law.root_stress(law.bending(peak))),
              scene.finger.yield_strength, "Pa"),
        Check("switch bending", "(13b)", float(law.bending(peak)),
              float(scene.body.edge_lengths.min()) / 2, "m"),
        Check("switch pull-off disturbance", "(5)", a_fo, 2 * mu * task.rotation_force, "N"),
    ]


@dataclass(frozen=True)
class Crossing:
    """The best route found for the finger that moves from the lower to the bottom edge."""

    mover: int  # finger index 0-2
    others: tuple[int, int]  # fingers on the upper gripped edge and on the top edge
    sign: int  # the corner-down turn, +-45°
    gap: float  # least support separation along the route (m; <= 0: overlap)
    route: str  # which route that was


def _bases(scene: Scene, frame: SwitchFrame, state: CornerState, fingers: dict[str, int]
           ) -> dict[int, Array]:
    """Each contacting finger's base: its tip (contact + R_d n) plus its bending along f."""
    law = scene_fibre_law(scene)
    out = {}
    for role, f in state.force.items():
        p, n, _ = frame.edges[role]
        mag = float(np.hypot(*f))
        bend = float(law.bending(mag)) * f / mag if mag > 0 else np.zeros(2)
        out[fingers[role]] = p + scene.finger.radius * n + bend
    return out


def _routes(scene: Scene, frame: SwitchFrame, start: Array, goal: Array
            ) -> list[tuple[str, Array]]:
    """Routes over the top from `start` to `goal`: around the object, then detours of
    growing radius (within the stages' travel), each kept above the substrate."""
    floor = scene.substrate.level + scene.finger.radius + scene.station.clearance
    centre = frame.centre
    radii = [scene.body.circumradius + scene.finger.radius + scene.station.clearance]
    far = scene.stages.travel / 2 - float(np.abs(centre).max())
    radii += list(np.arange(2 * DETOUR_STEP, far, DETOUR_STEP))
    out = []
    for rho in radii:
        a0 = math.atan2(*(start - centre)[::-1]) % (2 * math.pi)
        a1 = math.atan2(*(goal - centre)[::-1]) % (2 * math.pi)
        # over the top: the way round that passes pi/2 (the other one digs under the corner)
        if a0 > a1:
            a0 -= 2 * math.pi
        if not a0 <= math.pi / 2 <= a1:
            a0 += 2 * math.pi
        angles = np.linspace(a0, a1, max(int(rho * abs(a1 - a0) / ROUTE_STEP), 2))
        arc = centre[None] + rho * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        arc[:, 1] = np.maximum(arc[:, 1], floor)
        pts = np.vstack([_line(start, arc[0]), arc, _line(arc[-1], goal)])
        out.append((f"over the top at {rho * 1e3:.3g} mm from the centre", pts))
    return out


def _line(a: Array, b: Array) -> Array:
    n = max(int(np.hypot(*(b - a)) / ROUTE_STEP), 2)
    return a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]


def _crossing(scene: Scene, frame: SwitchFrame, states: list[CornerState],
              fingers: dict[str, int], sign: int) -> Crossing:
    """The least support gap of the switch's static states and of the best route of the
    moving finger (the one on the lower edge) to the bottom edge."""
    layout = scene.station
    mover = fingers["low"]
    gap_r = scene.station.clearance
    statics = []
    for k in (1, 4):  # four fingers' worth of contacts: low, up, top / up, top, bottom
        at = _bases(scene, frame, states[k], fingers)
        bases = np.array([at[i] for i in range(FINGER_COUNT)])[None]
        statics.append(float(support_gaps(layout, bases).min()))
    held = _bases(scene, frame, states[3], fingers)
    p_low, n_low, _ = frame.edges["low"]
    p_bot, n_bot, _ = frame.edges["bottom"]
    rd = scene.finger.radius
    start, goal = p_low + (rd + gap_r) * n_low, p_bot + (rd + gap_r) * n_bot
    best = Crossing(mover, (fingers["up"], fingers["top"]), sign, -math.inf, "none")
    for name, pts in _routes(scene, frame, start, goal):
        base = np.empty((len(pts), FINGER_COUNT, 2))
        for i, point in held.items():
            base[:, i] = point
        base[:, mover] = pts
        gap = min(float(support_gaps(layout, base).min()), *statics)
        if gap > best.gap:
            best = Crossing(mover, best.others, sign, gap, name)
        if gap > 0:
            break
    return best


def _edge_names(sign: int) -> tuple[str, str]:
    return ("lower-left", "lower-right") if sign > 0 else ("lower-right", "lower-left")


def refuse_switch(scene: Scene, task: Task) -> None:
    """Refuse a release at an odd multiple of 90° when no tumble (tumble.py) is clear: the
    first rule that fails the pair switch for every pick-up pair and corner-down turn, with
    its numbers; or, when statics and supports allow a switch, that its trajectories are
    not planned yet."""
    deg = f"{math.degrees(task.rotation):.6g}°"
    head = (f"release asked at {deg}: no tumble over a corner is clear for any pick-up pair, "
            "and the gripped pair cannot be switched against the substrate")
    if scene.body.shape != "square":
        w, h = (float(x) * 1e6 for x in scene.body.edge_lengths[:2])
        held = math.degrees(task.rotation) - math.copysign(90.0, task.rotation)
        raise PlanningError("support clearance", "", f"{head}: no finger gait keeps the three "
                            f"supports apart for the held turns by {held:.6g}° and the tumble "
                            f"by {math.copysign(90.0, task.rotation):+.0f}° after them, in one "
                            f"grasp or placed in between ({scene.body.shape} {w:.4g} µm × "
                            f"{h:.4g} µm, gripped on its {h:.4g} µm edges {w:.4g} µm apart); "
                            "the switch is planned for squares only; set task.release = false")
    half = float(scene.body.edge_lengths[0]) / 2
    first = 1 if task.rotation > 0 else -1
    failed: list[tuple[str, Check]] = []
    crossings: list[Crossing] = []
    for sign in (first, -first):
        y_left, y_right = rolled_contacts(0.0, 0.0, scene.finger.radius, sign * math.pi / 4)
        low, up = (float(y_left), float(y_right)) if sign > 0 else (float(y_right),
                                                                      float(y_left))
        frame = switch_frame(half, scene.substrate.level, scene.object_x, sign,
                             {"low": low, "up": up})
        states = switch_states(frame, task.rotation_force, task.rotation_force,
                               scene.contact.finger_pull_off)
        bad = [c for c in statics_checks(scene, task, states) if not c.ok]
        if bad:
            failed.append((f"{sign * 45:+d}°", bad[0]))
            continue
        for left, right in gait.pickup_orders(scene.station, sign * math.pi / 4):
            lo, hi = (left, right) if sign > 0 else (right, left)
            fingers = {"low": lo, "up": hi, "top": gait.third_finger(left, right), "bottom": lo}
            crossings.append(_crossing(scene, frame, states, fingers, sign))
    if not crossings:
        turn, c = failed[0]
        raise PlanningError(c.rule, c.equation, f"{head}: at the corner-down turn {turn} "
                            f"{c.message()} (substrate_friction "
                            f"{scene.substrate.friction:.4g})")
    best = max(crossings, key=lambda c: c.gap)
    if best.gap <= 0:
        src, dst = _edge_names(best.sign)
        raise PlanningError(
            "support clearance", "", f"{head}: finger {best.mover + 1} must go from the "
            f"{src} to the {dst} edge over the top past fingers {best.others[0] + 1} and "
            f"{best.others[1] + 1} pressing the corner down; the supports overlap by at least "
            f"{-best.gap * 1e6:.4g} µm on every route tried (best: {best.route}, turn "
            f"{best.sign * 45:+d}°, every pick-up pair); set task.release = false")
    raise PlanningError("release", "", f"{head}: statics and supports allow it (finger "
                        f"{best.mover + 1} {best.route}, {best.gap * 1e6:.4g} µm clear) but "
                        "its trajectories are not planned yet; set task.release = false")

