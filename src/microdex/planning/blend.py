"""Blended pick-up (`[task] blend_lift_and_place`, docs/planner.md): the squeeze and the
pull-off as one straight diagonal move of the bases, in along the grasp line and up."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from microdex.planning.moves import (
    ANGLE_STEP,
    STEP,
    Geometry,
    Grip,
    State,
    _ending,
    _fill,
    _touching,
    detach_bending,
    grasp_samples,
)
from microdex.planning.segments import Segment, path_samples, sample_count

Array = NDArray[np.float64]


def pull_off_rise(g: Geometry, bending: float, pull_off: float, height: float) -> float:
    """The bases' rise per unit of normal bending in the diagonal squeeze: the y bending
    that detaches the object (2), (14) over the grasp bending `bending` (1)."""
    return detach_bending(g, bending, pull_off, height) / bending


def squeeze_and_pull_off(g: Geometry, state: State, grip: Grip, gap: float, bending: float,
                         pull_off: float, height: float) -> tuple[Segment, State, float]:
    """Close the grasp `grip` from `gap` short of its edges to `bending` along its force
    line while the bases rise by `pull_off_rise` times the normal bending, in one straight
    move; the state's bases start that rise times `gap` below the grasp height, so each
    fibre touches at its contact. Each touching fibre's bending vector, and so its force,
    keeps the direction it has when the object detaches: |T|/N is the pull-off's ratio
    (F_ad/2)/N ≤ μ (2) at every sample, and the two fibres carry the pull-off F_ad (14) at
    the end. Returns the segment (phase "grasp"), the state at rest on the substrate at its
    end (to be `moves.detached`) and the y bending that detached the object."""
    rise = pull_off_rise(g, bending, pull_off, height)
    travel = bending + gap
    s = path_samples(sample_count(travel * math.hypot(1.0, rise), 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = _fill(len(s), state)
    normal = -gap + s * travel
    grasp_samples(g, pose, grip, grip.y_left, grip.y_right, normal, base, contact, force)
    detach = rise * bending
    lift = rise * normal
    lift[-1] = detach  # the pull-off's bending exactly at the end
    on = normal >= 0
    for i in (grip.left, grip.right):
        base[:, i, 1] += lift
        unit = force[-1, i] / np.hypot(*force[-1, i])  # the normal force's direction
        bend = np.maximum(normal, 0.0)[:, None] * unit[None]
        bend[:, 1] += np.where(on, lift, 0.0)
        force[:, i] = g.spring_force(bend)
    seg = Segment("grasp", s, pose, base, contact, force, _touching(contact))
    end = _ending(state.pose.copy(), base, contact, force, grip.bent(bending))
    return seg, end, detach
