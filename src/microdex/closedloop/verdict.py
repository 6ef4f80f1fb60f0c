"""A supervised run judged by the simulator, as an open-loop plan is (`simulate_plan`)."""

from __future__ import annotations

from typing import Any, Protocol

from microdex.closedloop.plant import SimPlant, frame_seed
from microdex.closedloop.supervisor import (
    Observer,
    Policy,
    SupervisedRun,
    Supervisor,
    model_observer,
)
from microdex.model import Scene
from microdex.planning import Plan
from microdex.sim import Perturbation, Trace
from microdex.sim.adapter import task_target


class Judged(Protocol):
    """A plant that can say what its object truly did: the simulated one, or a station's
    digital twin under the measured bases."""

    @property
    def scene(self) -> Scene: ...

    def simulate(self, **options: Any) -> Trace: ...


def supervised_trace(plant: Judged, run: SupervisedRun, **options: Any) -> Trace:
    """The true run of what the supervisor commanded, judged against the task's target (the
    object resting there); `options` go to `simulate_bases` (e.g. stop_at_failure)."""
    sc = plant.scene
    release = bool(getattr(sc.task, "release", True))
    options.setdefault("target_pose", task_target(sc) if release else None)
    options.setdefault("require_resting", release)
    options.setdefault("check_stage_limits", "commanded")
    options.setdefault("supports", "station")
    return plant.simulate(phases=run.phases, **options)


def supervised_trial(plan: Plan, perturb: Perturbation | None = None, seed: int = 0,
                     observer: Observer = model_observer, policy: Policy | None = None,
                     **options: Any) -> tuple[Trace, SupervisedRun]:
    """Supervise `plan` on the simulated station with the true physics `perturb` and stage
    errors `seed`; the judged trace and what the supervisor did."""
    plant = SimPlant(plan.scene, perturb, seed=seed, frame_seed=frame_seed(seed))
    run = Supervisor(plan, plant, policy, observer).run()
    return supervised_trace(plant, run, **options), run
