"""Convex polygons: the resting edge asked for, the pair of edges gripped, the grip frame.

Edges are numbered in the body's CCW vertex order (edge i from vertex i to vertex i + 1).
A two-finger grasp needs a pair of edges whose outward normals are antipodal within the
friction cone: their misalignment (the angle between n_i and -n_j) at most 2 atan mu, or
no line between the contacts lies in both cones, eqs. (4)-(5). The rolling grasp, (6),
(9)-(10), is planned for parallel edges (misalignment 0) with the centroid midway; a pair
within the cone that is not parallel is refused with its numbers. The plan is made in the
pair's grip frame (the body turned so that the pair faces -x and +x, the square planner's
frame) and mapped back to the object's frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from microdex.errors import InputError, PlanningError
from microdex.model import Body, Scene, Task
from microdex.planning.plan import Plan, Samples
from microdex.planning.summary import GripPair

PARALLEL = 1e-6  # rad: a pair this close to antipodal is planned as parallel
MAX_PAIRS = 4  # usable pairs tried, best first (a many-sided polygon has many)
SHOWN = 6  # reasons given in a refusal
DOWN = 1e-6  # rad: an edge this close to facing down rests on the substrate


@dataclass(frozen=True)
class EdgePair:
    """Two edges gripped on the `left` (normal -x in the grip frame) and `right` (+x)."""

    right: int
    left: int
    misalignment: float  # rad, the angle between n_right and -n_left

    def summary(self) -> GripPair:
        """The pair as the plan's gait records it."""
        return GripPair((self.right, self.left), 180.0 - math.degrees(self.misalignment),
                        math.degrees(self.misalignment))


