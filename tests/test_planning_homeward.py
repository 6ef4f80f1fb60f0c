"""The last stroke's idle finger stops short of its park (planning/homeward.py, with
`[task] overlap_free_moves`). Judged on the assembled plan's samples by plain geometry here
(the test's own polygon and segment distances at 65 instants of every step), finite
differences of the bases, the simulator, and against the same plan with the finger taken
to its park during the stroke (homeward.py switched off)."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from functools import lru_cache

import numpy as np
import pytest
from plan_limits import assert_within_stages
from test_planning_blend import between, polygon_gaps, segment_gaps
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.model import Scene, Task
from microdex.planning import homeward, plan
from microdex.planning import planner as planner_module
from microdex.planning.plan import Plan
from microdex.planning.timing import durations, plan_times
from microdex.sim import simulate_plan

CASES = [("paper_220um", 180), ("paper_220um", 720), ("su8_400um", 180)]


def _task(name: str, degrees: int) -> tuple[Scene, Task]:
    scene = load_scene(EXAMPLES / f"{name}.toml")
    return scene, dataclasses.replace(scene.task, rotation=math.radians(degrees),
                                      overlap_free_moves=True, relax_while_rising=True,
                                      simultaneous_hand_over=True, blend_lift_and_place=True)


@lru_cache(maxsize=8)
def planned(name: str, degrees: int) -> Plan:
    """With all four options."""
    scene, task = _task(name, degrees)
    return plan(scene, task)


@lru_cache(maxsize=8)
def parked(name: str, degrees: int) -> Plan:
    """The same, the last stroke's idle finger taken to its park during it (as before)."""
    scene, task = _task(name, degrees)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planner_module, "homeward", lambda space, segs: segs)
        return plan(scene, task)


def span(p: Plan) -> float:
    a, b = p.manipulation_span()
    return b - a


def last_rotation(p: Plan) -> tuple[int, int]:
    """Sample indices of the last rotation's first and last samples."""
    ph = [ph for ph in p.phases if ph.name == "rotate"][-1]
    t = p.samples.t
    i = np.flatnonzero((t >= ph.t_start) & (t <= ph.t_end))
    return int(i[0]), int(i[-1])


def idle_finger(p: Plan) -> int:
    """The finger touching nothing during the last rotation."""
    a, b = last_rotation(p)
    free = ~np.isfinite(p.samples.contact_point[a + 1:b, :, 0]).any(axis=0)
    return int(np.flatnonzero(free)[0])


def test_paper_220_grasp_to_place_at_180_degrees() -> None:
    """Grasp to place of the fast plan: 0.956 s (0.976 s with the finger taken to its park
    during the last stroke); the execution no longer."""
    p, q = planned("paper_220um", 180), parked("paper_220um", 180)
    assert span(p) < 0.96 < span(q) - 0.01
    assert p.execution_time_s <= q.execution_time_s + 1e-9
    assert all(c.ok or c.warning for c in p.checks)


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_finger_waits_short_of_its_park_and_ends_there(name: str, degrees: int) -> None:
    """The idle finger ends the last stroke short of its park, is still through the place
    and the release, reaches the park in the retract and ends where it did before; the
    object's path is the same."""
    p, q = planned(name, degrees), parked(name, degrees)
    f = idle_finger(p)
    _, end = last_rotation(p)
    s, t = p.samples, p.samples.t
    park = q.samples.base[-1, f]
    assert np.allclose(s.base[-1], q.samples.base[-1], atol=1e-15)
    assert np.hypot(*(s.base[end, f] - park)) > 10e-6  # 10 µm or more short of it
    retract = next(ph for ph in p.phases if ph.name == "retract")
    waiting = (t >= t[end]) & (t <= retract.t_start)
    assert (s.base[waiting, f] == s.base[end, f]).all()
    reached = np.flatnonzero((np.hypot(*(s.base[:, f] - park).T) < 1e-12) & (t > t[end]))
    assert len(reached) and t[reached[0]] <= retract.t_end + 1e-9
    assert np.allclose(s.object_pose[-1], q.samples.object_pose[-1], atol=1e-12)


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_waiting_finger_keeps_the_planners_gaps_between_the_samples(
        name: str, degrees: int) -> None:
    """From the start of the last rotation to the end of the plan the idle finger's tip,
    measured at 65 instants of every step (the bases and the pose linear in between, no
    bound assumed), stays R_d + clearance/3 from the object's polygon and 3 R_d +
    clearance/3 from each other fibre, base to contact, and R_d + clearance/3 above the
    substrate."""
    p = planned(name, degrees)
    f = idle_finger(p)
    start, _ = last_rotation(p)
    s, radius, gap = p.samples, p.scene.finger.radius, p.scene.station.clearance / 3
    i = np.arange(start, len(s.t) - 1)
    tip = between(s.base[:, f], i).reshape(-1, 2)
    pose = between(s.object_pose, i).reshape(-1, 3)
    d = polygon_gaps(tip, pose, np.asarray(p.scene.body.points))
    assert d.min() >= (radius + gap) * (1 - 1e-9), d.min()
    assert tip[:, 1].min() - p.scene.substrate.level >= (radius + gap) * (1 - 1e-9)
    for j in set(range(3)) - {f}:
        a = between(s.base[:, j], i).reshape(-1, 2)
        b = between(np.where(np.isfinite(s.contact_point[:, j]), s.contact_point[:, j],
                             s.base[:, j]), i).reshape(-1, 2)
        assert segment_gaps(tip, a, b).min() >= (3 * radius + gap) * (1 - 1e-9)


