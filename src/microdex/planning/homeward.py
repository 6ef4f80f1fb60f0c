"""The last stroke's idle finger stops short of its park (`[task] overlap_free_moves`,
docs/planner.md, "The way home after the last stroke").

After the last stroke no finger lands again, so the finger the last regrasp replaced has
only to stay clear of the object and of the other fibres while the object turns; it need
not be at its park. Its folded route (overlap.py) may end at a waiting point short of the
park: it waits there through the place and the release, and its way on to the park runs
during a retract move of the other fingers (the object released and still), a straight leg
at that move's path parameter. Every piece is checked as overlap.py checks its folded runs
(turning_gap.py: the object at its pose at each instant, between the samples too; the other
fibres; the planner's clearance), the tip kept a third of the clearance above the substrate
as well, and kept only if the stroke is faster and the retract no slower by the time law.
The routes are laid along the stroke by the object's angle, so that on a last stroke whose
turn eases to a stop and runs into the place (blend.py) the finger stops with the turn, and
such a stroke is timed with the place it runs into.
"""

from __future__ import annotations

from dataclasses import replace
from itertools import islice

import numpy as np
from numpy.typing import NDArray

from microdex.model import FINGER_COUNT
from microdex.planning.clearance import Clearance
from microdex.planning.overlap import (
    bezier,
    duration,
    folded_routes,
    folded_strokes,
    with_tip,
)
from microdex.planning.segments import Segment
from microdex.planning.timing import TRACKING_SHARE, durations, rest_points
from microdex.planning.turning_gap import apart_from_fibres, clear_of_object

Array = NDArray[np.float64]

SHORT_OF_PARK = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Waiting points tried: these shares of the way from the leaving point to the park ..."""

ASIDE = (0.0, -0.1, 0.1, -0.2, 0.2, -0.3, 0.3)
"""... and these shares of that distance to either side of it (1.0 and 0.0: the park)."""

TIMED = 24
"""Most clear routes timed (all at once, `timing.durations`), the least bound first
(overlap.py's `_route_bounds`): on paper_220 at 180° and 720° and su8_400 at 180° the
fastest is among the first 24."""


def homeward(space: Clearance, segments: list[Segment]) -> list[Segment]:
    """The segments with the last stroke's idle finger on the fastest clear folded route
    from its leaving point to a waiting point (`SHORT_OF_PARK`, `ASIDE`), waiting there
    until a retract move carries it on to its park; as they were if none is faster."""
    k = max((i for i, sg in enumerate(segments) if sg.phase == "rotate"), default=None)
    if k is None or len(segments[k].fingers) != 2:
        return segments
    stroke = segments[k]
    f = next(i for i in range(FINGER_COUNT) if i + 1 not in stroke.fingers)
    leaving, park = stroke.base[0, f], stroke.base[-1, f]
    tail = segments[k + 1:]
    if (leaving == park).all() or any(f + 1 in sg.fingers or (sg.base[:, f] != park).any()
                                      for sg in tail):
        return segments
    limits = space.scene.stages
    idle = replace(limits, acceleration=limits.acceleration * TRACKING_SHARE)
    j = next((i for i, sg in enumerate(tail) if sg.phase == "retract"), None)
    if j is None:
        return segments
    points = _waiting_points(leaving, park)
    points = points[_clear_waits(space, tail[:j + 1], f, points, park)]
    routes = np.concatenate([folded_routes(space, stroke, leaving, b, True, False)
                             for b in points]) if len(points) else np.empty((0, 4, 2))
    floor = space.g.level + space.g.radius + space.layout.clearance / 3
    routes = routes[bezier(routes, stroke.s)[..., 1].min(axis=1) >= floor]
    found = list(islice(folded_strokes(space, _at_angle(stroke), f, routes, 0.0, idle,
                                       duration(space, [stroke]), lambda s, n: None), TIMED))
    if not found:
        return segments
    if j == 0 or rest_points([stroke, tail[0]])[0]:
        took = durations([stroke, *found], limits)
    else:  # the stroke runs into the place (blend.py): each timed with it, the finger waiting
        took = durations([_run_into(sg, tail[0], f) for sg in (stroke, *found)], limits)
    tail_time = duration(space, tail)
    for i in np.argsort(took[1:], kind="stable"):
        if took[1 + i] >= took[0]:
            break
        waited = _carried(space, tail, j, f, found[i].base[-1, f], park)
        if waited is not None and duration(space, waited) <= tail_time:
            return [*segments[:k], found[i], *waited]
    return segments


def _at_angle(stroke: Segment) -> Segment:
    """The stroke with its path parameter the share of its turn done at each sample, so
    that an idle route along it keeps its tip at the same angle of the object: the stroke's
    own path parameter on a steady turn (to rounding), and on a turn that eases to a stop
    (blend.py's last stroke run into the place) a tip that stops with the turn."""
    theta = stroke.pose[:, 2]
    return replace(stroke, s=(theta - theta[0]) / (theta[-1] - theta[0]))


def _run_into(stroke: Segment, after: Segment, f: int) -> Segment:
    """The stroke and the piece after it as one segment, finger f waiting through `after`
    where the stroke leaves it: timed alone (`timing.durations`), the stretch the plan runs
    through from the stroke's start to the piece's end."""
    wait = with_tip(after, f, np.repeat(stroke.base[-1:, f], len(after.s), axis=0))

    def joined(a: Array, b: Array) -> Array:
        return np.concatenate([a, b[1:]])

    return Segment(stroke.phase, joined(stroke.s, 1.0 + wait.s), joined(stroke.pose, wait.pose),
                   joined(stroke.base, wait.base), joined(stroke.contact, wait.contact),
                   joined(stroke.force, wait.force),
                   tuple(sorted({*stroke.fingers, *wait.fingers})))


def _waiting_points(leaving: Array, park: Array) -> Array:
    """The candidate waiting points (m, 2): `SHORT_OF_PARK` of the way from `leaving` to
    `park`, `ASIDE` of its length to either side."""
    way = park - leaving
    side = np.array([-way[1], way[0]])
    return np.array([leaving + lam * way + kappa * side for lam in SHORT_OF_PARK
                     for kappa in ASIDE if lam < 1.0 or kappa == 0.0])


def _clear_waits(space: Clearance, tail: list[Segment], f: int, points: Array, park: Array
                 ) -> Array:
    """Whether finger f's tip, waiting at each of `points` through the segments `tail`
    but the last and going on to `park` in the last one (straight, at its path parameter),
    stays clear of the object and of the other fibres at every instant (turning_gap.py)."""
    ok = np.ones(len(points), dtype=bool)
    for i, sg in enumerate(tail):
        tips = np.repeat(points[:, None], len(sg.s), axis=1)
        if i == len(tail) - 1:
            tips = tips + sg.s[None, :, None] * (park - points)[:, None]
        ok &= np.asarray(clear_of_object(space, sg, tips), dtype=bool)
        ok &= np.asarray(apart_from_fibres(space, sg, f, tips), dtype=bool)
    return ok


def _carried(space: Clearance, tail: list[Segment], j: int, f: int, b: Array, park: Array
             ) -> list[Segment] | None:
    """The segments after the last stroke with finger f waiting at b and carried on to its
    park in the retract move tail[j] (straight, at its path parameter); None where they do
    not keep the planner's clearance (supports, substrate)."""
    new = [with_tip(sg, f, np.repeat(b[None], len(sg.s), axis=0)) for sg in tail[:j]]
    new.append(with_tip(tail[j], f, b + tail[j].s[:, None] * (park - b)))
    return [*new, *tail[j + 1:]] if space.clear(new) else None
