"""Benchmark: the web dashboard on localhost in headless Chromium; prints medians.

* page load: navigation until the page is usable (examples listed, paper_220 loaded,
  station state shown: `body[data-ready]`), in a fresh browser context each time (cold
  cache) and by reloading one context (warm cache: plotly.min.js and V8's code cache);
  also when plotly.js is ready (it is loaded after the page is usable).
* plan + simulate round trip from the page for paper_220: click "Plan", wait for the phase
  table, click "Simulate", wait for "success" with the three force traces drawn.
* emergency stop during a run on the simulated station (50 ms period): the answer's round
  trip, with idle workers and with both workers busy on hostile uploads (`10**10**7 um`).

Target: under 1 s each. Needs Debian's Chromium at /usr/bin/chromium.

    .venv/bin/python benchmarks/bench_web.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import sync_playwright

from microdex.web import create_app
from microdex.web.server import background

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
READY = "body[data-ready='1']"
PAGE = {"X-Microdex": "1"}
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
HOSTILE = EXAMPLE.read_text(encoding="utf-8").replace('"220 um"', '"10**10**7 um"')


def timed(fn: Callable[[], None]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def report(name: str, times: list[float]) -> None:
    med = statistics.median(times)
    print(f"{name:44s} median {med * 1e3:7.1f} ms  (min {min(times) * 1e3:6.1f}, "
          f"max {max(times) * 1e3:6.1f}, n = {len(times)})  "
          f"{'under' if med < 1.0 else 'OVER'} 1 s")


def cold_loads(browser: Any, url: str, repeat: int) -> tuple[list[float], list[float]]:
    ready, plotly = [], []
    for _ in range(repeat):
        ctx = browser.new_context()
        page = ctx.new_page()
        t0 = time.perf_counter()
        page.goto(url)
        page.wait_for_selector(READY)
        ready.append(time.perf_counter() - t0)
        page.wait_for_selector("body[data-plotly='1']", timeout=30_000)
        plotly.append(time.perf_counter() - t0)
        ctx.close()
    return ready, plotly


def round_trip(page: Any) -> None:
    page.click("#tabs button[data-tab=plan]")
    page.click("#plan-btn")
    page.wait_for_function("document.querySelectorAll('#plan-phases tr').length > 1")
    page.click("#tabs button[data-tab=simulate]")
    page.click("#sim-btn")
    page.wait_for_selector("#sim-outcome.success")
    page.wait_for_function(
        "document.querySelectorAll('#force-plot .scatterlayer .trace').length === 3")


def estop_latency(url: str, hostile: bool, repeat: int) -> list[float]:
    """Round trips of POST /api/station/estop, each during a fresh run (simulated station)."""
    import threading

    c = httpx.Client(base_url=url, headers=PAGE, timeout=120)
    scene = c.get("/api/examples/paper_220um").json()["scene"]
    scene["stages"]["velocity"] = "0.2 mm/s"
    plan_id = c.post("/api/plan", json={"scene": scene}).json()["id"]
    c.post("/api/station/connect", json={"url": "sim"})
    out = []
    for _ in range(repeat):
        rid = c.post("/api/station/runs", json={"plan_id": plan_id, "period_s": 0.05}
                     ).json()["id"]
        uploads = [threading.Thread(target=lambda: httpx.post(
            f"{url}/api/scenes/upload", headers=PAGE, timeout=120,
            files={"file": ("h.toml", HOSTILE.encode())})) for _ in range(2 if hostile else 0)]
        for t in uploads:
            t.start()
        while c.get("/api/health").json()["jobs_running"] < len(uploads):
            time.sleep(0.05)
        time.sleep(1.0)  # the run goes on under load
        out.append(timed(lambda: c.post("/api/station/estop").raise_for_status() and None))
        while c.get(f"/api/station/runs/{rid}").json()["status"] == "running":
            time.sleep(0.05)
        for t in uploads:
            t.join()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if not Path(CHROMIUM).exists():
        print(f"web benchmark skipped: no Chromium at {CHROMIUM} (apt install chromium)")
        return
    with tempfile.TemporaryDirectory() as runs, \
            background(create_app(run_dir=Path(runs))) as url, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            cold_loads(browser, url, 1)  # warm the server (imports, first plan of examples)
            ready, plotly = cold_loads(browser, url, args.repeat)
            report("page load, cold cache (usable)", ready)
            report("page load, cold cache (plotly.js ready)", plotly)
            ctx = browser.new_context()
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_selector(READY)
            warm, warm_plotly = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                page.reload()
                page.wait_for_selector(READY)
                warm.append(time.perf_counter() - t0)
                page.wait_for_selector("body[data-plotly='1']", timeout=30_000)
                warm_plotly.append(time.perf_counter() - t0)
            report("page load, warm cache (usable)", warm)
            report("page load, warm cache (plotly.js ready)", warm_plotly)
            round_trip(page)  # first one draws the plots from scratch
            trips = []
            for _ in range(args.repeat):
                page.evaluate("document.getElementById('plan-phases').replaceChildren()")
                trips.append(timed(lambda: round_trip(page)))
            report("plan + simulate paper_220 from the page", trips)
            ctx.close()
            report("e-stop during a run, workers idle", estop_latency(url, False, args.repeat))
            report("e-stop during a run, workers on hostile input",
                   estop_latency(url, True, 3))
        finally:
            browser.close()


if __name__ == "__main__":
    main()
