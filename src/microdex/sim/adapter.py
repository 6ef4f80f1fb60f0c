"""Simulate a plan: read only its commanded bases and scene (duck-typed); its phases are
passed through to the trace for display, never judged.

The planner's intended object pose, contacts and forces are never read: the target is the
scene's task (initial pose moved by `task.translation`, turned by `task.rotation`). No slip
is allowed by name: slips are judged by the physics (`outcome.is_failure`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from microdex.errors import InputError
from microdex.model import Pose, Scene
from microdex.sim.perturb import Perturbation
from microdex.sim.simulate import _phase_dict, simulate_bases
from microdex.sim.trace import Trace


class _Samples(Protocol):
    t: Any
    base: Any


class PlanLike(Protocol):
    """What `simulate_plan` reads of a plan: `scene`, `samples.t`, `samples.base`, `phases`."""

    scene: Scene
    samples: _Samples
    phases: Sequence[Any]


def task_target(scene: Scene) -> Pose:
    """Where the task wants the object: the initial pose moved by `task.translation` and
    turned by `task.rotation`, resting on the substrate on its lowest edge at that angle (a
    rectangle turned by 90° stands higher)."""
    p0 = scene.initial_pose
    dx, dy = scene.task.translation
    theta = p0.theta + scene.task.rotation
    lowest = scene.body.lowest_y(Pose(theta=theta))
    rise = scene.substrate.level - lowest - p0.y
    return Pose(p0.x + dx, p0.y + dy + rise, theta)


def simulate_plan(
    plan: PlanLike,
    scene: Scene | None = None,
    *,
    perturb: Perturbation | None = None,
    seed: int | None = None,
    supports: Any = "station",
    **options: Any,
) -> Trace:
    """Simulate a plan's commanded bases on `scene` (default: the plan's own scene).

    Slips are judged by the physical rule of `outcome.is_failure` (the verdict follows from
    the physics, not from the phases' names);
    the target is `task_target`; supports default to the station's triangles; the bases
    of any plan are taken as commands and checked against the stages' speed and
    acceleration (`check_stage_limits="measured"` for measured bases, such as a twin's).
    Other options go to `simulate_bases`.
    """
    sc = scene if scene is not None else plan.scene
    phases = [_phase_dict(p) for p in plan.phases]
    release = bool(getattr(sc.task, "release", True))
    options.setdefault("target_pose", task_target(sc) if release else None)
    options.setdefault("require_resting", release)
    options.setdefault("check_stage_limits", "commanded")
    return simulate_bases(plan.samples.t, plan.samples.base, sc, phases=phases,
                          perturb=perturb, seed=seed, supports=supports, **options)





def simulate(
    plan_or_bases: Any,
    scene: Scene | None = None,
    *,
    perturb: Perturbation | None = None,
    seed: int | None = None,
    **options: Any,
) -> Trace:
    """Simulate a plan (anything with `scene`, `samples.t`, `samples.base`, `phases`) or a
    `(t, base)` pair on `scene`. See `simulate_plan` and `simulate_bases`."""
    if hasattr(plan_or_bases, "samples"):
        return simulate_plan(plan_or_bases, scene, perturb=perturb, seed=seed, **options)
    if isinstance(plan_or_bases, tuple | list) and len(plan_or_bases) == 2:
        if scene is None:
            raise InputError("scene", None, "is needed to simulate bare (t, base) arrays")
        t, base = plan_or_bases
        return simulate_bases(t, base, scene, perturb=perturb, seed=seed, **options)
    raise InputError("plan_or_bases", type(plan_or_bases).__name__,
                     "must be a Plan or a (t, base) pair")
