"""Closed-loop runs from the web API (issue 13): `POST /api/station/runs` with
`closed_loop`, on the simulated station; the same code path and run log as `microdex run
--closed-loop`, the supervisor's measurements over the stream, the e-stop between frames.

Truth is the scene's physics (its substrate adhesion, the fibre's stiffness) and the
command line's own run of the same plan, never the supervisor's own report of itself.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_web_jobs import make_client, planned, sse, wait_for
from typer.testing import CliRunner

from microdex import load_scene
from microdex.cli import app as cli
from microdex.closedloop import Policy
from microdex.mechanics.beam import stiffness
from microdex.station import ManualClock
from microdex.station.controller_physics import SimController
from microdex.station.emulators.mcs2 import Mcs2Emulator

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = load_scene(EXAMPLES / "paper_220um.toml")
LONG = 900.0  # s: a whole supervised run (25 s on an idle core) on a busy shared machine


def closed_loop_run(c: Any, pid: str) -> str:
    r = c.post("/api/station/runs", json={"plan_id": pid, "closed_loop": True})
    assert r.status_code == 200, r.text
    assert r.json()["closed_loop"] is True and r.json()["status"] == "running"
    out: str = r.json()["id"]
    return out


def ended(c: Any, rid: str, timeout: float = LONG) -> dict[str, Any]:
    out: dict[str, Any] = wait_for(
        lambda: (r := c.get(f"/api/station/runs/{rid}").json())["status"] != "running" and r,
        timeout=timeout)
    return out


def test_closed_loop_run_completes_with_the_clis_log(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    pid = planned(c)
    c.post("/api/station/connect", json={"url": "sim"})
    rid = closed_loop_run(c, pid)
    done = ended(c, rid)
    assert done["status"] == "completed", done
    assert done["result"]["object"]["success"], done["result"]
    log = c.get(f"/api/station/runs/{rid}/log").json()
    assert log[0]["type"] == "header" and log[0]["format"] == "microdex.runlog"
    assert log[1] == {**log[1], "type": "config", "mode": "closed_loop", "station": "sim"}
    final = log[-1]
    assert final["type"] == "final" and final["status"] == "ok" and final["error"] == ""
    measures = [r for r in log if r.get("kind") == "measure"]
    assert len(measures) == final["frames"] == done["result"]["frames"] >= 10
    assert all(len(m["tips_um"]) == 3 and m["pose"] is not None for m in measures)

    # the measured adhesion is the scene's (the plant's true physics: no perturbation of
    # it) to within one lift step's pull, 2 k δ / S for the two lifting fibres (14)
    adhesion = [r["adhesion_kPa"] for r in log if r.get("kind") == "detached"]
    step = 2 * stiffness(SCENE.finger) * Policy().lift_step / (220e-6 * 100e-6)
    assert len(adhesion) == 1
    assert abs(adhesion[0] * 1e3 - SCENE.substrate.adhesion) <= step

    # what the stream and the page show is the log's
    cl = done["progress"]["closed_loop"]
    corrections = [r for r in log if r.get("kind") == "correct"]
    assert [(k["error_um"], k["error_deg"]) for k in cl["corrections"]] == \
        [(r["error_um"], r["error_deg"]) for r in corrections]
    assert cl["adhesion_kPa"] == adhesion[0] and cl["stopped"] is None
    assert cl["friction_mu"] == next(r["used"] for r in log if r.get("kind") == "friction")
    assert cl["frames"] == final["frames"] and done["progress"]["fraction"] == 1.0
    stream = sse(c.get(f"/api/station/runs/{rid}/stream").text)
    assert stream[-1][0] == "end" and stream[-1][1]["progress"]["closed_loop"] == cl
    png = c.get("/api/station/camera.png")  # the supervisor's last frame
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"

    # the command line on the same plan writes the same records (the same code path)
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps(c.get(f"/api/plans/{pid}").json()), encoding="utf-8")
    cli_log = tmp_path / "cli.jsonl"
    r = CliRunner().invoke(cli, ["run", str(plan_file), "--closed-loop", "--log", str(cli_log)])
    assert r.exit_code == 0, r.output
    cli_records = [json.loads(line) for line in cli_log.read_text().splitlines()]
    full = c.get(f"/api/station/runs/{rid}/log", params={"everything": "true"}).json()

    def unwalled(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: v for k, v in rec.items() if k != "wall"} for rec in records]

    assert unwalled(full) == unwalled(cli_records)


def test_closed_loop_refused_off_the_simulated_station_and_with_a_period(
        tmp_path: Path) -> None:
    c = make_client(tmp_path)
    pid = planned(c)
    assert c.post("/api/station/runs",
                  json={"plan_id": pid, "closed_loop": True}).status_code == 409  # no station
    c.post("/api/station/connect", json={"url": "sim"})
    r = c.post("/api/station/runs", json={"plan_id": pid, "closed_loop": True,
                                          "period_s": 0.01})
    assert r.status_code == 422
    assert r.json()["error"] == ("period_s: 'given' cannot be combined with closed_loop (the "
                                 "supervisor times its own moves by its camera's frames)")
    r = c.post("/api/station/runs", json={"plan_id": pid, "closed_loop": "yes"})
    assert r.status_code == 422 and r.json()["error"].startswith("body.closed_loop:")
    with Mcs2Emulator(SimController(6, clock=ManualClock(), referenced=True)) as emu:
        url = f"mcs2://127.0.0.1:{emu.port}"
        assert c.post("/api/station/connect", json={"url": url}).status_code == 200
        r = c.post("/api/station/runs", json={"plan_id": pid, "closed_loop": True})
        assert r.status_code == 422
        assert r.json()["error"] == (f"closed_loop: {url!r} runs on the simulated station "
                                     "(sim) only here: the command line runs it on "
                                     "stages (--camera twin)")
        st = c.get("/api/station").json()
        assert st["run"] is None and st["all_stopped"]  # nothing started, nothing moved
        c.post("/api/station/connect", json={"url": "sim"})
    assert not list(tmp_path.glob("run-*.jsonl"))  # no run log: no run


def test_emergency_stop_ends_a_closed_loop_run_between_frames(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    pid = planned(c)
    c.post("/api/station/connect", json={"url": "sim"})
    rid = closed_loop_run(c, pid)
    wait_for(lambda: c.get(f"/api/station/runs/{rid}").json()["progress"]["closed_loop"]
             ["frames"] >= 3, timeout=LONG)  # in the lift: the object held
    stop = c.post("/api/station/estop").json()
    assert stop["stopped"] and stop["run_id"] == rid and not stop["failures"]
    frames_at_stop = c.get(f"/api/station/runs/{rid}").json()["progress"]["closed_loop"]["frames"]
    done = ended(c, rid, timeout=120.0)
    assert done["status"] == "fault" and done["message"] == "stopped by operator"
    assert done["progress"]["closed_loop"]["stopped"] == "stopped by operator"
    assert done["result"]["object"]["success"] is False  # left mid-plan

    log = c.get(f"/api/station/runs/{rid}/log").json()
    assert log[-1]["type"] == "final" and log[-1]["status"] == "fault"
    assert log[-1]["error"] == "stopped by operator"
    stops = [r for r in log if r.get("kind") == "stop"]
    assert stops == [log[-2]] and stops[0]["reason"] == "stopped by operator"
    # no frame was begun after the stop was asked for (one already begun may end)
    assert frames_at_stop <= log[-1]["frames"] <= frames_at_stop + 1

    # every axis at rest: the plant's last two commanded samples hold the same bases, and
    # the station reports them stopped and still
    plant = c.app.state.web.station.runs[rid].loop.plant  # type: ignore[attr-defined]
    t, base = plant.commanded()
    assert t[-1] > t[-2] and np.array_equal(base[-1], base[-2])
    st = c.get("/api/station").json()
    assert st["all_stopped"] and st["run"]["status"] == "fault"
    assert [a["position_um"] for a in st["axes"]] == pytest.approx(base[-1].reshape(-1) * 1e6)
    time.sleep(0.3)
    assert c.get("/api/station").json()["axes"] == st["axes"]
    assert not any(th.name == f"microdex-closed-loop-{rid}" for th in threading.enumerate())


def test_a_stopped_plant_makes_no_move_and_no_frame() -> None:
    """The stop hook itself: after the request, a move or a frame ends the supervisor
    (`GaveUp`, the operator's reason) with the bases held where they were, one frame period
    later; before any move, nothing is commanded at all."""
    from microdex.closedloop import GaveUp
    from microdex.station.closed_loop import StoppablePlant

    idle = StoppablePlant(SCENE)
    idle.request_stop()
    with pytest.raises(GaveUp, match=r"^stopped by operator$"):
        idle.move(np.array([0.1]), np.zeros((1, 3, 2)))
    assert idle.commanded()[0].size == 0

    plant = StoppablePlant(SCENE)
    here = np.full((1, 3, 2), 50e-6)
    plant.move(np.array([0.1]), here)
    plant.request_stop()
    with pytest.raises(GaveUp, match=r"^stopped by operator$"):
        plant.move(np.array([0.2]), here + 1e-6)
    with pytest.raises(GaveUp):
        plant.frame()
    t, base = plant.commanded()
    rate = SCENE.camera.rate
    assert t.tolist() == pytest.approx([0.1, 0.1 + 1 / rate, 0.1 + 2 / rate])
    assert np.array_equal(base, np.repeat(here, 3, axis=0)) and plant.frames == 0
    assert plant.image is None


def test_a_stop_before_the_first_move_ends_as_the_operators_stop(tmp_path: Path) -> None:
    """An e-stop while the supervisor still plans (before its first move, 1-5 s after the
    run starts): nothing was commanded, so there is nothing to simulate; the run ends as the
    operator's stop, not as the simulator's refusal of an empty trajectory."""
    from microdex.planning import plan
    from microdex.station.closed_loop import ClosedLoopRun
    from microdex.web.closed_loop_job import ClosedLoopJob

    planned_ = plan(SCENE)
    log = tmp_path / "run.jsonl"
    job = ClosedLoopJob(id="r1", plan_id="p1", plan=planned_, log_path=log)
    job.emergency_stop()  # before the thread starts: deterministic, whatever the load
    job.start()
    assert job.thread is not None
    job.thread.join(timeout=LONG)
    assert not job.running
    assert job.status == "fault" and job.message == "stopped by operator", job.message
    assert job.result is not None and job.result["object"] is None
    assert job.result["frames"] == 0 and job.result["duration_s"] == 0.0
    assert job.result["stop"] == {"reason": "stopped by operator"}
    assert job.progress()["closed_loop"]["stopped"] == "stopped by operator"
    assert job.loop.plant.commanded()[0].size == 0  # not a sample commanded
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert records[-1]["error"] == "stopped by operator"
    assert records[-2]["kind"] == "stop"

    # the command line's one line (`run --closed-loop`) says so too
    loop = ClosedLoopRun(planned_, None)
    loop.stop()
    out = loop.run()
    assert out.trace is None and out.reason == "stopped by operator"
    assert out.summary() == ("closed loop: 0 frames, 0 corrections, 0.000 s; simulated "
                             "object: not moved (the run stopped before its first move)")


def test_an_emergency_stop_as_the_run_starts_is_not_lost(tmp_path: Path) -> None:
    """The e-stop between the run becoming the session's and its thread running (the
    start route sets `session.run`, then starts the thread; the stop takes no lock): the
    supervisor must still stop, not play the whole plan."""
    from microdex.planning import plan
    from microdex.station import station_from_url
    from microdex.web.closed_loop_job import ClosedLoopJob
    from microdex.web.station_session import Session

    session = Session("sim", station_from_url("sim", clock=ManualClock()))
    job = ClosedLoopJob(id="r1", plan_id="p1", plan=plan(SCENE), log_path=tmp_path / "run.jsonl")
    session.run = job  # as `_start_closed_loop` does, just before `job.start()`
    told = session.stop_all()
    assert told["stopped"] and told["run_id"] == "r1"
    job.start()
    assert job.thread is not None
    job.thread.join(timeout=LONG)
    assert job.status == "fault" and job.message == "stopped by operator", job.message
    assert job.loop.plant.frames == 0
    session.close()


def test_an_emergency_stop_as_an_open_loop_run_starts_is_not_lost(tmp_path: Path) -> None:
    """The same moment for the executor's run: the stop reaches the executor, which keeps
    it through the validation its run does first, and nothing moves."""
    from microdex.planning import plan
    from microdex.station import Executor, station_from_url
    from microdex.web.station_session import RunJob, Session

    station = station_from_url("sim", clock=ManualClock())
    session = Session("sim", station)
    before = [a["position_um"] for a in session.axes()]
    p = plan(SCENE)
    ex = Executor(station, log_path=tmp_path / "run.jsonl")
    ex.prepare(p)
    run = RunJob(id="r1", plan_id="p1", plan=p, executor=ex, log_path=tmp_path / "run.jsonl")
    session.run = run  # as `start_run` does, just before `run.start()`
    assert session.stop_all()["stopped"]
    run.start()
    assert run.thread is not None
    run.thread.join(timeout=LONG)
    assert run.status == "fault" and run.message is not None
    assert "emergency stop (operator)" in run.message
    assert [a["position_um"] for a in session.axes()] == before  # nothing moved
    session.close()
