"""Blended moves (`[task] blend_lift_and_place`, docs/planner.md): the squeeze and the
pull-off as one diagonal move of the bases, in along the grasp line and up; the
rise into the first stroke and the last stroke into the place as curved strokes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from microdex.model import FINGER_COUNT
from microdex.planning.grasp import rolled_contacts
from microdex.planning.moves import (
    ANGLE_STEP,
    STEP,
    Geometry,
    Grip,
    State,
    detach_bending,
    ending_state,
    grasp_samples,
    held,
    state_arrays,
    touching_fingers,
)
from microdex.planning.segments import Segment, path_samples, sample_count
from microdex.planning.timing import plan_times
from microdex.planning.turning_gap import apart_from_fibres, clear_of_object

if TYPE_CHECKING:
    from microdex.planning.planner import _Planner

Array = NDArray[np.float64]


def squeeze_and_pull_off(g: Geometry, state: State, grip: Grip, gap: float, bending: float,
                         pull_off: float, height: float) -> tuple[Segment, State, float]:
    """Close the grasp `grip` from `gap` short of its edges to `bending` e_g along its force
    line while, once the fibres touch, the bases rise: one move whose path turns smoothly.
    From the contact on, with v from 0 to 1, the normal bending is e = e_g (2v - v²) and
    the y bending t = t_d v² (t_d the one that detaches the object, (2), (14)): no rise
    before the contact nor its slope at it, and at the end the bases go up alone, as the
    pull-off does at the full squeeze. Each fibre's tangential over normal force is then
    t/e = (t_d/e_g) v/(2 - v): at most the pull-off's ratio (F_ad/2)/N ≤ μ (2), (5),
    reached at the end, where the two fibres carry the pull-off F_ad (14). The move may
    be entered moving (`lands_moving`: the fibres touch at speed, run_in.py). Returns the
    segment (phase "grasp"), the state at rest on the substrate at its end (to be
    `moves.detached`) and t_d."""
    detach = detach_bending(g, bending, pull_off, height)
    s = path_samples(sample_count(bending + gap + detach, 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = state_arrays(len(s), state)
    touch = gap / (gap + 2 * bending)  # the contact's s: de/ds the same either side
    v = np.clip((s - touch) / (1.0 - touch), 0.0, 1.0)
    normal = np.where(s < touch, -gap + gap * s / touch, bending * (2 * v - v * v))
    normal[-1] = bending
    grasp_samples(g, pose, grip, grip.y_left, grip.y_right, normal, base, contact, force)
    pressed = np.maximum(normal, 0.0)
    lift = detach * v * v
    for i in (grip.left, grip.right):
        base[:, i, 1] += lift
        unit = force[-1, i] / np.hypot(*force[-1, i])  # the normal force's direction
        bend = pressed[:, None] * unit[None]
        bend[:, 1] += lift
        force[:, i] = g.spring_force(bend)
    seg = Segment("grasp", s, pose, base, contact, force, touching_fingers(contact),
                  lands_moving=True)
    end = ending_state(state.pose.copy(), base, contact, force, grip.bent(bending))
    return seg, end, detach


Route = tuple[int, Array, Array]
"""An idle finger (index), the path parameters of a stroke's samples and its bases there."""

RAMPS = tuple(np.linspace(1.0, 0.1, 19))
"""Shares of a blended stroke over which its rise (or its descent) runs, tried gentlest
first."""

CHECKED = 2001
"""Points of the path parameter at which a ramp's corner clearance is tested."""


def ramp(v: Array) -> Array:
    """The rise's share done at v (its share of the ramp): 1 - (1 - v)², C1 with the rest
    of the stroke (flat from v = 1 on), fastest at the start."""
    w = np.clip(v, 0.0, 1.0)
    return np.asarray(1.0 - (1.0 - w) ** 2)


SETTLES = (0.0, 0.1, 0.2, 0.3, 0.5)
"""Shares of the last blended stroke over which its turn eases to a stop (`settled`), 0 the
steady turn to the end, tried in turn until one is clear and no faster than the last kept
(on paper_220 and su8_400 at 180° the time has one minimum over them, at 0.1 and 0.2)."""


def settled(u: Array, share: float) -> Array:
    """The turn's share done at path parameter u when it eases to a stop over the last
    `share` of the path: steady (c u) before 1 - share, then 1 - k (1 - u)², C1 at the join
    (c = 2 k share, k = 1 / (share (2 - share))), its slope 0 at u = 1, so the path's
    last direction is the descent's alone; u itself for share 0."""
    if share <= 0.0:
        return u
    k = 1.0 / (share * (2.0 - share))
    return np.asarray(np.where(u <= 1.0 - share, 2.0 * k * share * u, 1.0 - k * (1.0 - u) ** 2))


