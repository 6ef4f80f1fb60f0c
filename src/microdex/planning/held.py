"""`plan_from_held(scene, task, held)`: the rest of a plan from a measured held state (issue
13): the remaining rotation, with regrasps as the gait search makes them, and the tail
(translate, place, release, retract), timed and checked as `plan` times and checks its
plans."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError, PlanningError
from microdex.model import FINGER_COUNT, Pose, Scene, Task
from microdex.planning import polygon
from microdex.planning.assemble import assembled, refuse_impossible
from microdex.planning.budgets import check_task
from microdex.planning.moves import Grip, State, _held, linear_bases
from microdex.planning.plan import Plan
from microdex.planning.planner import GaitPlan, Regrasp, _Planner, grasp_force, lift_height
from microdex.planning.segments import Segment, to_world

Array = NDArray[np.float64]
SETTLE_TOL = 1e-12  # m: held bases this close to the planned grip are not moved first


@dataclass(frozen=True)
class HeldState:
    """The object held by two fingers, as measured: its pose in W, the holding fingers
    (numbered 1-3) on its left (x = -W/2) and right (x = +W/2) edges, their contact heights
    along those edges in the object frame (m, from the measured tips), and the commanded
    bases of all three fingers (3, 2) in W."""

    pose: Pose
    left: int
    right: int
    y_left: float
    y_right: float
    bases: Array

    @classmethod
    def from_tips(cls, pose: Pose, left: int, right: int, tips: Array, bases: Array
                  ) -> HeldState:
        """The held state whose contact heights are the tips' (3, 2, in W) heights in the
        object frame: a tip's centre lies R_d out from its contact along the edge's
        normal, at the contact's height."""
        local = pose.to_object(np.asarray(tips, dtype=float))
        return cls(pose, left, right, float(local[left - 1, 1]), float(local[right - 1, 1]),
                   np.asarray(bases, dtype=float))


def plan_from_held(scene: Scene, task: Task | None, held: HeldState) -> Plan:
    """Plan the rest of `task` (default the scene's) from `held`: the grip settles to the
    rotation force F_r, the remaining turn to the task's angle (initial angle plus
    `task.rotation`) in steps of at most `task.max_rotation_step` with regrasps, then the
    tail to the task's target: the carry pose of `plan` (its lift height above the initial
    pose, plus `task.translation`) and, with `task.release`, placed and released there.
    The same checks as `plan`'s: (2), (3), (5)-(8), (13a)/(13b), clearances, travel.
    InputError on a held state that does not hold; PlanningError when no gait is clear."""
    scene, task = _held_task(scene, task)
    n_grasp = grasp_force(scene, task)
    refuse_impossible(scene, task, n_grasp)
    check_task(scene, task)
    task = replace(task, grasp_force=n_grasp)
    remaining = _remaining(scene, task, held, lift_height(scene))
    p = _Planner(replace(scene, task=remaining), remaining)
    grip = _grip(p, held)
    start = State(held.pose.as_array(), held.bases.copy(), grip)
    settled, state = _settle(p, start)
    segs = [settled] if settled is not None else []
    if segs and not p.space.clear(segs):
        raise PlanningError("support clearance", "", "settling the held grip to the rotation "
                            "force brings two supports together")
    regrasps: list[Regrasp] = []
    firsts: list[tuple[float, float]] = []
    if p.steps:
        found = _turns(p, state)
        if found is None:
            raise PlanningError("support clearance", "", "no finger gait from the held state "
                                "keeps the three supports apart and the object off the "
                                "substrate")
        more, _, regrasps, firsts = found
    else:
        tail = p.tail(state)
        if tail is None or not p.space.clear(tail):
            raise PlanningError("support clearance", "", "no clear tail (translate, place, "
                                "release, retract) from the held state")
        more = tail
    if not segs:  # the plan's first sample is the held state's bases exactly
        more[0] = _from(more[0], held.bases)
    segs += more
    seq = GaitPlan(segs, (held.left, held.right), regrasps, p.steps, p.grasp_force, firsts,
                   p.space.least_gap(segs), tuple(p.release_checks))
    return assembled(scene, task, seq)


def gripped_at_rotation_force(scene: Scene, task: Task | None, held: HeldState) -> HeldState:
    """`held` with its holding fingers' bases where the plan's grip at the rotation force
    F_r puts them (the contacts and pose as held): `plan_from_held` then starts without
    settling the grip. A supervisor that measures the bases in error keeps the difference
    as an offset (the object is in equilibrium with the bases it has)."""
    scene, task = _held_task(scene, task)
    p = _Planner(scene, replace(task, grasp_force=grasp_force(scene, task)))
    grip = _grip(p, held)
    _, state = _settle(p, State(held.pose.as_array(), held.bases.copy(), grip))
    return replace(held, bases=state.base.copy())


def _held_task(scene: Scene, task: Task | None) -> tuple[Scene, Task]:
    """The scene with the task resolved (`rest_edge`); PlanningError for what is not
    planned from a held state: a polygon, an odd quarter turn released by a tumble."""
    task = polygon.resolved(scene, task or scene.task)
    if scene.body.shape == "polygon":
        raise PlanningError("held start", "", "a polygon is planned in its grip frame "
                            "(polygon.py): starting from a held polygon is not supported")
    quarter = task.rotation / (math.pi / 2)
    if task.release and round(quarter) % 2:
        raise PlanningError("held start", "", f"an odd quarter turn "
                            f"({math.degrees(task.rotation):.6g}°) is released by tumbling "
                            "over a corner (tumble.py): not planned from a held state")
    return replace(scene, task=task), task


