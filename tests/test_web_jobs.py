"""Background jobs of the web API: station runs (live stream, e-stop, run log) and campaigns."""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path
from typing import Any

import pytest

from microdex.model import StageLimits
from microdex.station import ManualClock, station_from_url
from microdex.web import create_app
from microdex.web.state import Budgets

with warnings.catch_warnings():  # starlette's TestClient prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

LOCAL = "http://127.0.0.1"
PAGE = {"X-Microdex": "1"}  # what the page sends with every request
BUSY = Budgets(scene=300.0, plan=600.0, simulate=600.0)
"""budgets for work that must finish on a busy machine (nice-10 workers beside CPU-bound
processes); the budgets themselves are tested in test_web_workers and test_web_isolation"""


def make_client(tmp_path: Path, manual_clock: bool = False) -> TestClient:
    factory = None
    if manual_clock:  # the run completes at once: sleeping advances the clock
        def factory(url: str) -> Any:  # precise stages: the twin's grasp holds
            return station_from_url(url, clock=ManualClock(),
                                    limits=StageLimits(repeatability=0.1e-6))
    return TestClient(create_app(run_dir=tmp_path, station_factory=factory, budgets=BUSY),
                      base_url=LOCAL,
                      headers=PAGE)


def planned(c: TestClient, velocity: str | None = None) -> str:
    scene = c.get("/api/examples/paper_220um").json()["scene"]
    if velocity:
        scene["stages"]["velocity"] = velocity
    r = c.post("/api/plan", json={"scene": scene})
    assert r.status_code == 200, r.text
    out: str = r.json()["id"]
    return out


