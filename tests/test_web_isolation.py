"""No request can delay the station's control loop or the emergency stop: heavy work runs in
worker processes with time budgets (`microdex.web.workers`)."""

from __future__ import annotations

import contextlib
import itertools
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from microdex.io.runlog import read_log
from microdex.web.server import free_port

PAGE = {"X-Microdex": "1"}
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
# 2 periods = 160 ms: room for a busy, shared 2-core machine (whose memory the hostile work
# also loads: up to 0.14 s seen at 50 ms with other engineers' jobs), not for a 6.9 s freeze
PERIOD = 0.08
HOSTILE = EXAMPLE.read_text(encoding="utf-8").replace('"220 um"', '"10**10**7 um"')
"""the issue's upload: pint evaluates the expression, 6.9 s of one core"""


@pytest.fixture(scope="module")
def emulated() -> Iterator[str]:
    """`microdex emulate mcs2 --referenced` in its own process; yields its station URL."""
    proc = subprocess.Popen([sys.executable, "-c", "from microdex.cli import app; app()",
                             "emulate", "mcs2", "--referenced"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        yield proc.stdout.readline().strip()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)


def wait_for(fn: Any, timeout: float = 60.0, poll: float = 0.2) -> Any:
    """Poll `fn` until true (gently: the machine is shared with the loop under test)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = fn()
        if got:
            return got
        time.sleep(poll)
    raise AssertionError("timed out")


def tick_records(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The control ticks of a run log (not the half-period reads, not the final read)."""
    return [x for x in records
            if x["type"] == "measured" and not x.get("half") and not x.get("final")]


FLOOD = """
import json, sys, time, httpx
url, text = sys.argv[1], sys.stdin.read()
with httpx.Client(base_url=url, headers={"X-Microdex": "1"}, timeout=120) as c:
    for _ in range(100_000):
        t0 = time.perf_counter()
        r = c.post("/api/scenes/upload", files={"file": ("hostile.toml", text.encode(),
                                                          "text/plain")})
        print(json.dumps({"status": r.status_code, "error": r.json().get("error"),
                          "seconds": time.perf_counter() - t0}), flush=True)
"""
"""hostile uploads one after the other until killed, each answer a JSON line"""


def attacker(url: str, out: Path) -> subprocess.Popen[str]:
    """A flood of hostile uploads from a process of its own, its answers into `out`: an
    attacker (a browser page) does not share the measuring client's interpreter lock."""
    with out.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-c", FLOOD, url], stdin=subprocess.PIPE,
                                stdout=f, text=True)
    assert proc.stdin is not None
    proc.stdin.write(HOSTILE)
    proc.stdin.close()
    return proc


def answers_in(out: Path) -> list[dict[str, Any]]:
    """The answers a flood received (a line cut by its end is skipped)."""
    lines = out.read_text().splitlines() if out.exists() else []
    return [json.loads(x) for x in lines if x.endswith("}")]