def _turns(p: _Planner, state: State
           ) -> tuple[list[Segment], State, list[Regrasp], list[tuple[float, float]]] | None:
    """The remaining turns as the gait search makes them (`_Planner.rotations`): with the
    held grip first, else after one or two regrasps (the grip may have turned as far as
    its supports allow, as after a nominal plan's rotation)."""
    found = p.rotations(state, 0)
    if found is not None:
        return found
    for segs, after, swaps in p.regrasps(state, p.steps[0]):
        rest = p.rotations(after, 0)
        if rest is not None:
            return [*segs, *rest[0]], rest[1], [*swaps, *rest[2]], rest[3]
    return None


def _remaining(scene: Scene, task: Task, held: HeldState, lift_height: float) -> Task:
    """The task left from `held`: the turn to the task's angle and the move to its carry
    pose (in x only when released: the place then lowers the object)."""
    p0 = scene.initial_pose
    dx, dy = task.translation
    to_x = p0.x + dx - held.pose.x
    to_y = 0.0 if task.release else p0.y + lift_height + dy - held.pose.y
    return replace(task, rotation=p0.theta + task.rotation - held.pose.theta,
                   translation=(to_x, to_y))


def _grip(p: _Planner, held: HeldState) -> Grip:
    """The held grip at the rotation force, refused (InputError) when the state does not
    hold: fingers, contacts on the edges, the object above the substrate, bases within
    the stages' travel, the holding fibres pressed on their edges."""
    fingers = {held.left, held.right}
    if len(fingers) != 2 or not fingers <= set(range(1, FINGER_COUNT + 1)):
        raise InputError("held.left, held.right", (held.left, held.right),
                         "must be two different fingers among 1-3")
    bases = held.bases
    if bases.shape != (FINGER_COUNT, 2) or not np.isfinite(bases).all():
        raise InputError("held.bases", bases.tolist(), "must be 3 finite (x, y) bases in m")
    pose = held.pose
    if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
        raise InputError("held.pose", (pose.x, pose.y, pose.theta), "must be finite")
    g = p.g
    reach = g.half_height - g.radius
    for name, y in (("held.y_left", held.y_left), ("held.y_right", held.y_right)):
        if not abs(y) <= reach:
            raise InputError(name, y, f"must lie on the gripped edge, within ±{reach:.4g} m "
                             "(half its length less R_d)")
    lowest = p.scene.body.lowest_y(pose)
    if not lowest > g.level:
        raise InputError("held.pose", (pose.x, pose.y, pose.theta), f"puts the object's "
                         f"lowest corner at y = {lowest:.4g} m, not above the substrate "
                         f"(y = {g.level:.4g} m): it is not held")
    half = p.scene.stages.travel / 2
    if float(np.abs(bases).max()) > half:
        raise InputError("held.bases", bases.tolist(), f"must lie within the stages' ±{half:.4g}"
                         " m of travel")
    local = pose.to_object(bases)
    for finger, side in ((held.left, -1), (held.right, 1)):
        pressed = -side * (local[finger - 1, 0] - side * (g.width / 2 + g.radius))
        if not pressed > 0:
            raise InputError(f"held.bases[{finger - 1}]", bases[finger - 1].tolist(),
                             f"leaves finger {finger}'s fibre unbent against its edge "
                             f"(pressed {pressed:.4g} m): the pair does not hold the object")
    return Grip(held.left - 1, held.right - 1, held.y_left, held.y_right, p.eps_rot)


def _settle(p: _Planner, state: State) -> tuple[Segment | None, State]:
    """Move the holding bases in straight lines from the held ones to the planned grip at
    the rotation force, the object still (the nominal lift ends with that squeeze change
    too, moves.held); None when they are there already (within SETTLE_TOL)."""
    grip = state.grip
    assert grip is not None
    base1, contact1, force1 = _held(p.g, State(state.pose, state.base, grip), 1)
    goal = {grip.left: base1[0, grip.left], grip.right: base1[0, grip.right]}
    settled = State(state.pose, base1[0].copy(), grip, (base1[0], contact1[0], force1[0]))
    if max(float(np.hypot(*(b - state.base[i]))) for i, b in goal.items()) <= SETTLE_TOL:
        return None, settled
    s, base = linear_bases(state, goal)
    n = len(s)
    marks = np.array([[[-p.g.width / 2 - p.g.radius, grip.y_left],
                       [p.g.width / 2 + p.g.radius, grip.y_right]]])
    tips = to_world(state.pose[None], marks)[0]  # the tips stay: the fibres stick
    contact, force = np.full((n, FINGER_COUNT, 2), np.nan), np.zeros((n, FINGER_COUNT, 2))
    for j, i in enumerate((grip.left, grip.right)):
        contact[:, i] = contact1[0, i]
        force[:, i] = p.g.spring_force(base[:, i] - tips[j])
    pose = state.pose[None].repeat(n, axis=0)
    seg = Segment("lift", s, pose, base, contact, force, (grip.left + 1, grip.right + 1))
    return seg, settled


def _from(seg: Segment, bases: Array) -> Segment:
    """`seg` with its first sample's bases replaced by `bases` (within SETTLE_TOL of them)."""
    base = seg.base.copy()
    base[0] = bases
    return replace(seg, base=base)
