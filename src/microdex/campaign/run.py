"""`run_campaign`: plan once with the nominal scene, then simulate every trial with its own
perturbed physics, on local processes or a Dask cluster."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from microdex.campaign.execute import RowSink, execute
from microdex.campaign.progress import ProgressCallback
from microdex.campaign.results import CampaignResult, rows_to_table
from microdex.campaign.resumed import ResumedRows, kept_rows
from microdex.campaign.source import load_campaign
from microdex.campaign.spec import CampaignSpec, spec_from_table
from microdex.campaign.worker import WALL, Payload, nominal_outcome
from microdex.io.text_input import path_text
from microdex.model import Scene

__all__ = ["run_campaign"]


def run_campaign(
    scene: Scene | str | Path,
    spec: CampaignSpec | Mapping[str, Any] | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    plan: Any = None,
    chunk_size: int | None = None,
    on_progress: ProgressCallback | None = None,
    resume: pa.Table | ResumedRows | None = None,
    on_rows: RowSink | None = None,
) -> CampaignResult:
    """Run a robustness campaign (Monte Carlo over `spec.vary`, grid over `spec.sweep`).

    `scene` is a Scene, a scene file or a campaign file (whose `[campaign]` table is the
    spec unless `spec` is given: a CampaignSpec or a `[campaign]`-style mapping). The plan
    is made once from the nominal scene (or `plan` is used) and shared by all trials.
    `workers`: local processes (default all cores, 1 runs inline); `scheduler`: the address
    of a Dask distributed scheduler instead. `on_progress(done, total)` is called as chunks
    finish; KeyboardInterrupt (Ctrl-C, or raised by it) stops the campaign and keeps the
    finished trials (`interrupted=True`). `resume`, the table of an earlier run of the same
    spec, keeps its rows and runs only the missing trials (trials are deterministic); a row
    that is not this spec's (its trial, cell or drawn values) is refused (resumed.py). The
    rows of `CampaignFolder.resumed` were checked when the folder was read: not again.
    `on_rows(rows)` receives the rows of finished trials as they arrive (with their wall
    time under `WALL`), e.g. `CampaignFolder.append`, which writes them to disk.
    """
    name = ""
    if isinstance(scene, str | Path):
        src = load_campaign(scene)
        name = path_text(src.scene_path)
        sc, file_spec = src.scene, src.spec
    else:
        sc, file_spec = scene, CampaignSpec()
    if spec is None:
        spec = file_spec
    elif not isinstance(spec, CampaignSpec):
        spec = spec_from_table(spec)
    if plan is None:
        from microdex.planning import plan as make_plan

        plan = make_plan(sc)
    kept = [] if resume is None else kept_rows(resume, spec)
    done = {int(r["trial"]) for r in kept}
    todo = [k for k in range(spec.total_trials) if k not in done]
    payload = Payload(plan, spec)
    ex = execute(payload, workers=workers, scheduler=scheduler,
                 chunk_size=chunk_size, progress=progress, on_progress=on_progress,
                 indices=todo, on_rows=on_rows, nominal=True)
    nominal = ex.nominal
    if nominal is None:  # stopped before the nominal run: it is made here, signals held
        from microdex.campaign.signals import held

        with held():  # a second stop must not lose the finished trials' files to it
            nominal = nominal_outcome(payload)
    walls = {int(r["trial"]): float(r.pop(WALL, math.nan)) for r in ex.rows}
    info = {"resumed_trials": len(kept), "samples": len(plan.samples.t),
            "execution_time_s": float(getattr(plan, "execution_time_s", float("nan")))}
    return CampaignResult(
        spec=spec, table=rows_to_table(kept + ex.rows, spec), requested=spec.total_trials,
        interrupted=ex.interrupted, elapsed_s=ex.elapsed_s, executor=ex.executor,
        workers=ex.workers, chunk_size=ex.chunk_size, scene_name=name, nominal=nominal,
        plan_info=info, timing=_timing(walls))


def _timing(walls: dict[int, float]) -> dict[str, Any]:
    """Per-trial wall times: mean, median, max and the slowest trials (for diagnosis)."""
    if not walls:
        return {}
    v = sorted(walls.values())
    slow = sorted(walls.items(), key=lambda kv: -kv[1])[:5]
    return {"mean_s": sum(v) / len(v), "median_s": v[len(v) // 2], "max_s": v[-1],
            "slowest": [{"trial": k, "wall_s": w} for k, w in slow]}
