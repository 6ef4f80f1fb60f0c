"""`plan(scene, task)`: refuse impossible tasks, build the gait, time it, check it."""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import groupby

import numpy as np
from numpy.typing import NDArray

from microdex.design import rules
from microdex.errors import PlanningError
from microdex.kernels import kernel, numba_loaded
from microdex.mechanics.fibre import scene_fibre_law
from microdex.model import FINGER_COUNT, Scene, Task
from microdex.planning import polygon
from microdex.planning.budgets import check_plan_size, check_task
from microdex.planning.checks import Check
from microdex.planning.margins import stage_error_checks
from microdex.planning.moves import Geometry
from microdex.planning.plan import Phase, Plan, Samples
from microdex.planning.planner import GaitPlan, build_sequence, grasp_force
from microdex.planning.segments import Segment
from microdex.planning.summary import GaitRegrasp, GaitSummary
from microdex.planning.timing import plan_times

Array = NDArray[np.float64]


def plan(scene: Scene, task: Task | None = None) -> Plan:
    """Plan grasp, lift, rotations with regrasps, translation, place, release and retract.

    The task defaults to the scene's `[task]`. Raises PlanningError naming the rule, the
    equation and the numbers when the plan cannot be made or fails one of its checks.
    """
    task = polygon.resolved(scene, task or scene.task)
    scene = replace(scene, task=task)
    if scene.body.shape == "polygon":
        return polygon.plan_polygon(scene, task, _plan_gripped)
    return _plan_gripped(scene, task)


def _plan_gripped(scene: Scene, task: Task) -> Plan:
    """The plan of a body gripped on its edges facing -x and +x (a square, a rectangle, or
    a polygon in its grip frame, polygon.py)."""
    n_grasp = grasp_force(scene, task)  # resolved once: the planner plans with this force
    refuse_impossible(scene, task, n_grasp)
    check_task(scene, task)
    return assembled(scene, task, build_sequence(scene, replace(task, grasp_force=n_grasp)))


def assembled(scene: Scene, task: Task, seq: GaitPlan) -> Plan:
    """Time the built sequence `seq`, check it, and make it a Plan (PlanningError on the
    first failed check)."""
    # a segment that moves no base takes no time and adds no sample (e.g. the pull before
    # the lift without substrate adhesion)
    segments = [seg for i, seg in enumerate(seq.segments)
                if i == 0 or _moves(seg.base)]
    t, base, pose, contact, force, phases, lower = _timed(segments, scene)
    check_plan_size(len(t), float(t[-1]))
    samples = Samples(t, base, pose, contact, force)
    detaching = _detaching_mask(segments)
    checks = _checks(scene, task, seq, samples, phases, detaching)
    for c in checks:
        if not c.ok and not c.warning:
            raise PlanningError(c.rule, c.equation, c.message())
    gait = GaitSummary(seq.pickup,
                       tuple(GaitRegrasp(r.new, r.replaced, r.edge, math.degrees(r.theta))
                             for r in seq.regrasps),
                       tuple(math.degrees(s) for s in seq.steps), seq.grasp_force)
    return Plan(scene, task, tuple(phases), samples, tuple(checks), float(t[-1]), lower, gait)


def _moves(base: Array) -> bool:
    """Whether any base moves (the ends differ, or a sample differs from the first)."""
    return base[0].tolist() != base[-1].tolist() or bool((base != base[0]).any())


def refuse_impossible(scene: Scene, task: Task, n_grasp: float) -> None:
    """Refusals that need no plan: orientation of release, radius (17), yield at the grasp
    force `n_grasp` (13a), travel."""
    mu, f = scene.contact.friction, scene.finger
    width = Geometry.of(scene).width
    if task.release and scene.body.shape != "polygon":  # polygons: polygon.check_rest
        quarter = task.rotation / (math.pi / 2)  # odd quarter turns tumble (planner.py)
        if abs(quarter - round(quarter)) > 1e-6:
            raise PlanningError("release", "", f"release asked at "
                                f"{math.degrees(task.rotation):.6g}°: no edge of the object "
                                "rests on the substrate; release is possible at multiples of "
                                "90°, or set task.release = false")
        if abs(task.translation[1]) > 1e-12:
            raise PlanningError("release", "", f"translation y = {task.translation[1] * 1e6:.4g}"
                                " µm: a released object rests on the substrate (y = 0 µm)")
    step = min(abs(task.rotation), task.max_rotation_step)
    if step > 0:
        limit = rules.rotation_max_without_regrasp(mu, width, f.radius)
        if step > limit:
            r_max = mu * width / (2 * step)
            eq = "(17)" if abs(step - math.pi / 2) < 1e-9 else "(7)"
            raise PlanningError("finger radius", eq, f"finger radius {f.radius * 1e6:.4g} µm "
                                f"exceeds μ·L/(2Δθ) = {r_max * 1e6:.4g} µm for "
                                f"{math.degrees(step):.4g}° steps: the grasp would leave its "
                                "friction cone (6)-(7)")
    peak = math.hypot(n_grasp, scene.substrate_pull_off() / 2)
    law = scene_fibre_law(scene)
    sigma = float(law.root_stress(law.bending(peak)))
    if sigma > f.yield_strength:
        raise PlanningError("grasp force", "(13a)", f"grasp force {peak * 1e6:.4g} µN stresses "
                            f"the fibre to {sigma / 1e9:.3g} GPa, above R_e = "
                            f"{f.yield_strength / 1e9:.3g} GPa")
    reach = max(abs(v) for v in task.translation) + scene.body.circumradius * 4
    if reach > scene.stages.travel / 2:
        raise PlanningError("workspace", "", f"the target needs {reach * 1e3:.4g} mm of travel "
                            f"from the start, beyond the stages' ±{scene.stages.travel / 2e-3:.4g}"
                            " mm")


