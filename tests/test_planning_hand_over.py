"""`[task] simultaneous_hand_over`: in a regrasp the free finger loads while the replaced
finger unloads, in one move (planning/hand_over.py, (iii) of docs/planner.md). Judged on the
assembled plan's samples by plain arithmetic here (force and torque balance, the friction
cones (5), eq. (1) from the beam formula), closed forms of the staying finger's force in the
springs' equilibrium (20) and of the rest-to-rest time law, the supports' separation and the
simulator, against the same plan without the option."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from functools import lru_cache

import numpy as np
import pytest
from test_sim_sequences import EXAMPLES

from microdex.errors import PlanningError
from microdex.io import load_scene
from microdex.mechanics.supports import support_gaps
from microdex.model import Pose
from microdex.planning import HeldState, plan, plan_from_held
from microdex.planning.plan import Plan
from microdex.planning.timing import TRACKING_SHARE
from microdex.sim import Perturbation, simulate_plan

CASES = [("paper_220um", 180), ("paper_220um", 720), ("su8_400um", 180)]
ALL_THREE = [("paper_220um", 180), ("su8_400um", 180)]
"""Also planned with `overlap_free_moves` and `relax_while_rising`."""


@lru_cache(maxsize=16)
def planned(name: str, degrees: int, together: bool, others: bool = False) -> Plan:
    scene = load_scene(EXAMPLES / f"{name}.toml")
    task = dataclasses.replace(scene.task, rotation=math.radians(degrees),
                               simultaneous_hand_over=together, overlap_free_moves=others,
                               relax_while_rising=others)
    return plan(scene, task)


def stiffness(p: Plan) -> float:
    f = p.scene.finger
    return 3 * f.young_modulus * (math.pi * f.radius**4 / 4) / f.length**3  # eq. (1)


def hand_overs(p: Plan) -> list[np.ndarray]:
    """For each regrasp in turn, the first later run of regrasp samples at which its new
    finger and the one it replaces both move and the new one comes into contact (with the
    sample before): the simultaneous hand-overs; none in a sequential one (the landing
    moves the new finger alone)."""
    s = p.samples
    moved = (np.diff(s.base, axis=0) != 0).any(axis=2)  # (n - 1, 3)
    on = np.isfinite(s.contact_point[..., 0])
    inside = np.zeros(len(s.t) - 1, dtype=bool)
    for ph in p.phases:
        if ph.name == "regrasp":
            inside |= (s.t[1:] > ph.t_start) & (s.t[1:] <= ph.t_end)
    out, after = [], 0
    for r in p.gait.regrasps:
        new, old = r.new - 1, r.replaces - 1
        steps = np.flatnonzero(inside & moved[:, new] & moved[:, old]) + 1
        steps = steps[steps > after]
        runs = np.split(steps, np.flatnonzero(np.diff(steps) > 1) + 1) if len(steps) else []
        for run in runs:
            if not on[run[0] - 1, new] and on[run[-1], new]:
                out.append(np.concatenate(([run[0] - 1], run)))
                after = int(run[-1])
                break
    return out


def normal_tangential(p: Plan, i: int, f: int) -> tuple[float, float]:
    """N (pushing in) and T of finger f's intended force at sample i: the contact's edge
    (left or right in the object frame) gives the outward normal."""
    s = p.samples
    x, y, th = s.object_pose[i]
    c, sn = math.cos(th), math.sin(th)
    d = s.contact_point[i, f] - (x, y)
    side = math.copysign(1.0, c * d[0] + sn * d[1])
    n = np.array([side * c, side * sn])
    force = s.force[i, f]
    return float(-force @ n), float(force @ np.array([-n[1], n[0]]))


@pytest.mark.parametrize("name,degrees,others", [(*c, False) for c in CASES]
                         + [(*c, True) for c in ALL_THREE])
def test_one_move_keeps_balance_and_the_cones_at_every_sample(name: str, degrees: int,
                                                              others: bool) -> None:
    """At every sample of each hand-over: the springs' forces balance and so do their
    torques about the centre (eq. (20) linearised: to 1e-3 of the forces); every touching
    fibre is inside its cone (5), |T| <= mu N with N > 0, the replaced one |T| <= mu (N + A_fo)
    (its pull-off counted, as the planner's checks count it); each force is k (B - F), eq. (1)
    with k from the beam formula, the tip F a fibre radius out from the contact along the
    edge's normal; each contact stays on one material point of the object while it touches
    (sticking: no slip); and the new and the replaced fibre touch exactly where their bases
    are pressed past their tips' place on the edge of the object at its intended pose."""
    p = planned(name, degrees, True, others)
    runs = hand_overs(p)
    assert len(runs) == len(p.gait.regrasps) >= 1
    assert not hand_overs(planned(name, degrees, False, others))
    s, mu = p.samples, p.scene.contact.friction
    a_fo, k, r_d = p.scene.contact.finger_pull_off, stiffness(p), p.scene.finger.radius
    for run, r in zip(runs, p.gait.regrasps, strict=True):
        on = np.isfinite(s.contact_point[run, :, 0])
        new, old = r.new - 1, r.replaces - 1
        assert not on[0, new] and on[-1, new] and on[0, old] and not on[-1, old]
        assert on.sum(axis=1).min() == 2 and on.sum(axis=1).max() == 3
        # the new fibre touches before the replaced one leaves: never one finger alone
        assert np.flatnonzero(on[:, new])[0] < np.flatnonzero(~on[:, old])[0]
        scale = float(np.abs(s.force[run]).max())
        for j, i in enumerate(run):
            f = s.force[i]
            assert np.abs(f.sum(axis=0)).max() < 1e-3 * scale
            arm = np.nan_to_num(s.contact_point[i] - s.object_pose[i, :2])
            torque = (arm[:, 0] * f[:, 1] - arm[:, 1] * f[:, 0]).sum()
            assert abs(torque) < 1e-3 * scale * p.scene.body.edge_lengths[0]
            for finger in np.flatnonzero(on[j]):
                n_force, t_force = normal_tangential(p, i, finger)
                credit = a_fo if finger == old else 0.0
                assert n_force > 0
                assert abs(t_force) <= mu * (n_force + credit)
                x, y, th = s.object_pose[i]
                outward = s.contact_point[i, finger] - (x, y)
                c, sn = math.cos(th), math.sin(th)
                side = math.copysign(1.0, c * outward[0] + sn * outward[1])
                tip = s.contact_point[i, finger] + r_d * side * np.array([c, sn])
                np.testing.assert_allclose(f[finger], k * (s.base[i, finger] - tip),
                                           rtol=0, atol=1e-9 * scale)
        x, y, th = s.object_pose[run].T
        for finger, side in ((new, -1.0 if r.edge == "left" else 1.0), (old, None)):
            d = s.base[run, finger] - np.column_stack([x, y])
            x_obj = np.cos(th) * d[:, 0] + np.sin(th) * d[:, 1]
            side = side if side is not None else float(np.sign(x_obj[0]))
            pressed = p.scene.body.edge_lengths[0] / 2 + r_d - side * x_obj
            np.testing.assert_array_equal(on[:, finger], pressed > 0)
        for finger in range(3):
            touching = run[on[:, finger]]
            x, y, th = s.object_pose[touching].T
            d = s.contact_point[touching, finger] - np.column_stack([x, y])
            along = -np.sin(th) * d[:, 0] + np.cos(th) * d[:, 1]  # y in the object frame
            assert np.ptp(along) < 1e-12


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_staying_finger_never_peaks_at_four_thirds_f_r(name: str, degrees: int) -> None:
    """Three sticking springs of stiffness k along the grasp line, eq. (20) in one dimension:
    the staying finger carries k (p_new + p_old + 2 p_stay) / 3 for base penetrations p.
    Sequentially the new fibre lands to F_r/k with the other two at F_r/k: 4/3 F_r (the
    planner's peak, §IV.D). In one move p_new + p_old stays F_r/k - gap (the new base comes
    from one clearance short, the old one goes back to one clearance off), so while three
    touch the staying finger carries F_r - k gap/3, and two carry at most F_r: the peak is
    F_r, a quarter below the sequential one."""
    p, ref = planned(name, degrees, True), planned(name, degrees, False)
    f_r, k, gap = p.task.rotation_force, stiffness(p), p.scene.station.clearance
    three = 0
    for q, together in ((ref, False), (p, True)):
        s = q.samples
        all_on = np.isfinite(s.contact_point[..., 0]).all(axis=1)
        starts = np.flatnonzero(all_on & ~np.roll(all_on, 1))
        for first in starts:
            run = first + np.flatnonzero(np.cumprod(all_on[first:]))
            stay = staying(q, int(first))
            force = np.hypot(*s.force[run, stay].T)
            if together:
                assert force == pytest.approx(f_r - k * gap / 3, rel=1e-2)
            else:
                assert force.max() == pytest.approx(4 / 3 * f_r, rel=2e-3)
            three += 1
    assert three == 2 * len(p.gait.regrasps)
    s = p.samples
    for run, r in zip(hand_overs(p), p.gait.regrasps, strict=True):
        stay = ({1, 2, 3} - {r.new, r.replaces}).pop() - 1
        peak = float(np.hypot(*s.force[run, stay].T).max())
        assert peak == pytest.approx(f_r, rel=1e-3)
        assert peak < 4 / 3 * f_r
    check = next(c for c in p.checks if c.rule == "regrasp force peak below F_grasping")
    assert check.ok and check.value < 4 / 3 * f_r
    ref_check = next(c for c in ref.checks if c.rule == "regrasp force peak below F_grasping")
    assert ref_check.value == pytest.approx(4 / 3 * f_r, rel=2e-3)


def staying(p: Plan, i: int) -> int:
    """The finger alone on its edge at sample i, three touching (object-frame x signs)."""
    s = p.samples
    x, y, th = s.object_pose[i]
    d = s.contact_point[i] - (x, y)
    sides = np.sign(math.cos(th) * d[:, 0] + math.sin(th) * d[:, 1])
    return int(next(f for f in range(3) if (sides == sides[f]).sum() == 1))


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_turns_are_the_sequential_plans(name: str, degrees: int) -> None:
    """The fibre touches at the contact the sequential plan lands it on and the move ends
    with the object back at its pose, so every rotation's bases and intended poses are the
    sequential plan's (to 1e-12 m and rad)."""
    p, ref = planned(name, degrees, True), planned(name, degrees, False)
    turns = [[ph for ph in q.phases if ph.name == "rotate"] for q in (p, ref)]
    assert len(turns[0]) == len(turns[1]) == len(p.gait.rotation_steps_deg)
    for a, b in zip(*turns, strict=True):
        sa, sb = (q.samples for q in (p, ref))
        ma = (sa.t >= a.t_start) & (sa.t <= a.t_end)
        mb = (sb.t >= b.t_start) & (sb.t <= b.t_end)
        np.testing.assert_allclose(sa.base[ma], sb.base[mb], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sa.object_pose[ma], sb.object_pose[mb], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name,degrees", CASES)
def test_one_rest_to_rest_move_is_saved_per_regrasp(name: str, degrees: int) -> None:
    """Each landing and each leaving moves a base by gap + F_r/k along the grasp line
    (nearly an axis at these angles): in one move the plan saves one rest-to-rest time
    2 sqrt(d / a) per regrasp (d <= v^2/a), at the time law's acceleration share."""
    p, ref = planned(name, degrees, True), planned(name, degrees, False)
    assert p.gait.pickup == ref.gait.pickup and p.gait.regrasps == ref.gait.regrasps
    d = p.scene.station.clearance + p.task.rotation_force / stiffness(p)
    a = TRACKING_SHARE * p.scene.stages.acceleration
    assert d <= p.scene.stages.velocity**2 / a
    saved = len(p.gait.regrasps) * 2 * math.sqrt(d / a)
    assert ref.execution_time_s - p.execution_time_s == pytest.approx(saved, rel=2e-2)
    assert all(c.ok or c.warning for c in p.checks)


@pytest.mark.parametrize("name,degrees,others", [(*c, False) for c in CASES]
                         + [(*c, True) for c in ALL_THREE])
def test_the_supports_stay_apart_at_every_sample(name: str, degrees: int, others: bool) -> None:
    p = planned(name, degrees, True, others)
    gaps = support_gaps(p.scene.station, p.samples.base)
    assert np.min(gaps) > 0


@pytest.mark.parametrize("name,degrees,others", [(*c, False) for c in CASES]
                         + [(*c, True) for c in ALL_THREE])
def test_the_simulator_ends_at_the_target_with_the_same_contacts(name: str, degrees: int,
                                                                 others: bool) -> None:
    """Without noise and, at 180°, with the stages' noise (sigma = repeatability / 4, seeds
    0-2): the object ends at the target within 1 µm and 0.1°, the contacts made and lost by
    each finger those of the plan without the option. (At 720° with noise the default plan
    itself ends beyond 1 µm for seeds 1, 3 and 4 of 0-5, the option for seed 1: measured,
    docs/planner.md.) With the other two options too, against the plan with them alone."""
    p, ref = planned(name, degrees, True, others), planned(name, degrees, False, others)
    tol = {"position_tol": 1e-6, "angle_tol": math.radians(0.1)}
    noise = Perturbation(stage_noise=p.scene.stages.sigma)

    def contacts(tr: object) -> Counter[tuple[str, int | None]]:
        return Counter((e.kind, e.finger) for e in tr.events  # type: ignore[attr-defined]
                       if e.kind in ("contact_made", "contact_lost"))

    for seed in (None, 0, 1, 2) if degrees == 180 else (None,):
        pert = None if seed is None else noise
        tr = simulate_plan(p, perturb=pert, seed=seed, **tol)
        assert tr.outcome.success, (seed, tr.outcome)
        base = simulate_plan(ref, perturb=pert, seed=seed, **tol)
        assert contacts(tr) == contacts(base), seed


def test_a_grip_too_weak_to_wait_for_the_landing_is_refused_with_its_numbers() -> None:
    """Before the new fibre touches, the replaced one and its partner alone hold, in series:
    the object moves back with the unloading, and in one dimension the new fibre touches
    when the grip has fallen to F_r - k gap/3 (k gap/3 = 45.3 µN on paper_220). At
    F_r = 40 µN the grip is lost first (the object would drop): refused, naming the rule; at
    60 µN the fibre lands but the grip left, about 15 µN, cannot take the replaced fibre's
    20 µN pull-off (the disturbance check, below); at 80 µN planned, its least grip
    F_r - k gap/3."""
    scene = load_scene(EXAMPLES / "paper_220um.toml")
    k, gap = stiffness(planned("paper_220um", 180, True)), scene.station.clearance
    assert k * gap / 3 == pytest.approx(45.26e-6, rel=1e-3)
    task = dataclasses.replace(scene.task, rotation=math.pi, simultaneous_hand_over=True)
    with pytest.raises(PlanningError, match=r"hand-over \(20\): finger 3's bending falls to "
                       r"-0\.\d+ µm before finger 1 touches.*45\.26 µN"):
        plan(scene, dataclasses.replace(task, rotation_force=40e-6))
    with pytest.raises(PlanningError, match=r"regrasp pull-off disturbance \(5\): 20 µN "
                       r"exceeds the limit 1\d\.\d+ µN"):
        plan(scene, dataclasses.replace(task, rotation_force=60e-6))
    p = plan(scene, dataclasses.replace(task, rotation_force=80e-6))
    run = hand_overs(p)[0]
    stay = 1  # finger 2 stays (the paper's gait: 1 takes over from 3)
    assert p.gait.regrasps[0].new == 1 and p.gait.regrasps[0].replaces == 3
    grip = np.hypot(*p.samples.force[run, stay].T)
    assert grip.min() == pytest.approx(80e-6 - k * gap / 3, rel=2e-2)


def test_the_pull_off_disturbance_is_judged_at_the_least_grip_of_the_hand_over() -> None:
    """When the replaced fibre lets go it pulls by A_fo; the new pair then grips with the
    staying finger's F_r - k gap/3 (closed form above), not F_r: the check's limit is that
    grip times (1 - r/mu), r the rotations' worst cone ratio, as the planner's check is
    for F_r sequentially."""
    p, ref = planned("paper_220um", 180, True), planned("paper_220um", 180, False)
    k, gap, f_r = stiffness(p), p.scene.station.clearance, p.task.rotation_force
    mu = p.scene.contact.friction
    r_worst = next(c for c in ref.checks if c.rule == "rotation friction cone").value
    check = next(c for c in p.checks if c.rule == "regrasp pull-off disturbance")
    seq = next(c for c in ref.checks if c.rule == "regrasp pull-off disturbance")
    assert seq.limit == pytest.approx(f_r * (1 - r_worst / mu), rel=1e-12)
    assert check.limit == pytest.approx((f_r - k * gap / 3) * (1 - r_worst / mu), rel=1e-2)
    assert check.ok and check.limit < seq.limit


def test_plan_from_held_keeps_the_option() -> None:
    """From the state the option's plan of paper_220 reaches after its lift, `plan_from_held`
    with the same task gives the rest of that plan: its one-move hand-over included."""
    p = planned("paper_220um", 180, True)
    s = p.samples
    lift_end = next(ph.t_end for ph in p.phases if ph.name == "lift")
    j = int(np.searchsorted(s.t, lift_end - 1e-12))
    pose = Pose(*s.object_pose[j])
    local = pose.to_object(s.contact_point[j])
    left, right = sorted((i for i in range(3) if np.isfinite(s.contact_point[j, i, 0])),
                         key=lambda i: local[i, 0])
    held = HeldState(pose, left + 1, right + 1, float(local[left, 1]), float(local[right, 1]),
                     s.base[j].copy())
    q = plan_from_held(p.scene, p.task, held)
    assert q.samples.base.shape == s.base[j:].shape
    assert np.abs(q.samples.base - s.base[j:]).max() < 1e-15
    assert len(hand_overs(q)) == 1
