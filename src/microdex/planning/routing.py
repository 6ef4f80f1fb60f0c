"""Free-finger routing: bring idle fingers to the edges and back to their parks by routes
that miss the object and keep every clearance (clearance.py)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from microdex.planning.clearance import Clearance
from microdex.planning.moves import State, free_path
from microdex.planning.segments import Segment

Array = NDArray[np.float64]


def approach(c: Clearance, phase: str, state: State, targets: dict[int, tuple[Array, Array]]
             ) -> tuple[list[Segment], State] | None:
    """Bring idle fingers one by one to (base, outward normal) targets by clear routes."""
    segs: list[Segment] = []
    for i, (b, n) in targets.items():
        r = route(c, phase, state, i, b, n, arriving=True)
        if r is None:
            return None
        segs += r[0]
        state = r[1]
    return segs, state


def retreat(c: Clearance, phase: str, state: State, fingers: dict[int, Array]
            ) -> tuple[list[Segment], State] | None:
    """Move fingers off their edges along the outward normals, then by clear routes to
    their parks."""
    segs: list[Segment] = []
    for i, n in fingers.items():
        s0, state = free_path(c.g, phase, state, i, (state.base[i] + c.g.gap * n)[None])
        r = route(c, phase, state, i, c.park(i, state.pose), n, arriving=False)
        if r is None:
            return None
        segs += [s0, *r[0]]
        state = r[1]
    return segs, state


def route(c: Clearance, phase: str, state: State, finger: int, goal: Array, normal: Array,
          arriving: bool) -> tuple[list[Segment], State] | None:
    """The first clear route of an idle finger: straight, out along the edge normal,
    or around the object either way."""
    start = state.base[finger]
    edge_point = goal if arriving else start
    out = c.straight_out(edge_point, normal)

    def candidates() -> Iterator[list[Array]]:
        yield [goal[None]]
        yield [out[None], goal[None]]
        for direction in (1.0, -1.0):
            arc = c.orbit(state.pose, start, goal, direction)
            yield [arc[:1], arc[1:], goal[None]]

    for legs in candidates():
        segs, end = [], state
        for leg in legs:  # each leg checked as it is built: a route fails at its first bad leg
            seg, end = free_path(c.g, phase, end, finger, leg)
            if not (c.misses_object(seg) and c.clear([seg])):
                break
            segs.append(seg)
        else:
            return segs, end
    return None