def _timed(segments: list[Segment], scene: Scene
           ) -> tuple[Array, Array, Array, Array, Array, list[Phase], float]:
    """Concatenate segments on one time axis and merge them into phases."""
    t, lower = plan_times(segments, scene.stages)
    parts = [(seg, slice(1, None) if i > 0 else slice(None)) for i, seg in enumerate(segments)]
    ends = t[np.cumsum([len(seg.s) - (i > 0) for i, seg in enumerate(segments)]) - 1].tolist()
    base = np.concatenate([s.base[k] for s, k in parts])
    pose = np.concatenate([s.pose[k] for s, k in parts])
    contact = np.concatenate([s.contact[k] for s, k in parts])
    force = np.concatenate([s.force[k] for s, k in parts])
    phases: list[Phase] = []
    start = 0.0
    for name, group in groupby(zip(segments, ends, strict=True), key=lambda x: x[0].phase):
        run = list(group)  # consecutive segments of one phase: one Phase
        end = run[-1][1]
        fingers = run[0][0].fingers if len(run) == 1 else \
            tuple(sorted(set().union(*(seg.fingers for seg, _ in run))))
        phases.append(Phase(name, start, end, fingers))
        start = end
    return t, base, pose, contact, force, phases, lower


def _detaching_mask(segments: list[Segment]) -> Array:
    """Whether each finger is being pulled off at each of the plan's samples (each
    segment's first sample dropped after the first segment, as `_timed` keeps them)."""
    kept = [len(seg.s) - (1 if i else 0) for i, seg in enumerate(segments)]
    mask = np.zeros((sum(kept), FINGER_COUNT), dtype=bool)
    start = 0
    for seg, n in zip(segments, kept, strict=True):
        for f in seg.detaching:
            mask[start:start + n, f - 1] = True
        start += n
    return mask


def _in(phases: list[Phase], t: Array, names: tuple[str, ...]) -> Array:
    """Whether each sample lies in a phase named in `names`, its ends included (`t` never
    decreases: each phase's samples are one run, found by bisection)."""
    mask = np.zeros(len(t), dtype=bool)
    for p in phases:
        if p.name in names:
            mask[t.searchsorted(p.t_start, "left"):t.searchsorted(p.t_end, "right")] = True
    return mask


