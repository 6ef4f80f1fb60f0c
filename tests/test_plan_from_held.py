"""`plan_from_held`: the rest of a plan from a held state. From a state the nominal plan
reaches, it is the rest of the nominal plan; from a state off by 1° and 3 µm (the object
truly there: a first plan took it there, its end measured on the simulator), the simulator
on the first plan's bases followed by the new ones ends on the task's target."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from microdex.errors import InputError, PlanningError
from microdex.mechanics import stiffness
from microdex.model import Pose, Scene
from microdex.planning import HeldState, Plan, gripped_at_rotation_force, plan, plan_from_held
from microdex.sim import simulate_bases
from microdex.sim.adapter import task_target
from microdex.sim.outcome import POSITION_TOL


def _end(p: Plan, name: str, k: int = 0) -> int:
    """The sample index at the end of the k-th phase `name` of `p`."""
    ends = [ph.t_end for ph in p.phases if ph.name == name]
    return int(np.searchsorted(p.samples.t, ends[k] - 1e-12))


def _held_at(p: Plan, j: int, pose: Pose | None = None, tips: np.ndarray | None = None
             ) -> HeldState:
    """The held state at sample j of `p`: the plan's own pose and contacts, or a measured
    pose and tips; the fingers in contact, the left one the one at negative object x."""
    pose = pose or Pose(*p.samples.object_pose[j])
    points = p.samples.contact_point[j] if tips is None else tips
    local = pose.to_object(points)
    pair = [i for i in range(3) if np.isfinite(p.samples.contact_point[j, i, 0])]
    left, right = sorted(pair, key=lambda i: local[i, 0])
    return HeldState(pose, left + 1, right + 1, float(local[left, 1]), float(local[right, 1]),
                     p.samples.base[j].copy())


@pytest.mark.parametrize(("phase", "k"), [("lift", 0), ("rotate", 0), ("rotate", 1)])
def test_from_a_nominal_state_it_is_the_rest_of_the_nominal_plan(
        paper_220: Scene, paper_220_plan: Plan, phase: str, k: int) -> None:
    p = paper_220_plan
    j = _end(p, phase, k)
    q = plan_from_held(paper_220, None, _held_at(p, j))
    done = [r for r in p.gait.regrasps if r.theta_deg < math.degrees(p.samples.object_pose[j, 2])
            - 1e-6]
    assert q.gait.regrasps == p.gait.regrasps[len(done):]
    assert [ph.name for ph in q.phases] == [ph.name for ph in p.phases
                                            if ph.t_start >= p.samples.t[j] - 1e-12]
    assert q.samples.base.shape == p.samples.base[j:].shape
    assert np.abs(q.samples.base - p.samples.base[j:]).max() < 1e-15
    assert np.abs(q.samples.t - (p.samples.t[j:] - p.samples.t[j])).max() < 1e-6
    assert np.abs(q.samples.object_pose[-1] - task_target(paper_220).as_array()).max() < 1e-9


@pytest.mark.parametrize("extra_deg", [1.0, -1.0])
def test_from_a_state_off_by_a_degree_and_3um_the_simulator_ends_on_target(
        paper_220: Scene, extra_deg: float) -> None:
    first = replace(paper_220.task, rotation=math.radians(90 + extra_deg),
                    translation=(3e-6, 0.0), release=False)
    a = plan(replace(paper_220, task=first))
    before = simulate_bases(a.samples.t, a.samples.base, paper_220, require_resting=False)
    assert before.outcome.success
    pose = Pose(*before.obj_pose[-1])
    assert pose.theta == pytest.approx(math.radians(90 + extra_deg), abs=1e-6)
    assert pose.x - paper_220.initial_pose.x == pytest.approx(3e-6, abs=1e-9)
    q = plan_from_held(paper_220, None, _held_at(a, len(a.samples.t) - 1, pose,
                                                 before.tip[-1]))
    target = task_target(paper_220)
    assert np.abs(q.samples.object_pose[-1] - target.as_array()).max() < 1e-9
    assert sum(q.gait.rotation_steps_deg) == pytest.approx(90 - extra_deg, abs=1e-4)
    t = np.concatenate([a.samples.t, a.samples.t[-1] + q.samples.t[1:]])
    base = np.concatenate([a.samples.base, q.samples.base[1:]])
    after = simulate_bases(t, base, paper_220, target_pose=target, supports="station")
    assert after.outcome.success, after.describe()
    assert float(np.hypot(*(after.obj_pose[-1, :2] - [target.x, target.y]))) < POSITION_TOL


def test_a_grip_at_another_squeeze_settles_to_the_rotation_force_first(
        paper_220: Scene) -> None:
    first = replace(paper_220.task, rotation=math.radians(90), release=False,
                    rotation_force=0.8 * paper_220.task.rotation_force)
    a = plan(replace(paper_220, task=first))
    before = simulate_bases(a.samples.t, a.samples.base, paper_220, require_resting=False)
    pose = Pose(*before.obj_pose[-1])
    q = plan_from_held(paper_220, None, _held_at(a, len(a.samples.t) - 1, pose,
                                                 before.tip[-1]))
    assert q.phases[0].name == "lift"  # the squeeze change a nominal lift ends with
    assert np.array_equal(q.samples.base[0], a.samples.base[-1])
    j = _end(q, "lift")
    force = np.linalg.norm(q.samples.force[j], axis=1)
    assert force[[i - 1 for i in q.phases[0].fingers]] == pytest.approx(
        paper_220.task.rotation_force, rel=1e-6)
    t = np.concatenate([a.samples.t, a.samples.t[-1] + q.samples.t[1:]])
    base = np.concatenate([a.samples.base, q.samples.base[1:]])
    target = task_target(paper_220)
    after = simulate_bases(t, base, paper_220, target_pose=target, supports="station")
    assert after.outcome.success, after.describe()


def test_bad_held_states_are_refused_in_one_line(paper_220: Scene,
                                                 paper_220_plan: Plan) -> None:
    p = paper_220_plan
    good = _held_at(p, _end(p, "lift"))
    left = good.left - 1
    pulled = good.bases.copy()
    pulled[left, 0] -= 40e-6  # the left base 40 µm out: beyond its 25 µm bending
    low = Pose(good.pose.x, paper_220.initial_pose.y - 1e-6, good.pose.theta)
    cases = [
        (replace(good, bases=pulled), f"held.bases[{left}]", "does not hold"),
        (replace(good, right=good.left), "held.left, held.right", "two different fingers"),
        (replace(good, left=4), "held.left, held.right", "among 1-3"),
        (replace(good, pose=low), "held.pose", "not above the substrate"),
        (replace(good, y_left=200e-6), "held.y_left", "on the gripped edge"),
        (replace(good, bases=good.bases[:2]), "held.bases", "3 finite"),
    ]
    for held, field, rule in cases:
        with pytest.raises(InputError) as e:
            plan_from_held(paper_220, None, held)
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith(field) and rule in msg, msg


def test_a_polygon_is_refused(examples_dir) -> None:
    from microdex.io import load_scene

    scene = load_scene(examples_dir / "hexagon_120um.toml")
    held = HeldState(Pose(0.0, 200e-6, 0.0), 1, 2, 0.0, 0.0, np.zeros((3, 2)))
    with pytest.raises(PlanningError, match="held start"):
        plan_from_held(scene, None, held)


def test_gripped_at_the_rotation_force_starts_without_a_settle(paper_220: Scene) -> None:
    first = replace(paper_220.task, rotation=math.radians(90), release=False,
                    rotation_force=0.8 * paper_220.task.rotation_force)
    a = plan(replace(paper_220, task=first))
    held = _held_at(a, len(a.samples.t) - 1)
    gripped = gripped_at_rotation_force(paper_220, None, held)
    idle = 6 - held.left - held.right - 1
    assert np.array_equal(gripped.bases[idle], held.bases[idle])
    # the 0.8 F_r squeeze raised to F_r: each holding base 0.2 F_r / k further in, (1)
    f_r = paper_220.task.rotation_force
    assert np.linalg.norm(a.samples.force[-1, held.left - 1]) == pytest.approx(0.8 * f_r)
    moved = np.linalg.norm(gripped.bases - held.bases, axis=1)[[held.left - 1, held.right - 1]]
    assert moved == pytest.approx(0.2 * f_r / stiffness(paper_220.finger), rel=0.02)
    q = plan_from_held(paper_220, None, gripped)
    assert q.phases[0].name != "lift"
    force = np.linalg.norm(q.samples.force[0], axis=1)
    assert force[[held.left - 1, held.right - 1]] == pytest.approx(
        f_r, rel=1e-6)


def test_a_held_task_ends_at_the_carry_pose(paper_220: Scene) -> None:
    """Without release the target is the carry pose: the lift raises the centre to one
    circumradius and one clearance above the substrate, then `translation`; from a held
    state 2 µm and 0.5° off, the re-plan ends there."""
    task = replace(paper_220.task, release=False, translation=(50e-6, 20e-6))
    scene = replace(paper_220, task=task)
    a = plan(scene)
    j = _end(a, "lift")
    held = _held_at(a, j)
    off = Pose(held.pose.x + 2e-6, held.pose.y, held.pose.theta + math.radians(0.5))
    q = plan_from_held(scene, None, replace(held, pose=off))
    p0, body = paper_220.initial_pose, paper_220.body
    carry = (p0.x + 50e-6, paper_220.substrate.level + body.circumradius
             + paper_220.station.clearance + 20e-6, p0.theta + task.rotation)
    assert np.abs(q.samples.object_pose[-1] - carry).max() < 1e-9
    assert np.abs(a.samples.object_pose[-1] - carry).max() < 1e-9
