"""Plans for what the camera measured: the least squeeze that the paper's checks accept at
the substrate adhesion seen at detachment, and the held state the rest of a plan is
re-planned from (`held_state`, planning.plan_from_held).

The release is the press wherever it plans (the fibres' pull-off is not measured, and the
press holds against one `PRESS_MARGIN` times the scene's, docs/planner.md), else the
scene's own strategy. The grasp force follows from (2)-(3) at the measured adhesion (the
task's "auto"), or is raised step by step from a floor when a check needs more; the
rotation force F_r starts at the task's, at most `PEAK_SHARE` of the grasp force (the
regrasp's force peak must stay below F_grasping, IV.D: about 1.33 F_r on paper_220), and
is lowered step by step for the pull-off disturbance (5). The checks still decide: a plan
that fails them is not used.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from microdex.errors import PlanningError
from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.planning import HeldState, Plan, plan

GRASP_FLOOR = 40e-6  # N: the least grasp force tried
GRASP_STEP = 1.15  # ratio between grasp forces tried above the floor
GRASP_CEILING = 2e-3  # N: beyond any fibre's strength (13a) in the paper's range
PEAK_SHARE = 0.74  # F_r at most this share of the grasp force (1 / 1.35)
ROTATION_STEP = 0.85  # ratio between rotation forces tried
ROTATION_TRIES = 4
ADHESION_STEP = 250.0  # Pa: the measured adhesion is rounded up to it (plans are cached)
PROBE_ADHESION = ADHESION_STEP  # Pa: the probe's (a tumble's corner cone (5) needs some)
FRICTION_STEP = 0.05  # the measured μ is rounded down to it (plans are cached)


def measured_friction(mu: float, worst: float) -> float:
    """The μ a re-plan takes from the measured `mu` (already less its noise bound): rounded
    down to `FRICTION_STEP`, at least the scene's worst case `worst`."""
    return max(worst, math.floor(mu / FRICTION_STEP + 1e-9) * FRICTION_STEP)


def pickup_fingers(p: Plan) -> tuple[int, ...]:
    """The fingers (numbered from 1) of the plan's grasp phase."""
    return next(ph.fingers for ph in p.phases if ph.name == "grasp")


def _attempt(scene: Scene, grasp: float | None, rotation: float, release: str,
             pickup: tuple[int, ...] | None) -> Plan | None:
    task = replace(scene.task, grasp_force=grasp, rotation_force=rotation,
                   release_strategy=release)
    try:
        p = plan(replace(scene, task=task))
    except PlanningError:
        return None
    return p if pickup is None or pickup_fingers(p) == pickup else None


def _search(scene: Scene, release: str, least: float, most: float,
            pickup: tuple[int, ...] | None) -> Plan | None:
    grasps: list[float | None] = [None]
    g = max(GRASP_FLOOR, least)
    while g <= min(most, GRASP_CEILING):
        grasps.append(g)
        g *= GRASP_STEP
    for grasp in grasps:
        top = scene.task.rotation_force if grasp is None else \
            min(scene.task.rotation_force, PEAK_SHARE * grasp)
        for k in range(ROTATION_TRIES):
            p = _attempt(scene, grasp, top * ROTATION_STEP**k, release, pickup)
            force = None if p is None else p.gait.grasp_force
            if p is not None and force is not None and least <= force <= most:
                return p
    return None


@lru_cache(maxsize=256)
def _cached(scene: Scene, adhesion: float, least: float, most: float,
            pickup: tuple[int, ...] | None) -> Plan:
    sc = replace(scene, substrate=replace(scene.substrate, adhesion=adhesion))
    for release in ("press", scene.task.release_strategy):
        p = _search(sc, release, least, most, pickup)
        if p is not None:
            return p
    raise PlanningError("closed-loop re-plan", "", f"no plan passes the checks at a substrate "
                        f"adhesion of {adhesion / 1e3:.3g} kPa with a grasp force in "
                        f"[{least * 1e6:.4g}, {most * 1e6:.4g}] µN")


def plan_for_adhesion(scene: Scene, adhesion: float, least_grasp: float = 0.0,
                      most_grasp: float = np.inf, pickup: tuple[int, ...] | None = None
                      ) -> Plan:
    """The plan of `scene` at substrate adhesion `adhesion` (Pa, rounded up to
    `ADHESION_STEP`) with the least grasp force in [least_grasp, most_grasp] (N) that passes
    every check, picking up with the fingers `pickup` (from 1) if given; PlanningError if
    none does."""
    rounded = math.ceil(max(adhesion, 0.0) / ADHESION_STEP) * ADHESION_STEP
    return _cached(scene, rounded, least_grasp, most_grasp, pickup)


def holding_fingers(p: Plan, j: int) -> tuple[int, ...]:
    """The fingers (from 0) that the plan `p` has on the object at sample j (their contact
    points are not NaN)."""
    return tuple(i for i in range(FINGER_COUNT)
                 if np.isfinite(p.samples.contact_point[j, i]).all())


def held_state(p: Plan, j: int, pose: Pose, tips: NDArray[np.float64],
               bases: NDArray[np.float64]) -> HeldState | None:
    """The held state at sample j of `p` as measured: the pair holding there by the plan
    (its left finger the one on the object's -x edge), the measured pose and tips, the
    bases `bases` in the plan's frame (commanded plus tare); None unless two fingers hold."""
    touching = holding_fingers(p, j)
    if len(touching) != 2:
        return None
    planned = Pose(*p.samples.object_pose[j]).to_object(p.samples.contact_point[j])
    left, right = sorted(touching, key=lambda i: float(planned[i, 0]))
    return HeldState.from_tips(pose, left + 1, right + 1, tips, bases)
