"""`[task] overlap_free_moves`: the idle finger's retreat and approach run during the strokes
(planning/overlap.py). Judged on the assembled plan's samples by plain geometry here (point
to edge distances of the object polygon), finite differences of the bases, the supports'
separation and the simulator, against the same plan without the option."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from functools import lru_cache

import numpy as np
import pytest
from plan_limits import assert_within_stages
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.planning import plan
from microdex.planning.plan import Plan
from microdex.sim import simulate_plan

CASES = [("paper_220um", 180), ("paper_220um", 720), ("su8_400um", 180),
         ("rect_300x150um", 360), ("release_low_adhesion", 180), ("pentagon_house", None)]
"""(example, rotation in degrees or None for its own task: the pentagon's rest edge)"""


@lru_cache(maxsize=16)
def planned(name: str, degrees: int | None, overlap: bool) -> Plan:
    scene = load_scene(EXAMPLES / f"{name}.toml")
    task = scene.task if degrees is None else dataclasses.replace(
        scene.task, rotation=math.radians(degrees))
    return plan(scene, dataclasses.replace(task, overlap_free_moves=overlap))


def polygon_distance(point: np.ndarray, corners: np.ndarray) -> float:
    """Distance of a point from a convex polygon (corners CCW, (k, 2)): 0 inside, else the
    least distance to its edges."""
    a, b = corners, np.roll(corners, -1, axis=0)
    d = b - a
    rel = point[None] - a
    if (d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0] >= 0).all():
        return 0.0
    t = np.clip((rel * d).sum(axis=1) / (d * d).sum(axis=1), 0.0, 1.0)
    return float(np.hypot(*(rel - t[:, None] * d).T).min())


