"""The squeeze that begins moving (`[task] blend_lift_and_place`, docs/planner.md): the
grasping pair staged further out along their edges' outward normals, then run in together,
one straight leg of both bases along the grasp line that joins the squeeze without a stop
(the fibres touch at speed, as the hand-over's landing fibre does)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microdex.planning.clearance import Clearance
from microdex.planning.moves import State, free_move
from microdex.planning.routing import approach
from microdex.planning.segments import Segment

Array = NDArray[np.float64]

LEAST_RUN = 1e-6
"""Shortest run-in (m) worth staging: below it the pair approaches as without it."""


def run_in_approach(c: Clearance, state: State, pre: dict[int, tuple[Array, Array]]
                    ) -> tuple[list[Segment], State] | None:
    """Bring the grasping pair to its pre-grasp bases `pre` (finger -> (base, outward
    normal)) arriving together and moving: each finger routed alone (routing.approach) to
    a staging point `run` out along its normal, then both in by `run` in one straight leg,
    the same distance each, so that its direction in the six base axes is the squeeze's
    (both bases along the grasp line at one rate) and its end no corner (timing.py). `run`
    is the shorter of the two straight-out distances (`Clearance.straight_out`, the
    arriving route's own out leg). None if the run-in is shorter than `LEAST_RUN` or a leg
    is not clear (the object, the supports, the substrate)."""
    run = min(float(np.hypot(*(c.straight_out(b, n) - b))) for b, n in pre.values())
    if run < LEAST_RUN:
        return None
    staged = approach(c, "approach", state, {i: (b + run * n, n) for i, (b, n) in pre.items()})
    if staged is None:
        return None
    segs, at = staged
    leg, end = free_move(c.g, "approach", at, {i: b for i, (b, _) in pre.items()})
    if not (c.misses_object(leg) and c.clear([leg])):
        return None
    return [*segs, leg], end