def lowest_corner(g: Geometry, height: Array, theta: Array) -> Array:
    """The height of the object's lowest corner with its centre at `height` and its angle
    `theta`, (11)."""
    v = g.vertices
    return np.asarray(height + (np.sin(theta)[:, None] * v[None, :, 0]
                                + np.cos(theta)[:, None] * v[None, :, 1]).min(axis=1))


def rising_stroke(g: Geometry, stroke: State, dtheta: float, low: float, bending_from: float,
                  clearance: float, rising: bool, idle: Route | None = None,
                  settle: float = 0.0) -> list[Segment] | None:
    """The stroke from `stroke` by `dtheta` with the centre rising from `low` to the
    stroke's height and the grip's bending from `bending_from` to the stroke's (`rising`),
    or, the other way, lowering to `low` at its end, the bending kept: one curved path, the
    object turning at a steady rate while its height changes over the first (last) share
    `r` of the stroke by `ramp`, the gentlest of `RAMPS` that keeps every corner at least
    `clearance` above the substrate (tested at `CHECKED` points, the object's angle and
    height there), both fibres rolling, (6), (10), (11). The stroke's own end (start) is
    bit for bit the plain stroke's (`moves.turn`). None if no ramp keeps the corners clear.
    `idle`, when given, is an idle finger's route during the stroke (overlap.py), kept at
    the same path parameter, i.e. at the same angle of the object. Lowering, the turn may
    ease to a stop over the last `settle` of the path (`settled`): the path then ends going
    straight down, the idle finger still, in the direction of the vertical place after it,
    so the stroke runs into the place without a stop (timing.py: no corner).

    Rising, the path's first step is a piece of its own, phase "lift" (the object leaving
    the substrate; the rest is "rotate"), run through without a stop: the pieces join on
    the same curve."""
    grip = stroke.grip
    assert grip is not None
    top, theta0 = float(stroke.pose[1]), float(stroke.pose[2])
    drop = top - low
    u = np.linspace(0.0, 1.0, CHECKED)
    turned = u if rising else settled(u, settle)
    below = lowest_corner(g, np.zeros(CHECKED), theta0 + turned * dtheta)  # under the centre
    for r in RAMPS:
        height = top - drop * (1.0 - ramp((u if rising else 1.0 - u) / r))
        if (height + below - g.level >= clearance - 1e-15).all():
            break
    else:
        return None
    arc = (g.width / 2 + g.radius) * abs(dtheta) * (1.0 if rising else 2 / (2 - settle))
    move = arc + (drop + abs(bending_from - grip.bending)) * 2 / r  # its fastest, per unit
    s = path_samples(max(sample_count(move, dtheta, STEP, ANGLE_STEP),
                         0 if idle is None else len(idle[1])))
    if not rising:
        return [_stroke_piece(g, "rotate", stroke, dtheta, drop, r, None, s, idle, settle)]
    first = min(STEP / move, 0.5)  # one base step
    ends = (path_samples(3) * first, first + (1.0 - first) * s)
    return [_stroke_piece(g, phase, stroke, dtheta, drop, r, bending_from, at, idle)
            for phase, at in zip(("lift", "rotate"), ends, strict=True)]


def _stroke_piece(g: Geometry, phase: str, stroke: State, dtheta: float, drop: float,
                  r: float, bending_from: float | None, u: Array, idle: Route | None,
                  settle: float = 0.0) -> Segment:
    """The samples at path parameters u of `rising_stroke`'s path (rising when
    `bending_from` is given, else lowering, the turn eased over `settle`), the idle finger
    on its route at the object's angle, stored with the piece's own path parameter."""
    grip = stroke.grip
    assert grip is not None
    rising = bending_from is not None
    left = 1.0 - ramp((u if rising else 1.0 - u) / r)  # the share of the rise still to come
    pose = stroke.pose[None].repeat(len(u), axis=0)
    turned = settled(u, settle)
    pose[:, 2] += turned * dtheta
    pose[:, 1] -= drop * left
    bending = np.full_like(u, grip.bending) if bending_from is None else \
        grip.bending + (bending_from - grip.bending) * left
    yl, yr = rolled_contacts(grip.y_left, grip.y_right, g.radius, turned * dtheta)
    base, contact, force = state_arrays(len(u), stroke)
    grasp_samples(g, pose, grip, yl, yr, bending, base, contact, force)
    if idle is not None:  # along the route's samples, linearly between them
        f, at, route = idle
        base[:, f, 0] = np.interp(turned, at, route[:, 0])
        base[:, f, 1] = np.interp(turned, at, route[:, 1])
    s = (u - u[0]) / (u[-1] - u[0])
    return Segment(phase, s, pose, base, contact, force, touching_fingers(contact))