def wait_for(fn: Any, timeout: float = 120.0) -> Any:
    """Poll for an event; the deadline is generous (a campaign process starts, a cancel
    lets its running chunks finish): the machine may be busy. A hang still fails."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = fn()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError("timed out")


def sse(text: str) -> list[tuple[str, dict[str, Any]]]:
    out = []
    for block in text.strip().split("\n\n"):
        lines = dict(line.split(": ", 1) for line in block.splitlines())
        out.append((lines.get("event", "message"), json.loads(lines["data"])))
    return out


# ---------------------------------------------------------------- station

def test_station_needs_a_connection(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    st = c.get("/api/station").json()
    assert st["connected"] is False and st["axes"] == []
    for method, path in (("post", "/api/station/estop"), ("get", "/api/station/camera.png"),
                         ("get", "/api/station/runs/abc"), ("get", "/api/station/runs/abc/log")):
        r = getattr(c, method)(path)
        assert r.status_code == 409 and "connect" in r.json()["error"]
    r = c.post("/api/station/runs", json={"plan_id": "x"})
    assert r.status_code in (404, 409)


@pytest.mark.parametrize("url", ["ftp://host", "sim://x", "smaract-ctl:///dev/ttyUSB0",
                                 "mcs+serial:///dev/ttyS0",
                                 "/etc/passwd", "", "mcs://127.0.0.1:99999",
                                 "mcs://127.0.0.1:abc", "mcs2://[::1", "mcs://h:0"])
def test_station_urls_refused(tmp_path: Path, url: str) -> None:
    r = make_client(tmp_path).post("/api/station/connect", json={"url": url})
    assert r.status_code == 422 and "url" in r.json()["error"].split(":")[0]


def test_unreachable_controller_is_one_line_400(tmp_path: Path) -> None:
    r = make_client(tmp_path).post("/api/station/connect", json={"url": "mcs://127.0.0.1:9"})
    assert r.status_code == 400, r.text
    assert "\n" not in r.json()["error"]


def test_run_on_simulated_station_completes_with_log(tmp_path: Path) -> None:
    c = make_client(tmp_path, manual_clock=True)
    pid = planned(c)
    st = c.post("/api/station/connect", json={"url": "sim"}).json()
    assert st["connected"] and len(st["axes"]) == 6 and st["all_stopped"]
    png = c.get("/api/station/camera.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    run = c.post("/api/station/runs", json={"plan_id": pid}).json()
    done = wait_for(lambda: (r := c.get(f"/api/station/runs/{run['id']}").json())["status"]
                    != "running" and r)
    assert done["status"] == "completed", done
    assert done["result"]["tracking_um"]["finger 1 x"]["rms"] < 20
    twin = done["result"]["object"]  # the digital twin: object simulated under measured bases
    assert twin["success"] and twin["text"] == "success", twin
    stream = sse(c.get(f"/api/station/runs/{run['id']}/stream").text)
    assert stream[-1][0] == "end" and stream[-1][1]["status"] == "completed"
    log = c.get(f"/api/station/runs/{run['id']}/log").json()
    assert log[0]["type"] == "header" and log[-1]["type"] == "final"
    assert not any(r["type"] == "measured" for r in log)
    full = c.get(f"/api/station/runs/{run['id']}/log", params={"everything": "true"}).json()
    assert sum(r["type"] == "measured" for r in full) > 100
    final = c.get("/api/station").json()
    assert final["all_stopped"] and final["run"]["status"] == "completed"
    x1 = final["axes"][0]["position_um"]
    assert x1 == pytest.approx(done["progress"]["positions_um"][0], abs=5)
    assert c.get("/api/station/camera.png").status_code == 200
    assert c.post("/api/station/runs", json={"plan_id": "nope"}).status_code == 404
    assert c.get("/api/station/runs/nope").status_code == 404
    assert c.post("/api/station/runs", json={"plan_id": pid, "period_s": 5}).status_code == 422


def test_emergency_stop_halts_every_axis_and_is_logged(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    # Slow stages: the real-clock run shares this busy process, and a late control tick at
    # full speed may trip the 20 µm following error before the stop is pressed.
    pid = planned(c, velocity="0.2 mm/s")
    c.post("/api/station/connect", json={"url": "sim"})
    run = c.post("/api/station/runs", json={"plan_id": pid}).json()
    rid = run["id"]
    moving = wait_for(lambda: (r := c.get(f"/api/station/runs/{rid}").json())["status"]
                      != "running" or (r["progress"]["fraction"] > 0.01 and r))
    assert moving is not True and moving["status"] == "running", moving
    busy = c.post("/api/station/runs", json={"plan_id": pid})
    assert busy.status_code == 409 and "in progress" in busy.json()["error"]
    assert c.post("/api/station/connect", json={"url": "sim"}).status_code == 409
    stop = c.post("/api/station/estop").json()
    assert stop["stopped"] and stop["run_id"] == rid and not stop["failures"]
    if stop["ending"]:  # answered before the run's thread ended: no axes read yet
        assert stop["axes"] == []
        wait_for(lambda: c.get(f"/api/station/runs/{rid}").json()["status"] != "running")
    ended = c.get("/api/station").json()
    assert all(not a["moving"] for a in ended["axes"])
    before = [a["position_um"] for a in ended["axes"]]
    time.sleep(0.3)
    after = c.get("/api/station").json()
    assert after["all_stopped"]
    assert [a["position_um"] for a in after["axes"]] == pytest.approx(before, abs=0.01)
    assert after["run"]["status"] == "fault"
    assert "emergency stop" in after["run"]["message"]
    log = c.get(f"/api/station/runs/{rid}/log").json()
    stops = [r for r in log if r.get("kind") == "stop_all"]
    assert len(stops) == 1 and stops[0]["reason"] == "emergency stop (operator)"
    assert log[-1]["type"] == "final" and log[-1]["status"] == "fault"
    held = c.get(f"/api/station/runs/{rid}").json()["result"]["object"]
    assert held["success"] is False  # stopped mid-plan: the object is not at its target
    idle = c.post("/api/station/estop").json()  # idle: stops the stages directly
    assert idle["stopped"] and idle["run_id"] == rid


# ---------------------------------------------------------------- campaign

def scene_of(c: TestClient) -> dict[str, Any]:
    out: dict[str, Any] = c.get("/api/examples/paper_220um").json()["scene"]
    return out


def test_campaign_parameters(tmp_path: Path) -> None:
    ps = make_client(tmp_path).get("/api/campaigns/parameters").json()
    assert {"friction", "substrate_adhesion"} <= {p["name"] for p in ps}


def test_campaign_runs_streams_and_charts(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    pid = planned(c)
    table = {"trials": 4, "seed": 3,
             "vary": {"friction": {"dist": "uniform", "low": 0.26, "high": 0.32}}}
    job = c.post("/api/campaigns", json={"scene": scene_of(c), "campaign": table,
                                         "plan_id": pid}).json()
    assert job["status"] == "running" and job["progress"]["total"] == 4
    events = sse(c.get(f"/api/campaigns/{job['id']}/stream").text)
    assert events[-1][0] == "end"
    end = events[-1][1]
    assert end["status"] == "completed" and end["progress"]["done"] == 4
    assert end["progress"]["trials_per_s"] > 0
    rates = end["result"]["rates"]
    assert rates[0]["parameter"] == "friction" and sum(rates[0]["trials"]) == 4
    assert end["result"]["summary"]["completed"] == 4
    assert c.get(f"/api/campaigns/{job['id']}").json()["status"] == "completed"


def test_campaign_cancel_keeps_finished_trials(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    job = c.post("/api/campaigns", json={"scene": scene_of(c), "campaign": {
        "trials": 400, "vary": {"friction": {"dist": "uniform", "low": 0.26, "high": 0.32}}},
    }).json()
    wait_for(lambda: c.get(f"/api/campaigns/{job['id']}").json()["progress"]["done"] >= 1)
    c.post(f"/api/campaigns/{job['id']}/cancel")
    end = wait_for(lambda: (j := c.get(f"/api/campaigns/{job['id']}").json())["status"]
                   != "running" and j)
    assert end["status"] == "cancelled"
    assert 1 <= end["progress"]["done"] < 400
    assert end["result"]["summary"]["interrupted"] is True


@pytest.mark.parametrize(("campaign", "extra", "expect"), [
    ({"trials": 10**6}, {}, "campaign.trials"),
    ({"vary": {"colour": 1}}, {}, "colour"),
    ({"sweep": {"friction": {"from": 0.1, "to": 0.3, "steps": 10**9}}}, {},
     "campaign.sweep.friction"),
    ({"trials": 0}, {}, "campaign.trials"),
    ({}, {"workers": 0}, "body.workers"),
    ({}, {"workers": 64}, "workers"),
    ({}, {"plan_id": "nope"}, "not known"),
    ({}, {"spec": {}}, "body.spec: is not a known field"),
])
def test_campaign_refusals(tmp_path: Path, campaign: dict[str, Any], extra: dict[str, Any],
                           expect: str) -> None:
    c = make_client(tmp_path)
    r = c.post("/api/campaigns", json={"scene": scene_of(c), "campaign": campaign, **extra})
    assert 400 <= r.status_code < 500, r.text
    assert expect in r.json()["error"]


def test_unknown_campaign_is_404(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    for path in ("/api/campaigns/nope", "/api/campaigns/nope/stream"):
        assert c.get(path).status_code == 404
    assert c.post("/api/campaigns/nope/cancel").status_code == 404


def test_shutdown_stops_a_running_plan(tmp_path: Path) -> None:
    app = create_app(run_dir=tmp_path, budgets=BUSY)
    with TestClient(app, base_url=LOCAL, headers=PAGE) as c:  # runs the app's lifespan
        pid = planned(c, velocity="0.2 mm/s")
        c.post("/api/station/connect", json={"url": "sim"})
        rid = c.post("/api/station/runs", json={"plan_id": pid}).json()["id"]
        wait_for(lambda: c.get(f"/api/station/runs/{rid}").json()["progress"]["positions_um"])
        session = app.state.web.station
    assert app.state.web.station is None  # closed and forgotten: a restart connects anew
    run = session.runs[rid]
    assert not run.running and run.status == "fault" and "emergency stop" in run.message
    records = [json.loads(line) for line in run.log_path.read_text().splitlines()]
    assert any(r.get("kind") == "stop_all" for r in records)
    assert records[-1]["type"] == "final"


def test_run_progress_is_the_plan_time_reached(tmp_path: Path) -> None:
    # after a stall the executor resumes the plan where it was: progress follows the plan
    # time of the latest command, not the clock
    from types import SimpleNamespace

    from microdex.io.runlog import RunLog
    from microdex.web.station_session import RunJob

    log = RunLog(tmp_path / "run.jsonl")
    log.write("trajectory", t0=1.0, t1=11.0)
    log.write("measured", t=100.0, k=0, q=[0.0] * 6)
    log.write("command", t=100.0, k=0, tau=1.01, q=[0.0] * 6)
    log.write("measured", t=105.0, k=1, q=[1e-6] * 6)  # five seconds of stall
    log.write("command", t=105.0, k=1, tau=3.5, q=[0.0] * 6)
    plan = SimpleNamespace(samples=SimpleNamespace(t=[1.0, 11.0]))
    job = RunJob(id="r1", plan_id="p1", plan=plan, executor=None,  # type: ignore[arg-type]
                 log_path=tmp_path / "run.jsonl")
    progress = job.progress()
    assert progress["fraction"] == pytest.approx(0.25)
    assert progress["positions_um"] == pytest.approx([1.0] * 6)
    assert job.plan_time() == pytest.approx(3.5)
    log.close()


def test_a_session_keeps_the_last_finished_runs_and_every_running_one() -> None:
    from types import SimpleNamespace

    from microdex.web.station_session import KEPT_RUNS, Session

    session = Session("sim", station_from_url("sim", clock=ManualClock()))
    jobs = {f"r{i}": SimpleNamespace(running=i == 0) for i in range(KEPT_RUNS + 5)}
    for run_id, job in jobs.items():
        session.add(run_id, job)  # type: ignore[arg-type]
    finished = [f"r{i}" for i in range(1, KEPT_RUNS + 5)]
    assert list(session.runs) == ["r0", *finished[-KEPT_RUNS:]]
    assert session.run is jobs[finished[-1]]


def test_a_job_that_fails_after_its_run_ends_as_an_error_not_running() -> None:
    """`BackgroundJob`: an exception in `_completed` (a run's twin simulation, say) is
    reported as one line; the job never stays "running" after its thread has ended."""
    from dataclasses import dataclass

    from microdex.web.background import BackgroundJob, Outcome

    @dataclass(kw_only=True)
    class TwinBreaks(BackgroundJob):
        def _run(self) -> Outcome:
            return "completed", None, {"moved": True}

        def _completed(self, result: dict[str, Any] | None) -> dict[str, Any] | None:
            raise ValueError("the twin broke")

    job = TwinBreaks(id="j1")
    job.start()
    assert job.thread is not None
    job.thread.join(timeout=60)
    assert not job.running
    assert (job.status, job.message) == ("error", "unexpected ValueError: the twin broke")
