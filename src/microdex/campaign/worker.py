"""One trial and one chunk of trials: the code that runs in the workers.

The nominal plan is computed once by the parent and shipped with the payload; a trial only
perturbs the physics it simulates the plan on (the plan never sees the perturbation).
"""

from __future__ import annotations

import pickle
import time
from dataclasses import dataclass
from typing import Any

from microdex.campaign.design import perturbation, trial
from microdex.campaign.metrics import trace_metrics
from microdex.campaign.signals import become_worker
from microdex.campaign.spec import CampaignSpec
from microdex.errors import MicrodexError
from microdex.sim import simulate

__all__ = ["WALL", "Payload", "nominal_outcome", "run_chunk", "run_trial"]

Row = dict[str, Any]
WALL = "_wall_s"  # key of a row's wall time (s), moved out of the row by the parent


@dataclass(frozen=True)
class Payload:
    """What every worker needs: the nominal plan (with its scene) and the spec; `others`,
    more plans compared on the same draws (robust planning): index j * spec.total_trials + k
    is trial k on plan j (0: `plan`), its row keyed by `candidate` = j."""

    plan: Any
    spec: CampaignSpec
    others: tuple[Any, ...] = ()


def run_trial(payload: Payload, index: int) -> Row:
    """Simulate trial `index`: its row of the results table (parameters, then metrics)."""
    start = time.perf_counter()
    j, k = divmod(index, payload.spec.total_trials)
    plan = payload.others[j - 1] if j else payload.plan
    row: Row = {"trial": k, "cell": k // payload.spec.trials}
    if payload.others:
        row["candidate"] = j
    try:
        t = trial(payload.spec, k)
        row.update(t.values)
        pert = perturbation(plan.scene, payload.spec, t)
        closed = payload.spec.closed_loop or t.values.get("closed_loop") == 1.0
        # a trial needs the verdict: its run is cut soon after its first certain failure
        if closed:
            from microdex.closedloop.verdict import supervised_trial

            trace, run = supervised_trial(plan, pert, t.sim_seed, stop_at_failure=True)
        else:
            trace = simulate(plan, perturb=pert, seed=t.sim_seed, stop_at_failure=True)
        sc = pert.apply_scene(plan.scene)
        row.update(trace_metrics(trace, sc.contact.friction, pert.pull_offs(sc)))
        if closed:
            row["stopped"] = run.stopped  # the supervisor's reason, None when it finished
            if run.stopped is not None:
                row.update({"success": False, "cause": "gave_up"})
        row["error"] = None
    except (MicrodexError, ArithmeticError, ValueError) as e:  # a trial that cannot run
        row.update({"success": False, "cause": "error", "error": f"{type(e).__name__}: {e}"})
    row[WALL] = time.perf_counter() - start  # not part of the table: timings vary
    return row


def nominal_outcome(payload: Payload) -> dict[str, Any]:
    """The outcome of the nominal plan simulated without perturbation (as a dict)."""
    return simulate(payload.plan).outcome.to_dict()


def run_chunk(payload: Payload, indices: list[int]) -> list[Row]:
    """The trials `indices` (a chunk amortises shipping work to a worker)."""
    return [run_trial(payload, k) for k in indices]


# process-pool workers: the payload arrives once, read by the initializer
_WORKER_PAYLOAD: list[Payload] = []


def init_pool_worker(payload_file: str, parent: int) -> None:
    """Process-pool initializer: leave the stop signals to the parent process `parent`, die
    with it, keep the payload pickled in `payload_file`."""
    become_worker(parent)
    with open(payload_file, "rb") as f:
        _WORKER_PAYLOAD[:] = [pickle.load(f)]


def run_pool_chunk(indices: list[int]) -> list[Row]:
    """A chunk in a process-pool worker, on the payload given to `init_pool_worker`."""
    return run_chunk(_WORKER_PAYLOAD[0], indices)


def run_pool_nominal() -> dict[str, Any]:
    """`nominal_outcome` in a process-pool worker, on the payload of `init_pool_worker`."""
    return nominal_outcome(_WORKER_PAYLOAD[0])