@contextlib.contextmanager
def server(run_dir: Path) -> Iterator[str]:
    """The web app in a process of its own, as `microdex serve` runs it (the test's own
    polling must not share the control loop's interpreter); yields its URL."""
    port = free_port()
    code = ("import sys, uvicorn; from pathlib import Path; from microdex.web import create_app;"
            " from microdex.web.state import Budgets; uvicorn.run(create_app(run_dir="
            "Path(sys.argv[1]), budgets=Budgets(scene=4.0)), host='127.0.0.1', "
            "port=int(sys.argv[2]), log_level='warning')")
    proc = subprocess.Popen([sys.executable, "-c", code, str(run_dir), str(port)])
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: up(url))
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def up(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/health").status_code == 200
    except httpx.TransportError:
        return False


ATTEMPTS = 3
"""runs under attack, until one e-stop answers within 50 ms: the OS may leave the server
unscheduled for tens of ms beside two CPU-bound processes (16 ms median, 2 of 10 runs over
50 ms), whereas an e-stop behind the hostile work would take seconds every time"""


def test_a_hostile_upload_during_a_run_delays_neither_the_loop_nor_the_estop(
        emulated: str, tmp_path: Path) -> None:
    with server(tmp_path) as url:
        c = httpx.Client(base_url=url, headers=PAGE, timeout=60)
        scene = c.get("/api/examples/paper_220um").json()["scene"]
        scene["stages"]["velocity"] = "0.1 mm/s"  # 8 um a period; a run of 27 s, stopped
        # long before; corners cut by 0.36 um between its setpoints (1 um is refused)
        scene["stages"]["acceleration"] = "0.5 mm/s^2"
        plan_id = c.post("/api/plan", json={"scene": scene}).json()["id"]
        assert c.post("/api/station/connect", json={"url": emulated}).status_code == 200
        estops = []
        for attempt in range(ATTEMPTS):
            estops.append(attacked_run(c, plan_id, tmp_path, tmp_path / f"attempt-{attempt}"))
            if estops[-1] < 0.05:
                break
    assert min(estops) < 0.05, estops


def attacked_run(c: httpx.Client, plan_id: str, run_dir: Path, out_dir: Path) -> float:
    """One station run (its log in `run_dir`) with both workers on hostile uploads, stopped by
    the e-stop: the loop's tick gaps and the uploads' answers checked; the e-stop's answer
    time returned."""
    out_dir.mkdir()
    r = c.post("/api/station/runs", json={"plan_id": plan_id, "period_s": PERIOD})
    assert r.status_code == 200, r.text
    log = run_dir / f"run-{r.json()['id']}.jsonl"

    def ticks() -> list[dict[str, Any]]:
        return tick_records(read_log(log)) if log.exists() else []

    wait_for(lambda: len(ticks()) >= 10)  # the loop runs
    outs = [out_dir / f"flood-{i}.jsonl" for i in range(2)]
    hostile = [attacker(str(c.base_url), out) for out in outs]
    try:
        # both workers on it (while pint evaluates such strings; refused at once otherwise)
        wait_for(lambda: c.get("/api/health").json()["jobs_running"] == 2
                 or any(answers_in(out) for out in outs))
        before = len(ticks())
        attacked = time.time()
        wait_for(lambda: len(ticks()) >= before + 25)  # 2 s of control under attack
        t0, stopped_at = time.perf_counter(), time.time()
        stop = c.post("/api/station/estop")
        estop_s = time.perf_counter() - t0
    finally:
        for p in hostile:
            p.kill()
            p.wait(timeout=30)
    answers = [a for out in outs for a in answers_in(out)]
    assert stop.status_code == 200 and stop.json()["stopped"] is True
    run = wait_for(lambda: (x := c.get(f"/api/station/runs/{r.json()['id']}").json())
                   ["status"] != "running" and x)
    records = read_log(log)
    tick_t = [x["t"] for x in tick_records(records)]
    gaps = [b - a for a, b in itertools.pairwise(tick_t)]
    print(f"ticks {len(tick_t)}, largest gap {max(gaps) * 1e3:.1f} ms (period "
          f"{PERIOD * 1e3:.0f} ms), e-stop answered in {estop_s * 1e3:.1f} ms, uploads "
          f"{[(a['status'], round(a['seconds'], 2)) for a in answers]}")
    assert len(tick_t) >= 35
    worst = max(itertools.pairwise(tick_records(records)), key=lambda p: p[1]["t"] - p[0]["t"])
    print(f"worst gap ends {worst[1]['wall'] - attacked:.2f} s after the attack began, "
          f"{worst[1]['wall'] - stopped_at:.2f} s after the stop was sent")
    assert max(gaps) < 2 * PERIOD, (max(gaps), sorted(gaps)[-5:])
    assert any(x["type"] == "event" and x.get("kind") == "stop_all" for x in records)
    assert run["status"] in ("fault", "error") and "emergency stop" in str(run["message"])
    assert answers
    for a in answers:  # a clear one-line refusal: bad input, or the budget's 503
        assert a["status"] in (422, 503), a
        assert "\n" not in a["error"]
        assert a["status"] == 422 or "time budget of 4 s" in a["error"], a
    return estop_s
