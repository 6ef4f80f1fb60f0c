"""Campaign routes: start a robustness campaign in a process, stream its progress, cancel it.

Each campaign runs in a process of its own (from the fork server of `workers`, at a lower
CPU priority), so that its trials never hold the interpreter lock of the server's process.
The process reads the scene and the table, plans, then runs
`microdex.campaign.run_campaign`; its `on_progress(done, total)` callback sends the progress
over a pipe and raises KeyboardInterrupt once cancel arrives on it, which the campaign turns
into a clean stop keeping the finished trials. A campaign over its time budget is killed.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import threading
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse
from pydantic import Field, field_validator
from pydantic_core import PydanticCustomError

from microdex.errors import InputError, MicrodexError
from microdex.web.analysis import jsonable
from microdex.web.json_body import JsonBodyRoute
from microdex.web.models import JobOut, SceneDict
from microdex.web.models import Request as Body
from microdex.web.scenes import parse_scene
from microdex.web.state import RUNNING_CAMPAIGNS, StateDep, WebState
from microdex.web.toml_text import campaign_from_toml
from microdex.web.workers import answer, context, lower_priority, outcome

router = APIRouter(prefix="/api/campaigns", tags=["campaign"], route_class=JsonBodyRoute)
MAX_TRIALS = 5000
MAX_GRID = 50
STREAM_PERIOD = 0.2


def available() -> bool:
    """Whether `microdex.campaign.run_campaign` can be imported."""
    try:
        from microdex.campaign import run_campaign  # noqa: F401
    except ImportError:
        return False
    return True


class CampaignIn(Body):
    scene: SceneDict
    campaign: dict[str, Any] | str = Field(
        default_factory=dict,
        description="A [campaign] table: trials, seed, vary, sweep (as in scene files), "
                    "as JSON or as TOML text (a campaign file, its [campaign] table or its "
                    "keys)")
    plan_id: str | None = Field(None, max_length=64,
                                description="a plan made by this server (default: plan the scene)")
    workers: int = Field(1, ge=1, le=64, description="local processes (1 runs in a thread)")

    @field_validator("campaign", mode="before")
    @classmethod
    def _table_or_text(cls, value: Any) -> Any:
        """One rule for the two types (pydantic named each: body.campaign.dict[str,any])."""
        if not isinstance(value, dict | str):
            raise PydanticCustomError("campaign_type", "must be a [campaign] table (a JSON "
                                      "object) or its TOML text (a string)")
        return value


@dataclass
class CampaignJob:
    """One campaign in a background thread."""

    id: str
    total: int
    status: str = "running"
    message: str | None = None
    done: int = 0
    started: float = field(default_factory=time.perf_counter)
    finished: float | None = None
    result: dict[str, Any] | None = None
    process: Any = None
    conn: Connection | None = None
    slot: threading.Semaphore | None = None
    """the server's campaign slot this job holds until it ends"""

    def free_slot(self) -> None:
        """Give the job's campaign slot back (once)."""
        slot, self.slot = self.slot, None
        if slot is not None:
            slot.release()

    def cancel(self) -> None:
        """Ask the campaign's process to stop after the current trial."""
        if self.conn is not None and self.status == "running":
            with contextlib.suppress(OSError):
                self.conn.send("cancel")

    def kill(self, message: str) -> None:
        """End the campaign's process now."""
        if self.process is not None and self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5.0)
        if self.status == "running":
            self.status, self.message = "error", message
            self.finished = time.perf_counter()

    def progress(self) -> dict[str, Any]:
        """Trials done of total, trials/s and the ETA (s)."""
        elapsed = (self.finished or time.perf_counter()) - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 and self.status == "running" else None
        return {"done": self.done, "total": self.total, "elapsed_s": elapsed,
                "trials_per_s": rate, "eta_s": eta}

    def out(self) -> JobOut:
        return JobOut(id=self.id, kind="campaign", status=self.status, message=self.message,
                      progress=jsonable(self.progress()), result=self.result)


