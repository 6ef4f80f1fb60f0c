"""The planner's work budgets: a task refused, before any planning, when it would need more
regrasps or samples than the budgets in force allow (docs/limits.md)."""

from __future__ import annotations

import math

import numpy as np

from microdex.budgets import active
from microdex.mechanics import stiffness
from microdex.model import Scene, Task
from microdex.planning.moves import ANGLE_STEP, STEP
from microdex.planning.segments import sample_count

TOL = 1e-9
SEGMENTS_PER_STEP = 10
"""Segments of one rotation step with its regrasp (turn, approach, land, leave, retreat)."""
SEGMENTS_FIXED = 12
"""Segments of the pick-up, place, release and retract."""
SEARCH_PER_REGRASP = 40
"""Regrasp candidates the gait search may try per regrasp budgeted (it backtracks)."""


def rotation_step_count(task: Task) -> int:
    """How many grasps the rotation is split into: ceil(|rotation| / max_rotation_step)."""
    if abs(task.rotation) < TOL:
        return 0
    return math.ceil(abs(task.rotation) / task.max_rotation_step - 1e-9)


def check_task(scene: Scene, task: Task) -> None:
    """Refuse a task that needs more regrasps or samples than the budgets allow."""
    b = active()
    steps = rotation_step_count(task)
    if steps - 1 > b.regrasps:
        raise b.refuse("regrasps", steps - 1,
                       f"task.rotation {math.degrees(task.rotation):.6g}° in steps of at most "
                       f"{math.degrees(task.max_rotation_step):.6g}° (task.max_rotation_step)")
    force = max(task.grasp_force or 0.0, task.rotation_force, task.release_force)
    bending = force / stiffness(scene.finger)
    reach = 2 * (scene.body.circumradius + scene.station.park_distance
                 + scene.station.clearance)
    slide = scene.contact.friction * bending  # the release slides the fibres until |T| = mu N
    move = max(bending, reach, slide)
    turn = task.rotation / steps if steps else 0.0
    moves = SEGMENTS_FIXED + SEGMENTS_PER_STEP * steps
    total = (sample_count(move, turn, STEP, ANGLE_STEP) * moves
             + sample_count(float(np.hypot(*task.translation)), 0.0, STEP, ANGLE_STEP))
    if total > b.samples:
        raise b.refuse("samples", total,
                       f"a plan of {moves} moves of up to {move * 1e6:.6g} µm (the bending "
                       f"under {force * 1e6:.6g} µN, its slide at friction "
                       f"{scene.contact.friction:.6g}, or the reach around the object) and "
                       f"the translation, sampled every {STEP * 1e6:g} µm")


def search_limit() -> int:
    """Regrasp candidates the gait search may try before it gives up."""
    return SEARCH_PER_REGRASP * (active().regrasps + 1)


def check_plan_size(samples: int, duration: float) -> None:
    """Refuse a built plan longer than the samples or duration budgets."""
    b = active()
    if samples > b.samples:
        raise b.refuse("samples", samples, "the plan")
    if duration > b.duration:
        raise b.refuse("duration", duration, "the plan (s; set by stages.velocity and "
                                             "stages.acceleration)")
