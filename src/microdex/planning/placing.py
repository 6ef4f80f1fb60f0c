"""The tail of a plan after the last turn: translate, place and release (slide and open,
or the "press" release of release.py), or a polygon's release by pressing its bases down;
then retract to the parks."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from microdex.errors import PlanningError
from microdex.model import FINGER_COUNT
from microdex.planning import gait, release
from microdex.planning.moves import ANGLE_STEP, STEP, State, free_move, held
from microdex.planning.routing import approach, retreat
from microdex.planning.segments import Segment, path_samples, sample_count

if TYPE_CHECKING:
    from microdex.planning.planner import _Planner

Array = NDArray[np.float64]
TOL = 1e-9
PRESS = 0.5e-6  # m: a placed polygon's bases go this far down before they open


def finish(p: _Planner, state: State) -> list[Segment] | None:
    """Translate, place, release by sliding along the edges, open, retract; with the
    "press" release (release.py) the free finger presses the top edge while the side
    fibres open and lifts off last."""
    segs: list[Segment] = []
    dx, dy = p.task.translation
    grip = state.grip
    assert grip is not None
    if abs(dx) > TOL or abs(dy) > TOL:
        s, state = held(p.g, "translate", state, state.pose + np.array([dx, dy, 0.0]),
                        grip.bending, carry_idle=True)
        segs.append(s)
    if not p.task.release:
        return segs
    if p.scene.body.shape == "polygon":
        released = _release_polygon(p, state)
        return None if released is None else segs + released
    rest = state.pose.copy()
    rest[1] = p.g.level + p.g.half_height
    s, state = held(p.g, "place", state, rest, grip.bending)
    segs.append(s)
    s, state = held(p.g, "release", state, rest, p.eps_release)
    segs.append(s)
    slid = _slide(p, state)
    segs.append(slid)
    state = State(state.pose, slid.base[-1].copy(), state.grip,
                  (slid.base[-1].copy(), slid.contact[-1].copy(), slid.force[-1].copy()))
    strategy = release.release_strategy(p.scene)
    press = release.press_force(p.scene)
    p.release_checks = release.release_checks(p.scene, strategy, press)
    top, up = gait.third_finger(grip.left, grip.right), np.array([0.0, 1.0])
    tip = state.pose[:2] + np.array([0.0, p.g.half_height + p.g.radius])
    if strategy == "press":
        r = approach(p.space, "release", state, {top: (tip + p.g.gap * up, up)})
        if r is None:
            return None
        segs += r[0]
        s, state = release.press_move(p.g, "release", r[1], top, tip, press, True)
        segs.append(s)
    assert state.hold is not None
    on_top = (state.hold[1][top].copy(), state.hold[2][top].copy())
    opened = _open(p, state)
    up_sides = opened.base[-1].copy()
    up_sides[[grip.left, grip.right], 1] = state.pose[1]
    state = State(state.pose, opened.base[-1].copy(), None)
    lifted, state = free_move(p.g, "retract", state, {grip.left: up_sides[grip.left],
                                                     grip.right: up_sides[grip.right]})
    away = {grip.left: p.space.outward(state.pose, True),
            grip.right: p.space.outward(state.pose, False)}
    if strategy == "press":
        opened, lifted = (release.pressing(sg, top, *on_top) for sg in (opened, lifted))
        s, state = release.press_move(p.g, "retract", state, top, tip, press, False)
        segs += [opened, lifted, s]
        away[top] = up
    else:
        segs += [opened, lifted]
    back = retreat(p.space, "retract", state, away)
    return None if back is None else segs + back[0]

def _release_polygon(p: _Planner, state: State) -> list[Segment] | None:
    """Place a polygon on its lowest edge, drop the squeeze to `release_force`, press the
    bases `PRESS` down (the fibres stick, (2): k PRESS < mu N, so the object is pushed
    onto the substrate), open straight out along the gripped edges' normals (they need
    not be vertical, so the fibres do not slide down them), retreat to the parks."""
    grip = state.grip
    assert grip is not None
    g = p.g
    rest = state.pose.copy()
    c, sn = math.cos(rest[2]), math.sin(rest[2])
    rest[1] = g.level - float((sn * g.vertices[:, 0] + c * g.vertices[:, 1]).min())
    segs: list[Segment] = []
    s, state = held(g, "place", state, rest, grip.bending)
    segs.append(s)
    s, state = held(g, "release", state, rest, p.eps_release)
    segs.append(s)
    normals = {grip.left: p.space.outward(rest, True), grip.right: p.space.outward(rest, False)}
    hold = state.hold
    assert hold is not None
    n_rel = float(g.law.force(p.eps_release))
    t_max = p.scene.contact.friction * n_rel
    if not g.k * PRESS < t_max:
        raise PlanningError("release press", "(2)", f"pressing {PRESS * 1e6:.3g} µm needs "
                            f"{g.k * PRESS * 1e6:.4g} µN of friction, above μN = "
                            f"{t_max * 1e6:.4g} µN at the release force")
    out = p.eps_release + g.gap
    n_press = len(path_samples(sample_count(PRESS, 0.0, STEP, ANGLE_STEP)))
    n_open = len(path_samples(sample_count(out, 0.0, STEP, ANGLE_STEP)))
    for pressing, n in ((True, n_press), (False, n_open)):
        sp = path_samples(n)
        pose, base, contact, force = _at_rest(state, n)
        down = sp * PRESS if pressing else np.full(n, PRESS)
        away = np.zeros(n) if pressing else sp * out
        normal = g.law.force(np.maximum(p.eps_release - away, 0.0))
        tangential = np.minimum(g.k * down, p.scene.contact.friction * normal)
        on = normal > 0
        for i, nw in normals.items():
            base[:, i] = hold[0][i][None] + away[:, None] * nw[None]
            base[:, i, 1] -= down
            contact[:, i] = np.where(on[:, None], hold[1][i][None], np.nan)
            force[:, i] = (normal / n_rel)[:, None] * hold[2][i][None]
            force[:, i, 1] -= np.where(on, tangential, 0.0)
        seg = Segment("release", sp, pose, base, contact, force,
                      (grip.left + 1, grip.right + 1))
        segs.append(seg)
        state = State(state.pose, seg.base[-1].copy(), state.grip)
    back = retreat(p.space, "retract", State(state.pose, state.base, None), normals)
    return None if back is None else segs + back[0]

def _slide(p: _Planner, state: State) -> Segment:
    """Slide both fibres down their edges: stick until |T| = mu N, then slip, (2)."""
    grip = state.grip
    assert grip is not None
    g, mu = p.g, p.scene.contact.friction
    n_force = float(g.law.force(grip.bending))
    t_slip = mu * n_force
    # each fibre slides from its own contact (rolling has moved the contacts along
    # the edges) to just above the substrate
    y_edge = state.pose[1] + math.cos(state.pose[2]) * np.array([grip.y_left, grip.y_right])
    travel = y_edge - p.slide_end + t_slip / g.k
    s = path_samples(sample_count(float(travel.max()), 0.0, STEP, ANGLE_STEP))
    pose, base, contact, force = _at_rest(state, len(s))
    for i, on_left in ((grip.left, True), (grip.right, False)):
        nx = p.space.outward(state.pose, on_left)[0]
        down = s * travel[0 if on_left else 1]
        t = np.minimum(g.k * down, t_slip)  # downward force on the object
        base[:, i, 1] -= down
        contact[:, i, 0] = state.pose[0] + nx * g.width / 2
        contact[:, i, 1] = y_edge[0 if on_left else 1] - down + t / g.k
        force[:, i, 0] = -nx * n_force
        force[:, i, 1] = -t
    return Segment("release", s, pose, base, contact, force, (grip.left + 1, grip.right + 1))

def _open(p: _Planner, state: State) -> Segment:
    """Move both bases straight out until the fibres leave their edges."""
    grip = state.grip
    assert grip is not None
    g, mu = p.g, p.scene.contact.friction
    out = grip.bending + g.gap
    s = path_samples(sample_count(out, 0.0, STEP, ANGLE_STEP))
    pose, base, contact, force = _at_rest(state, len(s))
    normal = g.law.force(np.maximum(grip.bending - s * out, 0.0))
    on = normal > 0
    for i, on_left in ((grip.left, True), (grip.right, False)):
        nx = p.space.outward(state.pose, on_left)[0]
        base[:, i, 0] += nx * s * out
        contact[:, i, 0] = np.where(on, state.pose[0] + nx * g.width / 2, np.nan)
        # friction stays at its slip limit while the fibre relaxes down the edge
        contact[:, i, 1] = np.where(
            on, p.slide_end - mu * (grip.bending - g.law.bending(normal)), np.nan)
        force[:, i, 0] = -nx * normal
        force[:, i, 1] = -mu * normal
    return Segment("release", s, pose, base, contact, force, (grip.left + 1, grip.right + 1))


def _at_rest(state: State, n: int) -> tuple[Array, Array, Array, Array]:
    """n samples of the state held still: pose, bases, no contacts, no forces."""
    return (state.pose[None].repeat(n, axis=0), state.base[None].repeat(n, axis=0),
            np.full((n, FINGER_COUNT, 2), np.nan), np.zeros((n, FINGER_COUNT, 2)))
