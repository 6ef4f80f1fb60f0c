"""The planner's clearance of a segment (planning/clearance.py), cached per segment object:
a new segment is never judged by the verdict of an old one that has been freed."""

from __future__ import annotations

import gc

import numpy as np
from test_sim_sequences import paper220

from microdex.model import FINGER_COUNT
from microdex.planning.clearance import Clearance
from microdex.planning.segments import Segment

SCENE = paper220()


def _still(c: Clearance, tip_height: float) -> Segment:
    """Two samples of every finger parked, its fibre axis at `tip_height` above the
    substrate level (negative: below it)."""
    pose = SCENE.initial_pose.as_array()
    base = np.array([c.park(i, pose) for i in range(FINGER_COUNT)])
    base[:, 1] = c.g.level + tip_height
    n = 2
    return Segment("approach", np.array([0.0, 1.0]), np.repeat(pose[None], n, 0),
                   np.repeat(base[None], n, 0), np.full((n, FINGER_COUNT, 2), np.nan),
                   np.zeros((n, FINGER_COUNT, 2)), ())


def test_a_fibre_below_the_substrate_is_refused_even_where_a_cleared_segment_was() -> None:
    c = Clearance(SCENE)
    r = c.g.radius
    for _ in range(50):
        above = _still(c, 2 * r)  # the fibre's lowest point r above the substrate
        assert c.clear([above])
        del above
        gc.collect()
        below = _still(c, 0.5 * r)  # the fibre dips r/2 into the substrate
        assert not c.clear([below])
        del below
        gc.collect()


def test_the_verdicts_go_with_their_segments() -> None:
    c = Clearance(SCENE)
    segs = [_still(c, 2 * c.g.radius) for _ in range(5)]
    assert c.clear(segs)
    assert len(c._cleared) == len(c._gaps) == 5
    del segs
    gc.collect()
    assert len(c._cleared) == len(c._gaps) == 0
