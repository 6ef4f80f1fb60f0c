"""Robust planning (issue 14): choose a plan's free parameters — the task's forces and its
release — for the simulated success probability under an uncertainty spec.

Every candidate is a Task with some fields replaced (the product of the axes of `space`);
a candidate is kept only if the planner makes its plan and every check passes, the
stage-error warnings of (2) and (5) included. The candidates are compared on common random
numbers: trial k of every candidate draws the same physics (`design.trial(spec, k)`), on the
campaign's executors (a process pool or a Dask cluster).

The search is successive halving: every candidate runs the first `rungs[0]` trials, the best
third go on to the first `rungs[1]` (their earlier trials kept: trials are deterministic),
and so on; the best of the last rung wins. Most candidates are poor and a few trials show it
(a fibre stress above a third of the yield draws breaks a fibre at the grasp), so the trial
budget goes to the close ones, where common random numbers make a difference of a few
trials meaningful. A grid refined around the best point would spend its trials alike on
every point of the finer grid.

The stated success rate is the winner's over the last rung, with its 95 % Wilson interval.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, replace
from itertools import pairwise, product
from pathlib import Path
from typing import Any

from microdex.campaign.execute import LocalPool, execute, local_pool
from microdex.campaign.source import load_campaign
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.stats import wilson
from microdex.campaign.worker import Payload
from microdex.errors import InputError, MicrodexError
from microdex.io.text_input import path_text
from microdex.model import Scene

__all__ = ["DEFAULT_RUNGS", "DEFAULT_SPEC", "GRASP_SIGMAS", "KEEP", "RobustResult",
           "candidate_plans", "default_space", "least_grasp_force", "robust_plan", "summary"]

DEFAULT_SPEC = "campaign_paper_220.toml"  # the paper's uncertainty (a shipped example)
DEFAULT_RUNGS = (6, 18, 100)  # trials per candidate at each rung of the halving
KEEP = 3  # one candidate in KEEP goes on to the next rung
GRASP_SIGMAS = 3.0  # the least grasp force covers 3 sigma of the stages' relative error

Space = Mapping[str, Sequence[Any]]


@dataclass(frozen=True)
class RobustResult:
    """The chosen plan (its `robust` record filled in), the chosen task fields, and every
    candidate: its fields, then its successes and trials, or why it was excluded."""

    plan: Any
    parameters: dict[str, Any]
    successes: int
    trials: int
    candidates: list[dict[str, Any]]
    elapsed_s: float

    @property
    def success_rate(self) -> float:
        """Predicted success probability: the winner's rate over its trials."""
        return self.successes / self.trials

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the success rate."""
        return wilson(self.successes, self.trials)


def default_space(scene: Scene) -> dict[str, tuple[Any, ...]]:
    """The default candidate axes around the scene's task: the grasp force from the least
    that covers `GRASP_SIGMAS` standard deviations of the stages' relative error in (2) up
    (a larger squeeze breaks more of the weak fibres), the rotation force F_r and the
    release force at and below the task's, and the release strategy (the press holds the
    object where the substrate's adhesion is low). Where candidates tie, the halving keeps
    the grid's order (the first value of each axis first): the release force the task's
    first, since a lower one must earn its place. It keeps the wider cone mu (F_rel + A_fo)
    for the tangential load of a face that seats from a tilt (k w theta, 26 uN at 0.76 deg
    on paper_220), and on paper_220 the two tie on the paper's uncertainty (56 / 100 on
    the same draws) while 30 uN lets finger 3 slip on 2 to 3 of 100 default stations."""
    least = least_grasp_force(scene)
    f_r, f_rel = scene.task.rotation_force, scene.task.release_force
    return {"grasp_force": (least, least * 1.04, least * 1.1),
            "rotation_force": (0.8 * f_r, f_r),
            "release_force": (f_rel, 0.5 * f_rel),
            "release_strategy": ("slide", "press")}


def least_grasp_force(scene: Scene, sigmas: float = GRASP_SIGMAS) -> float:
    """The least grasp force of the search, just above (2) with errors, F_ad / (2 mu) +
    k e (1 / (2 mu) + 1 / 2), at e = `sigmas` sqrt(2) sigma of the stages (the plan's
    check takes 2 sigma: at the least force it allows, about one station run in 50 slips at
    the lift)."""
    from microdex.planning.margins import demanded_grasp_force

    rep = scene.stages.repeatability * sigmas / 2  # the check's e is at 2 sigma
    wider = replace(scene, stages=replace(scene.stages, repeatability=rep))
    return demanded_grasp_force(wider) * 1.001  # the limit, just passed


def robust_plan(
    scene: Scene | str | Path, spec: CampaignSpec | str | Path | None = None, *,
    space: Space | None = None, rungs: Sequence[int] = DEFAULT_RUNGS,
    workers: int | None = None, scheduler: str | None = None, progress: bool = False,
) -> RobustResult:
    """Choose the task fields of `space` (default `default_space`) that maximise the success
    rate under `spec` (a CampaignSpec, a scene or campaign file whose `[campaign]` table it
    is; default the paper's uncertainty, examples/campaign_paper_220.toml), by successive
    halving over `rungs` on common random numbers. `space` may hold any Task field, e.g.
    a list of release strategies. Returns the best plan that passes every check."""
    start = time.perf_counter()
    sc = load_campaign(scene).scene if isinstance(scene, str | Path) else scene
    sp, source = _spec(spec)
    if sp.sweep:
        raise InputError("campaign.sweep", [s.parameter for s in sp.sweep],
                         "robust planning draws the spec's distributions: give no sweep")
    ladder = _rungs(rungs)
    axes = dict(default_space(sc) if space is None else space)
    candidates, plans = candidate_plans(sc, axes)
    if not plans:
        raise InputError("--robust", len(candidates), "candidates: none passes every "
                         "plan check (see `microdex plan`)")
    wins = {j: 0 for j in plans}
    alive, done = sorted(plans), 0
    # one payload for every rung (spec of the last rung's trials: trial k draws the same
    # physics whatever the count), shipped once to workers that live through the search
    order = sorted(plans)
    payload = Payload(plans[order[0]], replace(sp, trials=ladder[-1]),
                      tuple(plans[j] for j in order[1:]))
    with _pool(payload, workers, scheduler) as pool:
        for i, n in enumerate(ladder):
            todo = [order.index(j) * ladder[-1] + k for j in alive for k in range(done, n)]
            ex = execute(payload, workers=workers, scheduler=scheduler, progress=progress,
                         indices=todo, pool=pool)
            if ex.interrupted:
                raise KeyboardInterrupt
            for row in ex.rows:
                wins[order[int(row.get("candidate", 0))]] += bool(row["success"])
            for j in alive:
                candidates[j].update(successes=wins[j], trials=n)
            done = n
            alive.sort(key=lambda j: -wins[j])  # stable: ties keep the grid's order
            if i < len(ladder) - 1:
                alive = alive[:math.ceil(len(alive) / KEEP)]
    best = alive[0]
    params = {k: candidates[best][k] for k in axes}
    n = ladder[-1]
    lo, hi = wilson(wins[best], n)
    record = {"success_rate": wins[best] / n, "interval95": [lo, hi], "successes": wins[best],
              "trials": n, "seed": sp.seed, "spec": {**source, "campaign": sp.to_dict()},
              "parameters": params, "candidates": len(candidates),
              "search": {"method": "successive halving", "rungs": list(ladder), "keep": KEEP}}
    chosen = replace(plans[best], robust=record)
    return RobustResult(chosen, params, wins[best], n, candidates,
                        time.perf_counter() - start)


def summary(r: RobustResult) -> str:
    """Lines for the command: the predicted success, the trials, the chosen fields."""
    lo, hi = r.interval
    kept = sum("excluded" not in c for c in r.candidates)
    fields = ", ".join(f"{k} = {_show(k, v)}" for k, v in r.parameters.items())
    return (f"robust: predicted success {r.success_rate:.1%} (95 % {lo:.1%}-{hi:.1%}) over "
            f"{r.trials} trials; {kept} of {len(r.candidates)} candidates pass every check; "
            f"{r.elapsed_s:.1f} s\nrobust: chose {fields}")


def _show(name: str, v: Any) -> str:
    return f"{v * 1e6:.4g} µN" if name.endswith("_force") and isinstance(v, float) else str(v)


def _spec(spec: CampaignSpec | str | Path | None) -> tuple[CampaignSpec, dict[str, Any]]:
    """The spec and where it comes from: {"path", "sha256"} of its file, or {} inline."""
    if isinstance(spec, CampaignSpec):
        return spec, {}
    if spec is None:
        from microdex.examples_data import shipped_path

        spec = shipped_path(DEFAULT_SPEC)
    path = Path(spec)
    src = load_campaign(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return src.spec, {"path": path_text(path), "sha256": digest}


def _rungs(rungs: Sequence[int]) -> tuple[int, ...]:
    out = tuple(rungs)
    if not out or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in out) \
            or any(b <= a for a, b in pairwise(out)):
        raise InputError("rungs", list(out), "must be increasing whole numbers >= 1")
    return out


def candidate_plans(scene: Scene, axes: Space
                    ) -> tuple[list[dict[str, Any]], dict[int, Any]]:
    """The candidates of the search on `scene`: every combination j of the `axes` (Task
    fields to their values, e.g. `default_space`) as a dict of those fields, with the
    reason under "excluded" where the planner refuses it or a check fails, and the plans
    of the others by j (each plan's task is the scene's with those fields replaced)."""
    from microdex.planning import plan as make_plan

    names = list(axes)
    candidates: list[dict[str, Any]] = []
    plans: dict[int, Any] = {}
    for j, values in enumerate(product(*(axes[k] for k in names))):
        c: dict[str, Any] = dict(zip(names, values, strict=True))
        candidates.append(c)
        try:
            task = replace(scene.task, **c)
            p = make_plan(scene, task)
        except (MicrodexError, TypeError) as e:  # refused by the planner or the Task
            c["excluded"] = str(e)
            continue
        failed = [ch.rule for ch in p.checks if not ch.ok]
        if failed:
            c["excluded"] = "fails " + ", ".join(failed)
            continue
        plans[j] = p
    return candidates, plans


def _pool(payload: Payload, workers: int | None, scheduler: str | None
          ) -> AbstractContextManager[LocalPool | None]:
    """The local processes kept for the whole search; none on a Dask cluster."""
    return nullcontext() if scheduler else local_pool(payload, workers)