def test_a_waiting_point_inside_the_object_or_crossing_a_fibre_is_refused() -> None:
    """`_clear_waits` refuses a waiting point on the placed object's centre and one on
    another fibre's base, and passes the one the plan uses."""
    p = planned("paper_220um", 180)
    scene, task = _task("paper_220um", 180)
    pl = planner_module._Planner(scene, task)
    segs = planner_module.build_sequence(scene, task).segments
    k = max(i for i, sg in enumerate(segs) if sg.phase == "rotate")
    f = next(i for i in range(3) if i + 1 not in segs[k].fingers)
    tail = segs[k + 1:]
    j = next(i for i, sg in enumerate(tail) if sg.phase == "retract")
    park = tail[j].base[-1, f]
    other = next(i for i in range(3) if i != f)
    points = np.array([segs[k].base[-1, f], tail[0].pose[0, :2], tail[0].base[0, other]])
    ok = homeward._clear_waits(pl.space, tail[:j + 1], f, points, park)
    assert ok.tolist() == [True, False, False]
    assert np.array_equal(points[0], p.samples.base[last_rotation(p)[1], idle_finger(p)])


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_stage_limits_and_the_supports_hold(name: str, degrees: int) -> None:
    """Finite differences of the commanded bases within the stages' limits, every pair of
    supports apart at every sample."""
    assert_within_stages(planned(name, degrees))


def events(p: Plan) -> tuple[bool, Counter[tuple[str, int | None]]]:
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    return tr.outcome.success, Counter((e.kind, e.finger) for e in tr.events)


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_simulator_agrees(name: str, degrees: int) -> None:
    """On a perfect station the plan ends at the target with the same contact events as
    with the finger taken to its park during the stroke."""
    ok, got = events(planned(name, degrees))
    assert ok
    assert got == events(parked(name, degrees))[1]


def test_durations_times_each_segment_as_alone() -> None:
    """`timing.durations` (the candidates timed at once) gives each segment's time from rest
    to rest as `plan_times` gives it for the segment alone: curved strokes, straight moves
    and a stroke touching other fingers, side by side."""
    scene, task = _task("paper_220um", 180)
    segs = planner_module.build_sequence(scene, task).segments
    some = [sg for sg in segs if len(sg.s) > 2][:8]
    alone = [float(plan_times([sg], scene.stages)[0][-1]) for sg in some]
    assert durations(some, scene.stages) == pytest.approx(alone, rel=1e-9, abs=1e-12)
    assert len({sg.phase for sg in some}) >= 3