def blended_strokes(p: _Planner, segments: list[Segment]) -> list[Segment]:
    """The plan's segments with the rise after the pull-off (and the relax) run into the
    first stroke, and the last stroke run into the place down to a third of the clearance
    above the substrate (`rising_stroke`), where the blended stroke is clear (supports,
    fibres, corners), faster (`_faster`) and, if the idle finger moves during it
    (overlap.py), its tip stays clear of the object at its moving pose and of the other
    fibres (`_clear_of_idle`); the place ends with a short vertical move, the object touching down
    level."""
    out = list(segments)
    gap = p.layout.clearance / 3
    first = next((i for i, sg in enumerate(out) if sg.phase == "rotate"), None)
    if first is None:
        return out
    grasp = max((i for i in range(first) if out[i].phase == "grasp"), default=None)
    known = _stroke_of(p, out[first])
    if (known is not None and grasp is not None and first > grasp + 1
            and all(sg.phase == "lift" for sg in out[grasp + 1:first])):
        low = out[grasp + 1].pose[0]
        start = float(lowest_corner(p.g, low[1:2], low[2:3])[0]) - p.g.level
        made = rising_stroke(p.g, known[0], known[1], float(low[1]), p.eps_grasp,
                             min(gap, start), True, known[2])
        if (made is not None and p.space.clear(made) and _clear_of_idle(p, made, known[2])
                and _faster(p, made, out[grasp + 1:first + 1])):
            out[grasp + 1:first + 1] = made
    last = max(i for i, sg in enumerate(out) if sg.phase == "rotate")
    known = _stroke_of(p, out[last])
    if known is None or last + 1 >= len(out) or out[last + 1].phase != "place":
        return out
    rest = out[last + 1].pose[-1]
    grip = known[0].grip
    assert grip is not None
    yl, yr = rolled_contacts(grip.y_left, grip.y_right, p.g.radius, 1.0 * known[1])
    best = out[last:last + 2]
    for share in SETTLES:  # the fastest clear lowering, its turn eased over `share`
        made = rising_stroke(p.g, known[0], known[1], float(rest[1]) + gap, 0.0, gap, False,
                             known[2], share)
        if made is None or not p.space.clear(made) or not _clear_of_idle(p, made, known[2]):
            continue
        lowered = made[0]
        end = State(lowered.pose[-1].copy(), lowered.base[-1].copy(),
                    Grip(grip.left, grip.right, float(yl), float(yr), grip.bending))
        place, _ = held(p.g, "place", end, rest.copy(), grip.bending)
        if not _faster(p, [lowered, place], best):
            break
        best = [lowered, place]
    out[last:last + 2] = best
    return out


def _faster(p: _Planner, new: list[Segment], old: list[Segment]) -> bool:
    """Whether the pieces `new` take less time than `old` by the time law (timing.py):
    both run between the same two rest points, so the plan's time changes by the
    difference."""
    limits = p.scene.stages
    return bool(plan_times(new, limits)[0][-1] < plan_times(old, limits)[0][-1])


def _stroke_of(p: _Planner, seg: Segment) -> tuple[State, float, Route | None] | None:
    """The start and angle of a stroke of the gait search (`_Planner.strokes`), found by its
    end poses when overlap.py has resampled it or moved its idle finger, and then the idle
    finger's route; None if `seg` is no such stroke."""
    known = p.strokes.get(seg)
    if known is not None:
        return known[0], known[1], None
    if seg.phase != "rotate" or len(seg.fingers) != 2:
        return None
    for stroke, (state, dtheta) in p.strokes.items():
        if (stroke.pose[0] == seg.pose[0]).all() and (stroke.pose[-1] == seg.pose[-1]).all():
            f = next(i for i in range(FINGER_COUNT) if i + 1 not in seg.fingers)
            return state, dtheta, (f, seg.s, seg.base[:, f].copy())
    return None


def _clear_of_idle(p: _Planner, pieces: list[Segment], idle: Route | None) -> bool:
    """Whether the idle finger's tip, on its route during the pieces, stays clear of the
    object at its moving pose and of the other fibres at every instant, between the samples
    too: the tests overlap.py applies to its folded routes (turning_gap.py)."""
    if idle is None:
        return True
    f = idle[0]
    return all(bool(clear_of_object(p.space, seg, seg.base[None, :, f])[0]
                    and apart_from_fibres(p.space, seg, f, seg.base[None, :, f])[0])
               for seg in pieces)
