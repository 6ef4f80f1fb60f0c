"""The squeeze that begins moving (`[task] blend_lift_and_place`, docs/planner.md): the
grasping pair staged further out along their edges' outward normals, then run in together,
one straight leg of both bases along the grasp line that joins the squeeze without a stop
(the fibres touch at speed, as the hand-over's landing fibre does)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microdex.model import StageLimits
from microdex.planning.clearance import Clearance
from microdex.planning.moves import State, free_move
from microdex.planning.routing import approach
from microdex.planning.segments import Segment
from microdex.planning.timing import plan_times

Array = NDArray[np.float64]

LEAST_RUN = 1e-6
"""Shortest run-in (m) worth staging: below it the pair approaches as without it."""

RUN_SHARES = (1.0, 0.5, 0.25, 0.1)
"""Run-ins tried, as shares of the shorter straight-out distance (`run_in_approach`)."""

Entry = tuple[list[Segment], State]
"""The approach's pieces and the state at their end."""


def run_in_approach(c: Clearance, state: State, pre: dict[int, tuple[Array, Array]],
                    share: float = 1.0) -> Entry | None:
    """Bring the grasping pair to its pre-grasp bases `pre` (finger -> (base, outward
    normal)) arriving together and moving: each finger routed alone (routing.approach) to
    a staging point `run` out along its normal, then both in by `run` in one straight leg,
    the same distance each, so that its direction in the six base axes is the squeeze's
    (both bases along the grasp line at one rate) and its end no corner (timing.py). `run`
    is `share` of the shorter of the two straight-out distances (`Clearance.straight_out`,
    the arriving route's own out leg). None if the run-in is shorter than `LEAST_RUN` or a
    leg is not clear (the object, the supports, the substrate)."""
    run = share * min(float(np.hypot(*(c.straight_out(b, n) - b))) for b, n in pre.values())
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


def kept_entry(plain: Entry | None, run_ins: list[Entry], grasp: list[Segment],
               limits: StageLimits) -> Entry | None:
    """Of the approaches ending at the pre-grasp bases, from where the pieces `grasp` go on
    (the same after each), the longest of the run-ins `run_ins` (longest first) after which
    `grasp` ends no later than after the plain approach `plain` by the time law
    (timing.py), else `plain`; without a plain approach the soonest run-in. The longest,
    not the soonest: on the digital twin of paper_220 the longest run-in ended 599 of 600
    stations at the target, the soonest (half as long, the execution 0.21 s shorter) 594."""
    def took(entry: Entry) -> float:
        return float(plan_times([*entry[0], *grasp], limits)[0][-1])

    if plain is None:
        return min(run_ins, key=took, default=None)
    limit = took(plain)
    return next((e for e in run_ins if took(e) <= limit), plain)