def corners_at(p: Plan, pose: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = p.scene.body.points
    return np.stack([c * pts[:, 0] - s * pts[:, 1] + pose[0],
                     s * pts[:, 0] + c * pts[:, 1] + pose[1]], axis=1)


def free_moving_in_rotations(p: Plan) -> int:
    """Samples of the rotations at which a finger that touches nothing moves."""
    s = p.samples
    count = 0
    for ph in p.phases:
        if ph.name != "rotate":
            continue
        m = np.flatnonzero((s.t >= ph.t_start) & (s.t <= ph.t_end))
        free = ~np.isfinite(s.contact_point[m[1:], :, 0])
        moved = np.hypot(*np.diff(s.base[m], axis=0).transpose(2, 0, 1)) > 0
        count += int((free & moved).sum())
    return count


@pytest.mark.parametrize("name,degrees", CASES)
def test_free_moves_run_during_the_strokes_and_shorten_grasp_to_place(name: str,
                                                                      degrees: int | None) -> None:
    on, off = planned(name, degrees, True), planned(name, degrees, False)
    assert free_moving_in_rotations(off) == 0
    assert free_moving_in_rotations(on) > 50
    span_on, span_off = (b - a for a, b in (on.manipulation_span(), off.manipulation_span()))
    assert span_on < span_off - 0.15
    assert on.execution_time_s < off.execution_time_s - 0.15
    assert on.gait == off.gait  # the same grasps and regrasps, only the free moves moved


def least_between(d: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Least distance, between each two samples, that distances d (n,) at the samples allow
    when the tip and the polygon move linearly by at most `moved` (n - 1,) in all: a
    fraction λ of the way the distance is within λ·moved of d_i and (1 - λ)·moved of d_i+1."""
    return (d[:-1] + d[1:] - moved) / 2


def sweep_gaps(p: Plan, f: int, rows: np.ndarray) -> np.ndarray:
    """For successive samples `rows` of one rotation at which finger f touches nothing: the
    least distance of its tip from the object's polygon that the continuous bound allows
    between each two (the polygon turning by Δθ about its centre and moving by Δc: no point
    of it moves more than R_c |Δθ| + |Δc|; the tip moves by its step)."""
    s = p.samples
    d = np.array([polygon_distance(s.base[i, f], corners_at(p, s.object_pose[i])) for i in rows])
    pose = s.object_pose[rows]
    r_c = float(np.hypot(*p.scene.body.points.T).max())
    moved = (r_c * np.abs(np.diff(pose[:, 2])) + np.hypot(*np.diff(pose[:, :2], axis=0).T)
             + np.hypot(*np.diff(s.base[rows, f], axis=0).T))
    return least_between(d, moved)


@pytest.mark.parametrize("name,degrees", CASES)
def test_no_free_tip_enters_the_turning_object(name: str, degrees: int | None) -> None:
    """At every sample of the plan each finger that touches nothing is at least R_d from the
    object's polygon there; during each rotation also between the samples, by the
    continuous bound (`sweep_gaps`), with the polygon at its pose at each instant."""
    p = planned(name, degrees, True)
    s, radius = p.samples, p.scene.finger.radius
    free = ~np.isfinite(s.contact_point[..., 0])
    for i in range(len(s.t)):
        polygon = corners_at(p, s.object_pose[i])
        for f in np.flatnonzero(free[i]):
            assert polygon_distance(s.base[i, f], polygon) >= radius * (1 - 1e-9)
    checked = 0
    for ph in p.phases:
        if ph.name != "rotate":
            continue
        m = np.flatnonzero((s.t >= ph.t_start) & (s.t <= ph.t_end))
        for f in range(3):
            rows = m[free[m, f]]
            if len(rows) < 2:
                continue
            assert (np.diff(rows) == 1).all()  # free through the rotation
            gaps = sweep_gaps(p, f, rows)
            assert gaps.min() >= radius, (ph, f, gaps.min())
            checked += len(gaps)
    assert checked > 100


def test_the_continuous_bound_sees_a_tip_entered_between_two_samples() -> None:
    """A corner that sweeps through a still tip between two samples (clear at both) is
    caught by the test's bound and by the planner's check (turning_gap.clear_of_object)."""
    from microdex.planning.clearance import Clearance
    from microdex.planning.segments import Segment
    from microdex.planning.turning_gap import clear_of_object

    p = planned("paper_220um", 180, True)
    half = p.scene.body.circumradius / math.sqrt(2)  # the square's half side
    tip = np.array([half + 10e-6, 0.0])  # 10 µm off the right edge, at its middle
    # the turn by 90° in three samples: 0°, 45° (a corner points at the tip), 90°
    turning = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 4], [0.0, 0.0, math.pi / 2]])
    coarse = turning[[0, 2]]
    d = [polygon_distance(tip, corners_at(p, q)) for q in coarse]
    assert min(d) > 9e-6  # clear at both samples of the coarse turn
    assert polygon_distance(tip, corners_at(p, turning[1])) == 0.0  # inside half way
    moved = np.array([p.scene.body.circumradius * math.pi / 2])
    assert least_between(np.array(d), moved)[0] < p.scene.finger.radius
    # the planner's check refuses it (10 µm off at both samples: more than R_d + clearance/3)
    n = 2
    seg = Segment("rotate", np.array([0.0, 1.0]), coarse, np.zeros((n, 3, 2)),
                  np.full((n, 3, 2), np.nan), np.zeros((n, 3, 2)), ())
    space = Clearance(p.scene)
    assert not clear_of_object(space, seg, np.array([[tip, tip]]))[0]
    far = np.array([half + 200e-6, 0.0])  # beyond the circumcircle: clear at every instant
    assert clear_of_object(space, seg, np.array([[far, far]]))[0]


def fibre_tips(p: Plan) -> np.ndarray:
    """Each fibre's tip centre at each sample: its base when free, else its contact point
    moved R_d out along the outward normal of the polygon edge it lies on."""
    s, radius = p.samples, p.scene.finger.radius
    out = s.base.copy()
    for i, f in zip(*np.nonzero(np.isfinite(s.contact_point[..., 0])), strict=True):
        w = corners_at(p, s.object_pose[i])
        d = np.roll(w, -1, axis=0) - w
        q = s.contact_point[i, f]
        off = np.abs(d[:, 0] * (q[1] - w[:, 1]) - d[:, 1] * (q[0] - w[:, 0])) / np.hypot(*d.T)
        e = int(np.argmin(off))
        out[i, f] = q + radius * np.array([d[e, 1], -d[e, 0]]) / np.hypot(*d[e])  # CCW: out
    return out


@pytest.mark.parametrize("name,degrees", CASES)
def test_free_fibres_stay_apart_from_the_others(name: str, degrees: int | None) -> None:
    """At every sample each fibre that touches nothing is at least 2 R_d from every other
    fibre's projection (base to tip centre)."""
    p = planned(name, degrees, True)
    s, tips = p.samples, fibre_tips(p)
    free = ~np.isfinite(s.contact_point[..., 0])
    for f in range(3):
        for j in range(3):
            if j == f:
                continue
            rows = np.flatnonzero(free[:, f])
            pt, a, b = s.base[rows, f], s.base[rows, j], tips[rows, j]
            d = b - a
            dd = (d * d).sum(axis=1)
            t = np.clip(((pt - a) * d).sum(axis=1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
            gap = np.hypot(*(a + t[:, None] * d - pt).T)
            assert gap.min() >= 2 * p.scene.finger.radius, (f, j, gap.min())


@pytest.mark.parametrize("name,degrees", CASES)
def test_overlapped_plan_keeps_the_stage_limits_and_the_supports_apart(name: str,
                                                                       degrees: int | None) -> None:
    """Finite differences of the commanded bases within the stages' speed and acceleration
    (the change of speed over the mean step, from and to rest at the ends), every pair of
    supports apart at every sample, the stage travel, and every planner check ok."""
    p = planned(name, degrees, True)
    assert_within_stages(p)
    assert np.abs(p.samples.base).max() <= p.scene.stages.travel / 2
    assert all(c.ok or c.warning for c in p.checks)


def landings(p: Plan) -> Counter[int]:
    """Planned contacts made per finger (1-3): free at one sample, touching at the next."""
    on = np.isfinite(p.samples.contact_point[..., 0])
    made = ~on[:-1] & on[1:]
    return Counter({f + 1: int(made[:, f].sum()) for f in range(3)})


@pytest.mark.parametrize("name,degrees", CASES)
def test_overlapped_plan_simulates_to_the_target(name: str, degrees: int | None) -> None:
    """The simulator ends at the target within 1 µm and 0.1°, with one contact made per
    planned landing and the same events as the plan without the option."""
    on, off = planned(name, degrees, True), planned(name, degrees, False)
    tr = simulate_plan(on, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    made = Counter(e.finger for e in tr.events if e.kind == "contact_made")
    assert made == landings(on)
    ref = simulate_plan(off, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert Counter((e.kind, e.finger) for e in tr.events) == \
        Counter((e.kind, e.finger) for e in ref.events)
