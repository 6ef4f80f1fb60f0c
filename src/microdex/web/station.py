"""Station routes: connect, status, execute a plan, live stream, camera, emergency stop, log."""

from __future__ import annotations

import asyncio
import gc
import json
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import Response, StreamingResponse
from pydantic import BaseModel, Field, StrictBool
from starlette.concurrency import run_in_threadpool

from microdex.errors import InputError
from microdex.station import Executor, ManualClock
from microdex.station.closed_loop import not_with, sim_only
from microdex.web.analysis import jsonable
from microdex.web.closed_loop_job import ClosedLoopJob
from microdex.web.estop import StopThread
from microdex.web.json_body import JsonBodyRoute
from microdex.web.models import Request as Body
from microdex.web.state import StateDep, WebState, new_id, state_of
from microdex.web.station_session import (
    Job,
    RunJob,
    Session,
    default_factory,
    is_simulated,
    make_twin,
    read_run_log,
)

__all__ = ["default_factory", "router"]

router = APIRouter(prefix="/api/station", tags=["station"], route_class=JsonBodyRoute)
STREAM_PERIOD = 0.1

STOPPER = StopThread()
"""started on import, before the first request: an e-stop never waits for a thread start"""


PORT = r"(6553[0-5]|655[0-2][0-9]|65[0-4][0-9]{2}|6[0-4][0-9]{3}|[1-5][0-9]{4}|[1-9][0-9]{0,3})"
STATION_URL = rf"^(sim|mcs2?://([A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]):{PORT})$"


class ConnectIn(Body):
    url: str = Field("sim", max_length=200, pattern=STATION_URL,
                     description="sim, mcs://HOST:PORT, mcs2://HOST:PORT")
    simulated_time: StrictBool = Field(False, description="sim only: run in simulated time (exact "
                                 "and repeatable, the CLI's default) rather than on the "
                                 "wall clock")


class RunIn(Body):
    plan_id: str = Field(max_length=64)
    period_s: float = Field(0.01, ge=0.002, le=0.1, description="control period")
    closed_loop: StrictBool = Field(False, description="simulated station only: the plan "
                                    "under the closed-loop supervisor (the camera corrects "
                                    "it, as `microdex run --closed-loop`); no period_s")


class StationOut(BaseModel):
    connected: bool
    url: str | None
    axes: list[dict[str, Any]]
    all_stopped: bool
    run: dict[str, Any] | None
    simulated_time: bool = False


class StopOut(BaseModel):
    stopped: bool
    failures: list[str]
    latency_s: float
    run_id: str | None
    ending: bool = Field(description="a run is still ending (it owns the controller link): "
                         "the axes are read once it has ended (GET /api/station)")
    axes: list[dict[str, Any]] = Field(description="every axis read after the stop "
                                       "(empty while a run is ending)")


def session_of(state: StateDep) -> Session:
    """The connected station session, or 409."""
    if state.station is None:
        raise HTTPException(409, "no station connected: connect to 'sim' or a controller first")
    s: Session = state.station
    return s


SessionDep = Annotated[Session, Depends(session_of)]


def run_json(run: Job | None) -> dict[str, Any] | None:
    """A run's status, progress and result."""
    if run is None:
        return None
    return jsonable({"id": run.id, "plan_id": run.plan_id, "status": run.status,
                     "closed_loop": isinstance(run, ClosedLoopJob),
                     "message": run.message, "progress": run.progress(),
                     "result": run.result})


def status_out(state: WebState) -> StationOut:
    s: Session | None = state.station
    if s is None:
        return StationOut(connected=False, url=None, axes=[], all_stopped=True, run=None)
    axes = jsonable(s.axes())
    return StationOut(connected=True, url=s.url, axes=axes,
                      all_stopped=not any(a["moving"] for a in axes), run=run_json(s.run),
                      simulated_time=isinstance(s.station.clock, ManualClock))


@router.post("/connect", response_model=StationOut)
def connect(body: ConnectIn, state: StateDep) -> StationOut:
    """Connect to the simulated station (default) or a controller; replaces the last one."""
    if body.simulated_time and body.url != "sim":
        raise InputError("simulated_time", True,
                         f"is for the simulated station 'sim' only, not {body.url}")
    with state.lock:
        old: Session | None = state.station
        if old is not None and old.busy:
            raise HTTPException(409, "a run is in progress: stop it before reconnecting")
        station = state.station_factory(body.url, clock=ManualClock()) \
            if body.simulated_time else state.station_factory(body.url)
        if old is not None:
            old.close()
        state.station = Session(body.url, station)
    return status_out(state)


