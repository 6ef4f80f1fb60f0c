"""The hand-over's load and unload in one move (`[task] simultaneous_hand_over`, (iii) of
docs/planner.md): the free finger lands while the finger it replaces is pulled back, the
bases in straight lines from the state before the landing to the state after the leaving."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from microdex.planning.clearance import Clearance
from microdex.planning.moves import State, arrival, hand_over_modes, linear_bases

Array = NDArray[np.float64]

TOUCH_TOL = 1e-12
"""How closely (m) the fibre must touch at the contact the plan lands it on."""

ROUNDS = 8
"""Most secant rounds to find the waiting point from where it does."""


def simultaneous_bases(sp: Clearance, state: State, refs: dict[int, tuple[int, float]],
                       free: int, replaced: int, partner: int, on_left: bool, goal: Array,
                       bending: float) -> tuple[State, tuple[Array, Array], Array] | None:
    """The state at the free finger's waiting point, the one move's path parameters and
    bases from there, and that waiting point; None if the bases are not clear
    (`Clearance.bases_clear`) or no waiting point lands the fibre where planned.

    The free finger's base goes to its base at `bending` on the new grasp line (10), (12)
    at its contact refs[free], the partner to its base on that line, the replaced finger
    back along its own grasp line to one clearance off its edge. While the replaced finger
    and its partner alone hold the object it moves, so from the planned waiting point `goal`
    (one clearance short of the contact) the fibre would touch off its contact: the waiting
    point is moved along the edge (secant rounds) until it touches there, so the move ends
    with the object at its pose, held by the new pair at F_r, and the turns that follow are
    those of the sequential hand-over.
    """
    pose, g = state.pose, sp.g
    y_new, partner_y = refs[free][1], refs[partner][1]
    ends = {free: sp.edge_base(pose, on_left, y_new, partner_y, bending),
            replaced: sp.edge_base(pose, on_left, refs[replaced][1], partner_y, -g.gap),
            partner: sp.edge_base(pose, not on_left, partner_y, y_new, bending)}
    along = np.array([-math.sin(pose[2]), math.cos(pose[2])])  # the edge's +y, (11)

    def attempt(shift: float) -> tuple[State, tuple[Array, Array], Array]:
        start = goal + shift * along
        st = arrival(g, state, {free: start})
        return st, linear_bases(st, ends), start

    def miss(st: State, bases: tuple[Array, Array]) -> float:
        """Where the fibre touches less where it is planned to."""
        touched, _ = hand_over_modes(g, st, refs, bases, free, replaced)
        return touched[free][1] - y_new

    found = attempt(0.0)
    if not sp.bases_clear(found[1][1]):  # the cheap test first: the supports
        return None
    d0, h0 = 0.0, miss(*found[:2])
    d1 = -h0
    for _ in range(ROUNDS):
        found = attempt(d1)
        h1 = miss(*found[:2])
        if abs(h1) <= TOUCH_TOL:
            break
        if h1 == h0:  # the landing does not depend on the waiting point: none lands there
            return None
        d0, d1, h0 = d1, d1 - h1 * (d1 - d0) / (h1 - h0), h1
    else:
        return None
    if not sp.bases_clear(found[1][1]):
        return None
    return found
