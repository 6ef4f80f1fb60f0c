"""The release strategies: which one a scene calls for, its press force and its checks.

At the release the object rests on the substrate and every fibre must let go. A fibre lets
go when its normal force reaches minus its pull-off A_fo: at that instant it pulls the
object by A_fo along its edge's outward normal, and only the substrate holds the object.
A face held by adhesion A_so = f_ad S (eq. (14)) and pressed by a load P has the cone
|f_x| <= mu_s (A_so + P) and lets go upwards at f_y > A_so + P.

- "slide" (today's): the side fibres slide down their edges and open. The last to leave
  pulls sideways with nothing pressing: A_fo <= mu_s A_so, i.e. f_ad >= A_fo / (mu_s S).
- "press": the free finger presses the top edge with P while the side fibres open, then
  lifts off. The side pull-offs need A_fo <= mu_s (A_so + P), any f_ad once
  P >= A_fo / mu_s; the top fibre's pull-off is vertical and needs A_fo <= A_so, i.e.
  f_ad >= A_fo / S: a 1/mu_s lower adhesion than "slide".

No release does better (docs/planner.md, (R1)-(R4)): the last fibre lets go at N = -A_fo
with no friction left, pulling by A_fo along n with n_y >= 0 (its tip is above the
substrate), and the substrate holds only while A_so >= A_fo (n_y + |n_x| / mu_s), eq. (14);
the least A_so is A_fo min(1, 1 / mu_s), at n = (0, 1) for mu_s <= 1: the press's top fibre.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from microdex.model import RELEASE_STRATEGIES, Scene
from microdex.planning.checks import Check
from microdex.planning.moves import (
    ANGLE_STEP,
    STEP,
    Geometry,
    State,
    state_arrays,
    touching_fingers,
)
from microdex.planning.segments import Segment, path_samples, sample_count

Array = NDArray[np.float64]

__all__ = ["PRESS_MARGIN", "RELEASE_STRATEGIES", "press_force", "press_move", "pressing",
           "release_checks", "release_strategy"]

PRESS_MARGIN = 2.0  # the press holds PRESS_MARGIN times the side pull-off by friction


def release_strategy(scene: Scene) -> str:
    """The task's strategy; "auto" presses where the press's pull-offs hold and the slide's
    does not, A_fo <= A_so < A_fo / mu_s (eq. (14)), and keeps "slide" (today's) elsewhere:
    above, it holds; below, no release holds (docs/planner.md (R3); the slide's opposite
    pull-offs cancel only on a perfect station: 1 nm between the bases breaks it)."""
    chosen = scene.task.release_strategy
    if chosen != "auto":
        return chosen
    a_fo, mu_s = scene.contact.finger_pull_off, scene.substrate.friction
    a_so = scene.substrate_pull_off()
    return "press" if a_fo <= a_so < a_fo / mu_s else "slide"


def press_force(scene: Scene) -> float:
    """The top finger's press P: mu_s (A_so + P) = `PRESS_MARGIN` A_fo, at least 0.1 A_fo
    (eq. (14) with the substrate's cone)."""
    a_fo, mu_s = scene.contact.finger_pull_off, scene.substrate.friction
    need = PRESS_MARGIN * a_fo / mu_s - scene.substrate_pull_off()
    return max(need, 0.1 * a_fo)


def release_checks(scene: Scene, strategy: str, press: float) -> list[Check]:
    """The release states' checks (warnings: the plan is made and the risk reported).

    "slide": the last side fibre's pull-off in the substrate's cone, A_fo <= mu_s A_so.
    "press": each side fibre's pull-off in the cone of the pressed face,
    A_fo <= mu_s (A_so + P); the top fibre's pull-off below the face's hold, A_fo <= A_so.
    """
    a_fo, mu_s = scene.contact.finger_pull_off, scene.substrate.friction
    a_so = scene.substrate_pull_off()
    if strategy == "slide":
        return [Check("release pull-off in the substrate's cone", "(14)", a_fo, mu_s * a_so,
                      "N", warning=True)]
    return [
        Check("release press: side pull-off in the pressed face's cone", "(14)", a_fo,
              mu_s * (a_so + press), "N", warning=True),
        Check("release press: top pull-off below the substrate hold", "(14)", a_fo, a_so,
              "N", warning=True),
    ]


def press_move(g: Geometry, phase: str, state: State, finger: int, tip: Array, press: float,
               down: bool) -> tuple[Segment, State]:
    """The top finger, its tip at `tip` (on the top edge), goes from `gap` above it down to
    the bending of the press P (`down`), or back up: the fibre law (1) gives the force."""
    bend = float(g.law.bending(press))
    travel = bend + g.gap
    s = path_samples(sample_count(travel, 0.0, STEP, ANGLE_STEP))
    n = len(s)
    pose = np.repeat(state.pose[None], n, axis=0)
    base, contact, force = state_arrays(n, state)
    if state.hold is not None:
        contact[:] = state.hold[1][None]
        force[:] = state.hold[2][None]
    depth = (s if down else 1.0 - s) * travel - g.gap  # bending of the fibre, < 0: off
    base[:, finger, 0] = tip[0]
    base[:, finger, 1] = tip[1] - depth
    on = depth > 0
    contact[:, finger] = np.where(on[:, None], (tip - np.array([0.0, g.radius]))[None], np.nan)
    force[:, finger, 0] = 0.0
    force[:, finger, 1] = -np.where(on, g.law.force(np.maximum(depth, 0.0)), 0.0)
    seg = Segment(phase, s, pose, base, contact, force, touching_fingers(contact))
    end = (base[-1].copy(), contact[-1].copy(), force[-1].copy())
    return seg, State(state.pose.copy(), base[-1].copy(), state.grip, end)


def pressing(seg: Segment, finger: int, contact: Array, force: Array) -> Segment:
    """`seg` with `finger` held pressing at `contact` with `force` throughout (its base
    stays where the press left it)."""
    c, f = seg.contact.copy(), seg.force.copy()
    c[:, finger], f[:, finger] = contact[None], force[None]
    return replace(seg, contact=c, force=f, fingers=touching_fingers(c))