@router.get("", response_model=StationOut)
def status(state: StateDep) -> StationOut:
    """Connection, every axis (position µm, moving, fault) and the current run."""
    return status_out(state)


@router.post("/runs", response_model=dict[str, Any])
def start_run(body: RunIn, state: StateDep,
              session: SessionDep) -> dict[str, Any]:
    """Validate a plan against the station (no motion on refusal), then execute it."""
    plan = state.plans.get(body.plan_id)
    with state.lock:
        if session.busy:
            raise HTTPException(409, "a run is already in progress")
        run_id = new_id()
        log = state.run_dir / f"run-{run_id}.jsonl"
        if body.closed_loop:
            return _start_closed_loop(body, session, plan, run_id, log)
        twin = make_twin(plan, session.station) if is_simulated(session.station) else None
        ex = Executor(session.station, period=body.period_s, log_path=log,
                      on_measured=None if twin is None else twin.on_measured)
        ex.prepare(plan)
        run = RunJob(id=run_id, plan_id=body.plan_id, plan=plan, executor=ex, log_path=log,
                     twin=twin)
        session.add(run_id, run)
        gc.freeze()  # what exists now is never scanned again: no long collection mid-run
        run.start()
    return run_json(run) or {}


def _start_closed_loop(body: RunIn, session: Session, plan: Any, run_id: str,
                       log: Path) -> dict[str, Any]:
    """A closed-loop run, refused as `run --closed-loop` refuses (one line naming the
    field): off the simulated station, or with an option it has no use for."""
    if not is_simulated(session.station):
        raise sim_only("closed_loop", session.url)
    if "period_s" in body.model_fields_set:
        raise not_with("period_s", "closed_loop")
    job = ClosedLoopJob(id=run_id, plan_id=body.plan_id, plan=plan, log_path=log)
    session.add(run_id, job)
    job.start()
    return run_json(job) or {}


def run_of(run_id: str, session: Session) -> Job:
    if run_id not in session.runs:
        raise HTTPException(404, f"run {run_id[:64]!r} is not known to this station session")
    return session.runs[run_id]


@router.get("/runs/{run_id}", response_model=dict[str, Any])
def get_run(run_id: str, session: SessionDep) -> dict[str, Any]:
    """One run: status, progress, result."""
    return run_json(run_of(run_id, session)) or {}


@router.get("/runs/{run_id}/log", response_model=list[dict[str, Any]])
def run_log(run_id: str, session: SessionDep,
            everything: bool = False) -> list[dict[str, Any]]:
    """The run log records (without the per-tick measured / command ones unless asked)."""
    out: list[dict[str, Any]] = jsonable(read_run_log(run_of(run_id, session).log_path,
                                                      everything))
    return out


@router.get("/runs/{run_id}/stream", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def stream(run_id: str, request: Request,
                 session: SessionDep) -> StreamingResponse:
    """Server-Sent Events: the run's status and axis positions every 100 ms, then `end`."""
    run = run_of(run_id, session)

    async def events() -> AsyncIterator[str]:
        for _ in range(10_000_000):
            if await request.is_disconnected():
                return
            ended = not run.running  # before the snapshot: a run that ends after this
            data = await asyncio.to_thread(run_json, run)  # is sent once more, ended
            yield f"data: {json.dumps(data)}\n\n"
            if ended:
                yield f"event: end\ndata: {json.dumps(data)}\n\n"
                return
            await asyncio.sleep(STREAM_PERIOD)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"cache-control": "no-store"})


@router.post("/estop", response_model=StopOut)
async def estop(request: Request) -> StopOut:
    """Emergency stop: every axis told to stop at once; the run log records it."""
    session = session_of(state_of(request))
    r = await STOPPER.stop(session.stop_all)  # answered once every axis was told to stop
    axes = [] if r["ending"] else jsonable(await run_in_threadpool(session.axes))
    return StopOut(**r, axes=axes)


@router.get("/camera.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}})
def camera(session: SessionDep) -> Response:
    """One frame of the station's camera (synthetic when the station has none), PNG."""
    return Response(session.snap_png(), media_type="image/png",
                    headers={"cache-control": "no-store"})