def _check_size(table: dict[str, Any]) -> None:
    """Refuse campaigns too large for an interactive server before anything is built."""
    trials = table.get("trials", 100)
    if isinstance(trials, int) and not isinstance(trials, bool) and trials > MAX_TRIALS:
        raise InputError("campaign.trials", trials, f"must be at most {MAX_TRIALS} here")
    sweep = table.get("sweep", {})
    if isinstance(sweep, dict):
        for name, raw in sweep.items():
            steps = raw.get("steps") if isinstance(raw, dict) else None
            n = len(raw) if isinstance(raw, list) else steps
            if isinstance(n, int | str) and str(n).lstrip("-").isdigit() and \
                    int(n) > MAX_GRID:
                raise InputError(f"campaign.sweep.{name}", n,
                                 f"must have at most {MAX_GRID} values here")


def charts(result: Any) -> dict[str, Any]:
    """Success rate against each parameter (95 % Wilson intervals), for plotly."""
    from microdex.campaign.figures import binned_rate
    from microdex.campaign.params import PARAMETERS

    out = []
    if result.completed:
        for name in result.spec.parameters:
            b = binned_rate(result.table, result.spec, name)
            p = PARAMETERS[name]
            out.append({"parameter": name, "unit": getattr(p, "display_unit", ""),
                        "x": b.x.tolist(), "rate": b.rate.tolist(), "low": b.low.tolist(),
                        "high": b.high.tolist(), "trials": b.trials.tolist(),
                        "categorical": b.categorical})
    return {"rates": out, "summary": result.summary(), "text": result.describe()}


def _prepare(scene_data: Any, raw: dict[str, Any] | str, plan: Any, workers: int) -> Any:
    """The scene, spec and plan of a campaign (its table as a mapping or TOML text), or
    the refusal (InputError, ...)."""
    from microdex.campaign import spec_from_table

    scene = parse_scene(scene_data)
    table = campaign_from_toml(raw) if isinstance(raw, str) else raw
    _check_size(table)
    spec = spec_from_table(table)
    if spec.total_trials > MAX_TRIALS:
        raise InputError("campaign", spec.total_trials,
                         f"trials in all must be at most {MAX_TRIALS} here")
    if workers > (os.cpu_count() or 1):
        raise InputError("workers", workers, f"must be at most {os.cpu_count()} here")
    if plan is None:
        from microdex.planning import plan as make_plan

        plan = make_plan(scene)
    return plan.scene, spec, plan


def _campaign_process(conn: Connection, scene_data: Any, table: dict[str, Any] | str, plan: Any,
                      workers: int) -> None:
    """The campaign's process: ("refused", outcome) or ("started", total), then
    ("progress", done, total)..., then ("done", status, result, done) or ("error", line)."""
    from microdex.campaign import run_campaign
    from microdex.web.handlers import one_line

    lower_priority()
    kind, value = outcome(_prepare, (scene_data, table, plan, workers))
    if kind != "ok":
        conn.send(("refused", (kind, value)))
        return
    scene, spec, plan = value
    conn.send(("started", spec.total_trials))

    def on_progress(done: int, total: int) -> None:
        conn.send(("progress", done, total))
        while conn.poll():
            if conn.recv() == "cancel":
                raise KeyboardInterrupt

    try:
        res = run_campaign(scene, spec, workers=workers, progress=False, plan=plan,
                           on_progress=on_progress)
        conn.send(("done", "cancelled" if res.interrupted else "completed",
                   jsonable(charts(res)), res.completed))
    except MicrodexError as e:
        conn.send(("error", one_line(e)))
    except Exception as e:  # reported to the page, never raised into the server
        conn.send(("error", one_line(f"unexpected {type(e).__name__}: {e}")))


def _follow(job: CampaignJob, budget: float) -> None:
    """Feed the job from its process's messages until it ends or exceeds `budget` s."""
    assert job.conn is not None
    deadline = time.monotonic() + budget
    try:
        while job.status == "running":
            if not job.conn.poll(max(0.0, deadline - time.monotonic())):
                job.kill(f"the campaign exceeded the server's time budget of {budget:g} s "
                         "and was stopped")
                break
            msg = job.conn.recv()
            if msg[0] == "progress":
                job.done, job.total = msg[1], msg[2]
            elif msg[0] == "done":
                job.result, job.done = msg[2], msg[3]
                job.finished = time.perf_counter()
                job.status = msg[1]
            else:
                job.status, job.message = "error", msg[1]
                job.finished = time.perf_counter()
    except (EOFError, OSError):
        job.kill("the campaign's process ended unexpectedly (out of memory?)")
    finally:
        if job.process is not None:
            job.process.join(timeout=10.0)
        job.conn.close()
        job.free_slot()