def _checks(scene: Scene, task: Task, seq: GaitPlan, s: Samples, phases: list[Phase],
            detaching: Array) -> list[Check]:
    """Every stability and safety rule along the plan, worst sample first."""
    mu, f = scene.contact.friction, scene.finger
    width = Geometry.of(scene).width
    pull_off = scene.substrate_pull_off()
    turn = np.cos(s.object_pose[:, 2]), np.sin(s.object_pose[:, 2])
    fmag, normal, tangential, touching, cone = contact_loads(
        s, turn, detaching, scene.contact.finger_pull_off)
    peak = float(fmag.max())
    law = scene_fibre_law(scene)
    held_mask = _in(phases, s.t, ("rotate", "regrasp", "translate"))
    rot = _in(phases, s.t, ("rotate",))
    reg = _in(phases, s.t, ("regrasp",))
    drift = [rules.rolling_offset_ratio(yl, yr, f.radius, step, width)
             for (yl, yr), step in zip(seq.first_contacts, seq.steps, strict=True)]
    corners = _lowest_corner(scene, s, *turn)
    # as the plan file is checked on load: within the travel about mid-travel (the work
    # frame's origin) and from the first sample
    excursion = max(np.abs(s.base).max(), np.abs(s.base - s.base[0][None]).max())
    checks = [
        Check("grasp normal force", "(2)", seq.grasp_force, pull_off / (2 * mu), "N", False),
        Check("grasping force", "(3)", math.hypot(seq.grasp_force, pull_off / 2),
              rules.grasp_force_min(pull_off, mu), "N", False),
        Check("rotation friction cone", "(5)", float(cone[rot].max(initial=0.0)), mu),
        Check("rolling offset", "(6)", max(drift, default=0.0), mu),
        Check("rotation per grasp", "(7)", max((abs(x) for x in seq.steps), default=0.0),
              rules.rotation_max_without_regrasp(mu, width, f.radius), "rad"),
        Check("regrasp feasibility", "(8)", f.radius, width * mu, "m"),
        Check("regrasp friction cone", "(5)", float(cone[reg].max(initial=0.0)), mu),
        Check("regrasp force peak below F_grasping", "IV.D",
              float(fmag[reg].max(initial=0.0)), seq.grasp_force, "N"),
        Check("fibre stress", "(13a)", float(law.root_stress(law.bending(peak))),
              f.yield_strength, "Pa"),
        Check("bending", "(13b)", float(law.bending(peak)),
              (float(scene.body.edge_lengths.min()) if scene.body.shape == "polygon"
               else width) / 2, "m"),  # a polygon's fibre may touch its shortest edge
        Check("support clearance", "", seq.support_gap, 0.0, "m", False),
        Check("stage travel", "", float(excursion), scene.stages.travel / 2, "m"),
    ]
    if held_mask.any():  # the object is lifted and held (turned or carried)
        checks.append(Check("substrate clearance", "", float(corners[held_mask].min())
                            - scene.substrate.level, 0.0, "m", False))
    checks += seq.extra_checks
    grip_margin = (mu * normal[rot] - np.abs(tangential[rot]))[touching[rot]]
    checks += stage_error_checks(scene, seq.grasp_force, task.rotation_force,
                                 grip_margin if rot.any() else None, bool(seq.regrasps),
                                 seq.support_gap)
    if seq.regrasps:
        r_worst = float(cone[rot].max(initial=0.0))
        grip = task.rotation_force
        if task.simultaneous_hand_over:  # the grip dips while the new fibre takes its share
            grip = min(grip, _least_regrasp_grip(fmag, touching, reg))
        checks.append(Check("regrasp pull-off disturbance", "(5)", scene.contact.finger_pull_off,
                            grip * (1 - r_worst / mu), "N"))
    return checks


def contact_loads(s: Samples, turn: tuple[Array, Array], detaching: Array, pull_off: float
                  ) -> tuple[Array, Array, Array, Array, Array]:
    """Each finger's force magnitude |F|, its normal and tangential parts N and T on its
    edge (`_split`), whether it touches, and its friction-cone ratio |T| / (N + A), the
    pull-off A counting only for a finger being detached (paper II.C), 0 where it does not
    touch or is not pressed: each (n, 3). `turn`: cos and sin of the object's angle at each
    sample. Compiled (fast_loads.py, the same numbers) where numba is loaded."""
    if numba_loaded():
        return tuple(kernel("microdex.planning.fast_loads", "contact_loads")(
            s.contact_point, s.force, s.object_pose, *turn, detaching, pull_off))
    # x and y, finger by sample (contiguous rows: the long loops run along them)
    contact_rows, force_rows = (np.ascontiguousarray(a.transpose(2, 1, 0))
                                for a in (s.contact_point, s.force))
    fmag = np.hypot(*force_rows).T
    normal, tangential = _split(s.object_pose, contact_rows, force_rows, *turn)
    touching = np.isfinite(s.contact_point[..., 0])
    load = normal + np.where(detaching, pull_off, 0.0)
    cone = np.where(touching & (load > 0), np.abs(tangential) / np.maximum(load, 1e-30), 0)
    return fmag, normal, tangential, touching, cone


def _least_regrasp_grip(fmag: Array, touching: Array, reg: Array) -> float:
    """The least grip over the regrasps' samples held by two fingers or more: at each, the
    largest finger force (the finger alone on its edge carries the others' sum)."""
    held = reg & (touching.sum(axis=1) >= 2)
    return float(fmag[held].max(axis=1).min(initial=np.inf))


def _split(pose: Array, contact: Array, force: Array, cos: Array, sin: Array
           ) -> tuple[Array, Array]:
    """Normal and tangential intended force at each contact (object-frame edge normals);
    `contact` and `force` (2, 3, n): x and y, finger by sample; `cos` and `sin` of the
    object's angle at each sample. Computed finger by sample (long inner loops), returned
    sample by finger."""
    (px, py), (fxw, fyw) = contact, force
    x_obj = cos * (px - pose[:, 0]) + sin * (py - pose[:, 1])
    fx = cos * fxw + sin * fyw
    fy = -sin * fxw + cos * fyw
    side = np.sign(x_obj)  # left edge -1, right edge +1: outward normal; 0 where free
    side[np.isnan(side)] = 0.0
    return (-side * fx).T, fy.T


def _lowest_corner(scene: Scene, s: Samples, c: Array, sn: Array) -> Array:
    """The height of the object's lowest corner at each sample (c, sn: cos, sin of its
    angle), (11)."""
    v = scene.body.points
    return np.asarray((s.object_pose[:, 1] + sn * v[:, 0, None] + c * v[:, 1, None]).min(axis=0))
