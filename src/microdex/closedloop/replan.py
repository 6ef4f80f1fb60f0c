"""Plans for what the camera measured: the least squeeze that the paper's checks accept at
the substrate adhesion seen at detachment.

The grasp force follows from (2)-(3) at the measured adhesion (the task's "auto"), or from
the checks' own floor when the adhesion is small; the rotation force F_r is the largest
(≤ the task's) that passes the regrasp checks (the force peak below F_grasping, IV.D, and
the pull-off disturbance (5)). The checks still decide: a plan that fails them is not used.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from microdex.errors import PlanningError
from microdex.model import Scene
from microdex.planning import Plan, plan

GRASP_FLOOR = 40e-6  # N: the least grasp force tried
GRASP_STEP = 1.15  # ratio between grasp forces tried above the floor
GRASP_CEILING = 2e-3  # N: beyond any fibre's strength (13a) in the paper's range
ROTATION_STEP = 0.85  # ratio between rotation forces tried
ROTATION_FLOOR = 15e-6  # N


def _attempt(scene: Scene, grasp: float | None, rotation: float) -> Plan | None:
    task = replace(scene.task, grasp_force=grasp, rotation_force=rotation)
    try:
        return plan(replace(scene, task=task))
    except PlanningError:
        return None


def _rotation_forces(scene: Scene) -> list[float]:
    out, f = [], scene.task.rotation_force
    while f >= ROTATION_FLOOR:
        out.append(f)
        f *= ROTATION_STEP
    return out


def plan_for_adhesion(scene: Scene, adhesion: float, least_grasp: float = 0.0,
                      most_grasp: float = np.inf) -> Plan:
    """The plan of `scene` with substrate adhesion `adhesion` (Pa) and the least grasp force
    in [least_grasp, most_grasp] (N) that passes every check; PlanningError if none does."""
    sc = replace(scene, substrate=replace(scene.substrate, adhesion=float(adhesion)))
    grasps: list[float | None] = [None]
    g = max(GRASP_FLOOR, least_grasp)
    while g <= min(most_grasp, GRASP_CEILING):
        grasps.append(g)
        g *= GRASP_STEP
    for grasp in grasps:
        for rotation in _rotation_forces(sc):
            p = _attempt(sc, grasp, rotation)
            force = None if p is None else p.gait.grasp_force
            if p is not None and force is not None and least_grasp <= force <= most_grasp:
                return p
    raise PlanningError("closed-loop re-plan", "", f"no plan passes the checks at a substrate "
                        f"adhesion of {adhesion / 1e3:.3g} kPa with a grasp force in "
                        f"[{least_grasp * 1e6:.4g}, {most_grasp * 1e6:.4g}] µN")