def stop_all(state: WebState) -> None:
    """End every campaign's process (server shutdown)."""
    for job in state.campaigns.values():
        job.kill("the server shut down")


@router.post("", response_model=JobOut)
def start(body: CampaignIn, state: StateDep) -> JobOut:
    """Start a campaign on the scene (its plan made here, or `plan_id`); returns its job."""
    if not available():
        raise HTTPException(409, "microdex.campaign is not available in this build")
    plan = state.plans.get(body.plan_id) if body.plan_id else None
    if not state.campaign_slots.acquire(blocking=False):
        raise HTTPException(503, f"campaign: {RUNNING_CAMPAIGNS} campaigns are running, the "
                                 "most this server runs at once: cancel one or wait for it")
    try:
        return _start(body, state, plan)
    except BaseException:
        state.campaign_slots.release()
        raise


def _start(body: CampaignIn, state: WebState, plan: Any) -> JobOut:
    """Start the campaign's process and its follower, which frees the slot `start` took."""
    ctx = context()
    conn, child = ctx.Pipe()
    job = CampaignJob(id="", total=0, conn=conn)
    job.process = ctx.Process(target=_campaign_process, name="microdex-campaign",
                              args=(child, body.scene, body.campaign, plan, body.workers))
    job.process.start()
    child.close()
    budget = state.budgets.scene + state.budgets.plan
    try:
        first = conn.recv() if conn.poll(budget) else None
    except (EOFError, OSError):
        first = ("refused", ("http", (503, "campaign: its process ended unexpectedly")))
    if first is None or first[0] != "started":
        job.kill("refused")
        conn.close()
        if first is None:
            raise HTTPException(503, f"campaign: reading the scene and planning exceeded the "
                                f"server's time budget of {budget:g} s and was stopped")
        answer(first[1])
    job.total = first[1]
    job.id = state.campaigns.add(job)
    job.slot = state.campaign_slots  # from here on the follower gives it back
    try:
        threading.Thread(target=_follow, args=(job, state.budgets.campaign), daemon=True,
                         name=f"microdex-campaign-{job.id}").start()
    except BaseException:
        job.slot = None  # `start` gives it back
        job.kill("the server could not follow the campaign")
        raise
    return job.out()


@router.get("/parameters", response_model=list[dict[str, str]])
def parameters() -> list[dict[str, str]]:
    """The parameters a campaign may vary or sweep: name, display unit, help."""
    if not available():
        return []
    from microdex.campaign import PARAMETERS

    return [{"name": n, "unit": p.display_unit, "help": p.help} for n, p in PARAMETERS.items()]


@router.get("/{job_id}", response_model=JobOut)
def get(job_id: str, state: StateDep) -> JobOut:
    """A campaign's status, progress and (when finished) its charts."""
    job: CampaignJob = state.campaigns.get(job_id)
    return job.out()


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel(job_id: str, state: StateDep) -> JobOut:
    """Ask a running campaign to stop; finished trials are kept."""
    job: CampaignJob = state.campaigns.get(job_id)
    job.cancel()
    return job.out()


@router.get("/{job_id}/stream", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def stream(job_id: str, request: Request, state: StateDep) -> StreamingResponse:
    """Server-Sent Events: progress (done, total, trials/s, ETA) every 200 ms, then `end`."""
    job: CampaignJob = state.campaigns.get(job_id)

    async def events() -> AsyncIterator[str]:
        for _ in range(10_000_000):
            if await request.is_disconnected():
                return
            running = job.status == "running"
            data = job.out().model_dump()
            if not running:
                yield f"event: end\ndata: {json.dumps(data)}\n\n"
                return
            data["result"] = None
            yield f"data: {json.dumps(data)}\n\n"
            await asyncio.sleep(STREAM_PERIOD)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"cache-control": "no-store"})