def _wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    w = (a + math.pi) % (2 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


def _angle(v: np.ndarray) -> float:
    return math.atan2(float(v[1]), float(v[0]))


def rest_rotation(body: Body, edge: int) -> float:
    """The turn in (-180°, 180°] from rest (angle 0) that makes edge `edge` face down."""
    return _wrap(-math.pi / 2 - _angle(body.normals[edge]))


def edge_down(body: Body, angle: float) -> int | None:
    """The edge facing straight down (within `DOWN`) with the body turned by `angle`."""
    for k, n in enumerate(body.normals):
        if abs(_wrap(_angle(n) + angle + math.pi / 2)) <= DOWN:
            return k
    return None


def resolved(scene: Scene, task: Task) -> Task:
    """The task with `rest_edge` turned into its rotation: the smallest turn to that edge
    when `rotation` is 0, else `rotation` must bring that edge down (whole turns added)."""
    k, body = task.rest_edge, scene.body
    if k is None:
        return task
    n = len(body.points)
    if k >= n:
        raise InputError("task.rest_edge", k, f"must be below {n}, the object's edge count")
    turn = rest_rotation(body, k)
    if task.rotation == 0.0:
        return replace(task, rotation=turn)
    if abs(_wrap(task.rotation - turn)) > DOWN:
        raise InputError("task.rest_edge", k, f"task.rotation {math.degrees(task.rotation):.6g}°"
                         f" does not bring edge {k} down (it needs {math.degrees(turn):.6g}° "
                         "plus whole turns)")
    return task


def check_rest(body: Body, angle: float) -> int:
    """The edge the released body rests on at `angle`: refused when no edge faces down or
    the centroid's projection falls outside that edge (it would tip over a corner)."""
    k = edge_down(body, angle)
    if k is None:
        turns = ", ".join(f"{math.degrees(rest_rotation(body, e)):.6g}°"
                          for e in range(len(body.points)))
        raise PlanningError("release", "", f"release asked at {math.degrees(angle):.6g}°: no "
                            f"edge of the object rests on the substrate (edges rest at {turns}, "
                            "plus whole turns), or set task.release = false")
    if not body.is_stable_on(k):
        raise PlanningError("resting edge stability", "", f"edge {k} is not a stable resting "
                            f"edge: the centroid's projection falls outside it ({_foot(body, k)})")
    return k


def _foot(body: Body, edge: int) -> str:
    p0 = body.points[edge]
    d = body.points[(edge + 1) % len(body.points)] - p0
    t = float(-(p0 @ d) / (d @ d))
    return f"at {t:.3g} of its length, outside 0..1"


def edge_pairs(body: Body) -> list[EdgePair]:
    """Every pair of edges, `right` the one whose normal points more to +x at rest, sorted
    by misalignment."""
    n = body.normals
    pairs = []
    for i in range(len(n)):
        for j in range(i + 1, len(n)):
            mis = math.acos(float(np.clip(-(n[i] @ n[j]), -1.0, 1.0)))
            r, lf = (i, j) if n[i][0] - n[j][0] >= 0 else (j, i)
            pairs.append(EdgePair(r, lf, mis))
    return sorted(pairs, key=lambda p: p.misalignment)


def grip_pairs(scene: Scene, task: Task, rest0: int, rest1: int | None
               ) -> tuple[list[EdgePair], list[str]]:
    """The parallel pairs that hold neither the edge at rest now (`rest0`) nor the one to
    rest on (`rest1`), best first (normals nearest horizontal at both ends), and the reasons
    the other pairs within the cone are refused."""
    body, mu = scene.body, scene.contact.friction
    cone = 2 * math.atan(mu)
    usable: list[EdgePair] = []
    reasons: list[str] = []
    for p in edge_pairs(body):
        name = f"pair ({p.right}, {p.left})"
        if p.misalignment > cone:
            continue
        if p.misalignment > PARALLEL:
            reasons.append(f"{name}: {math.degrees(p.misalignment):.4g}° from antipodal, within "
                           f"2 atan μ = {math.degrees(cone):.4g}°, but the rolling grasp (6), "
                           "(10) is planned on parallel edges only")
        elif {p.right, p.left} & {rest0, rest1}:
            held = sorted({p.right, p.left} & {rest0, rest1})
            reasons.append(f"{name}: holds edge {held[0]}, which rests on the substrate "
                           "at the start or the end")
        else:
            usable.append(p)

    def tilt(p: EdgePair) -> float:
        a = _angle(body.normals[p.right])
        return max(abs(math.sin(a)), abs(math.sin(a + task.rotation)))

    if not usable and not reasons:
        best = edge_pairs(body)[0]
        reasons.append(f"no pair of edges is antipodal within 2 atan μ = "
                       f"{math.degrees(cone):.4g}° (best: pair ({best.right}, {best.left}) at "
                       f"{math.degrees(best.misalignment):.4g}°)")
    return sorted(usable, key=tilt), reasons


def framed(scene: Scene, pair: EdgePair) -> tuple[Scene, float]:
    """The scene with the body turned by -alpha (alpha the angle of the right edge's normal)
    and its initial angle alpha: the same object in the same place, the pair facing -x/+x."""
    a = _angle(scene.body.normals[pair.right] - scene.body.normals[pair.left])
    c, s = math.cos(-a), math.sin(-a)
    v = scene.body.points
    turned = tuple((float(c * x - s * y), float(s * x + c * y)) for x, y in v)
    body = Body(turned, scene.body.thickness, scene.body.material, "polygon")
    return replace(scene, body=body, initial_angle=a), a


def unframed(p: Plan, scene: Scene, pair: EdgePair, alpha: float) -> Plan:
    """A plan made in `framed`'s grip frame, in the object's own frame."""
    pose = p.samples.object_pose.copy()
    pose[:, 2] -= alpha
    samples = Samples(p.samples.t, p.samples.base, pose, p.samples.contact_point,
                      p.samples.force)
    return replace(p, scene=replace(scene, task=p.task), samples=samples,
                   gait=replace(p.gait, grip_pair=pair.summary()))


def plan_polygon(scene: Scene, task: Task, plan_framed: Callable[[Scene, Task], Plan]) -> Plan:
    """Plan a convex polygon on its usable grip pairs, best first; refused with every pair's
    reason when none makes a plan."""
    body = scene.body
    rest0 = edge_down(body, 0.0)
    if rest0 is None:
        raise PlanningError("resting edge", "", "the polygon at rest (angle 0) has no edge "
                            "facing straight down: give its vertices with the resting edge "
                            "level")
    rest1 = check_rest(body, task.rotation) if task.release else None
    pairs, reasons = grip_pairs(scene, task, rest0, rest1)
    first: PlanningError | None = None
    failed: list[str] = []  # the pairs tried: each plan's refusal, shown first
    if len(pairs) > MAX_PAIRS:
        reasons.append(f"{len(pairs) - MAX_PAIRS} more parallel pairs not tried (the "
                       f"{MAX_PAIRS} best are)")
    for pair in pairs[:MAX_PAIRS]:
        sc, alpha = framed(scene, pair)
        try:
            return unframed(plan_framed(sc, task), scene, pair, alpha)
        except PlanningError as e:
            first = first or e
            failed.append(f"pair ({pair.right}, {pair.left}): {e}")
    rule = first.rule if first is not None else "grip pair"
    eq = first.equation if first is not None else "(5)"
    every = failed + reasons
    more = f"; … {len(every) - SHOWN} more" if len(every) > SHOWN else ""
    raise PlanningError(rule, eq, "; ".join(every[:SHOWN]) + more)
