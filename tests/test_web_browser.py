"""End to end in headless Chromium (Debian's, through Playwright's sync API).

The app runs under uvicorn in a thread on 127.0.0.1 (a free port) and is stopped at the end.
Screenshots go to a folder under pytest's tmp dir; with MICRODEX_SCREENSHOTS=DIR they are
also copied there (docs/screenshots/ for the README).
"""

from __future__ import annotations

import math
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from station_contract import StallingClock

from microdex.web import create_app
from microdex.web.server import background
from microdex.web.state import Budgets

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(),
                       reason="needs Debian's Chromium at /usr/bin/chromium "
                              "(apt install chromium)"),
]


SLOW_HOST = Budgets(scene=120.0, plan=240.0, simulate=240.0)
"""the workers run at nice 10: on a loaded machine a design can pass the default 10 s
budget (the budgets' own tests: test_web_isolation.py)"""
WAIT_MS = int(SLOW_HOST.plan * 1000)
"""The longest a page waits for anything (ms): the server's own limit on a plan or a
simulation, so that a loaded host's slow answer is awaited, not taken for a missing one."""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    app = create_app(run_dir=tmp_path_factory.mktemp("runs"), budgets=SLOW_HOST)
    with background(app) as url:
        yield url


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    d = tmp_path_factory.mktemp("screenshots")
    yield d
    target = os.environ.get("MICRODEX_SCREENSHOTS")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        for p in sorted(d.glob("*.png")):
            shutil.copy(p, Path(target) / p.name)


def open_page(browser: Any, url: str) -> tuple[Any, Any, list[str]]:
    """A fresh browser context on the page at `url`, once it is ready; (context, page, the
    page's script errors as they come)."""
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    ctx.set_default_timeout(WAIT_MS)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(url)
    pg.wait_for_selector("body[data-ready='1']")
    return ctx, pg, errors


@pytest.fixture
def page(browser: Any, server: str) -> Iterator[Any]:
    ctx, pg, errors = open_page(browser, server)
    yield pg
    ctx.close()
    assert not errors, errors


def tab(page: Any, name: str) -> None:
    page.click(f"#tabs button[data-tab={name}]")


def wait_status(page: Any, text: str) -> None:
    """Wait until the station status shows `text`; on time-out, say what it shows."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.wait_for_function(
            f"document.querySelector('#st-status').textContent.includes({text!r})")
    except PlaywrightTimeout:
        raise AssertionError(f"status {page.inner_text('#st-status')!r}, "
                             f"error {page.text_content('#error')!r}") from None


def plan_paper_220(page: Any) -> None:
    assert page.input_value("#example") == "paper_220um"
    tab(page, "plan")
    page.click("#plan-btn")
    page.wait_for_selector("#plan-phases tr >> nth=9")


def test_plan_and_simulate_paper_220(page: Any, shots: Path) -> None:
    page.screenshot(path=shots / "scene.png", full_page=True)
    tab(page, "design")
    page.click("#design-btn")
    page.wait_for_selector("#design-limits tr >> nth=4")
    assert "all limits satisfied" in page.inner_text("#design-status")
    plan_paper_220(page)
    assert page.locator("#plan-checks tr.bad").count() == 0
    # 450 µN is below what the stages' relative error demands: shown, the plan still made
    assert page.locator("#plan-checks tr.warn").count() == 1
    assert "WARNING: grasp force with stage error (2)" in page.inner_text("#plan-status")
    page.wait_for_selector("#base-plot .scatterlayer .trace >> nth=5")
    n = int(page.get_attribute("#plan-slider", "max"))
    page.fill("#plan-slider", str(n // 2))
    page.dispatch_event("#plan-slider", "input")
    assert "regrasp" in page.inner_text("#plan-time") or "rotate" in page.inner_text(
        "#plan-time")
    theta0 = page.get_attribute("#anim-body", "transform")
    page.fill("#plan-slider", str(n))
    page.dispatch_event("#plan-slider", "input")
    assert page.get_attribute("#anim-body", "transform") != theta0
    assert "180.0°" in page.inner_text("#plan-time")
    page.fill("#plan-slider", str(n // 2))
    page.dispatch_event("#plan-slider", "input")
    page.screenshot(path=shots / "plan.png", full_page=True)

    tab(page, "simulate")
    page.click("#sim-btn")
    page.wait_for_selector("#sim-outcome.success")
    assert page.inner_text("#sim-outcome") == "success"
    page.wait_for_selector("#force-plot .scatterlayer .trace >> nth=2")
    assert page.locator("#force-plot .scatterlayer .trace").count() == 3
    assert page.evaluate("document.getElementById('force-plot').data.length") == 3
    names = page.evaluate("document.getElementById('force-plot').data.map(d => d.name)")
    assert names == ["finger 1", "finger 2", "finger 3"]
    shaded = page.evaluate("document.getElementById('force-plot').layout.shapes.length")
    assert shaded >= 8  # one band per phase
    assert page.locator("#sim-events tr").count() > 5
    page.select_option("#force-comp", "y")
    page.wait_for_function(
        "document.getElementById('force-plot').layout.yaxis.title.text.startsWith('f_y')")
    page.screenshot(path=shots / "simulate.png", full_page=True)


def test_station_run_and_emergency_stop(page: Any, server: str, shots: Path) -> None:
    # Stages at 0.2 mm/s, so that the approach lasts long enough for the operator's button
    # (the simulated station runs on the real clock in this process; a stalled tick holds
    # the schedule rather than tripping the following error).
    page.fill("#f-stages-velocity", "0.2 mm/s")
    page.click("#apply-params")
    page.wait_for_function("window.microdex.scene.stages.velocity === '0.2 mm/s'")
    plan_paper_220(page)
    tab(page, "station")
    page.click("#st-connect")
    page.wait_for_selector("#st-axes tr >> nth=6")
    page.click("#st-run")
    page.wait_for_function(
        "/running · [1-9][0-9]? %/.test(document.querySelector('#st-status').textContent)")
    first = page.inner_text("#st-axes")
    page.wait_for_function(f"document.querySelector('#st-axes').innerText !== {first!r}")
    page.wait_for_function("document.getElementById('st-camera').naturalWidth === 320")
    page.screenshot(path=shots / "station-run.png", full_page=True)

    # The worst order of replies: the stream reports the run's end, then the stop replies,
    # then the status that the end asked for arrives; the stop's confirmation must stay.
    def late(delay: float) -> Any:
        def handler(route: Any) -> None:
            reply = route.fetch()
            time.sleep(delay)
            route.fulfill(response=reply)
        return handler

    page.route("**/api/station/estop", late(1.0))
    page.route("**/api/station", late(2.0))
    page.click("#st-estop")  # early in the approach: the axes are moving
    wait_status(page, "EMERGENCY STOP")
    assert "all axes stopped" in page.inner_text("#st-status")
    page.wait_for_selector("#st-log tr.bad")
    log_text = page.inner_text("#st-log")
    assert "stop_all" in log_text and "emergency stop (operator)" in log_text
    assert "fault: emergency stop" in log_text
    assert page.inner_text("#st-axes").count("stopped") == 6

    with httpx.Client(base_url=server) as api:  # the same server, outside the page
        st = api.get("/api/station").json()
        assert st["all_stopped"] and st["run"]["status"] == "fault"
        before = [a["position_um"] for a in st["axes"]]
        time.sleep(0.3)
        after = [a["position_um"] for a in api.get("/api/station").json()["axes"]]
        assert after == pytest.approx(before, abs=0.01)
        log = api.get(f"/api/station/runs/{st['run']['id']}/log").json()
        assert [r["reason"] for r in log if r.get("kind") == "stop_all"] == \
            ["emergency stop (operator)"]
    time.sleep(0.5)
    page.screenshot(path=shots / "station-estop.png", full_page=True)


def test_bad_input_shows_the_one_line_message(page: Any, tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[object]\nshape = \"square\"\nside = \"220 kg\"\n", encoding="utf-8")
    page.set_input_files("#upload-file", str(bad))
    page.wait_for_selector("#error:not([hidden])")
    assert page.inner_text("#error").startswith("error: ")
    assert "object.side" in page.inner_text("#error") or "section" in page.inner_text("#error")
    page.fill("#f-fingers-radius", "3.5 parsec s")
    page.click("#apply-params")
    page.wait_for_function(
        "document.getElementById('error').textContent.includes('fingers.radius')")
    page.fill("#f-fingers-radius", "40 um")
    tab(page, "plan")
    page.click("#plan-btn")
    page.wait_for_function(
        "document.getElementById('error').textContent.includes('finger radius')")
    assert "\n" not in page.inner_text("#error")


def test_campaign_live_progress_and_charts(page: Any, shots: Path) -> None:
    tab(page, "campaign")
    page.fill("#camp-spec", '{"trials": 6, "seed": 2, "vary": {"friction": '
                            '{"dist": "uniform", "low": 0.26, "high": 0.34}}}')
    page.click("#camp-start")
    page.wait_for_function(
        "document.getElementById('camp-progress').textContent.includes('trials/s')")
    page.wait_for_selector("#camp-chart-0 .scatterlayer .trace")
    assert "completed: 6/6 trials" in page.inner_text("#camp-progress")
    assert "trials succeeded" in page.inner_text("#camp-summary")
    page.screenshot(path=shots / "campaign.png", full_page=True)


# ---------------------------------------------------------------- issue 16: the web page

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def no_error(page: Any) -> None:
    assert page.is_hidden("#error"), page.text_content("#error")


def test_campaign_example_loads_and_toml_campaigns_run(page: Any, tmp_path: Path) -> None:
    page.select_option("#example", "campaign_paper_220")
    page.click("#load-example")
    page.wait_for_function(
        "document.getElementById('scene-badge').textContent === 'scene: campaign_paper_220'")
    no_error(page)
    spec = page.input_value("#camp-spec")
    assert "[campaign.vary]" in spec and "trials = 1000" in spec  # the file's table, as TOML
    # the campaign file uploaded: its scene is the shipped example it names
    page.set_input_files("#upload-file", str(EXAMPLES / "campaign_paper_220.toml"))
    page.wait_for_function("document.getElementById('scene-badge').textContent === "
                           "'scene: campaign_paper_220.toml'")
    no_error(page)
    assert page.input_value("#f-object-side") == "220 µm"
    tab(page, "campaign")
    page.fill("#camp-spec", "[campaign]\ntrials = 3  # TOML, as in campaign files\nseed = 1\n\n"
                            "[campaign.vary]\nfriction = { dist = \"uniform\", low = 0.26, "
                            "high = 0.34 }\n")
    page.click("#camp-start")
    page.wait_for_function(
        "document.getElementById('camp-progress').textContent.includes('completed: 3/3')")
    no_error(page)
    page.wait_for_selector("#camp-start:not([disabled])")
    page.fill("#camp-spec", "[campaign]\ntrials = = 3\n")
    page.click("#camp-start")
    page.wait_for_selector("#error:not([hidden])")
    assert "campaign" in page.inner_text("#error") and "TOML" in page.inner_text("#error")


def test_refused_plan_clears_the_last_one_and_release_toggles(page: Any) -> None:
    plan_paper_220(page)
    tab(page, "simulate")
    page.click("#sim-btn")
    page.wait_for_selector("#sim-outcome.success")
    tab(page, "plan")
    assert page.is_checked("#plan-release")  # the example asks for release
    page.fill("#plan-rotation", "45 deg")
    page.click("#plan-btn")
    page.wait_for_selector("#plan-status.failure")
    status = page.inner_text("#plan-status")
    assert status.startswith("refused: ") and "task.release = false" in status
    assert page.locator("#plan-phases tr").count() == 0
    assert page.locator("#plan-checks tr").count() == 0
    assert page.locator("#anim > *").count() == 0
    assert page.is_disabled("#plan-slider") and page.is_hidden("#plan-download")
    assert page.evaluate("window.microdex.plan") is None
    assert page.evaluate("document.querySelectorAll('#base-plot .trace').length") == 0
    assert page.inner_text("#sim-outcome") == ""
    assert page.locator("#sim-events tr").count() == 0
    page.uncheck("#plan-release")  # what the refusal suggests: task.release = false
    page.click("#plan-btn")
    page.wait_for_selector("#plan-phases tr >> nth=3")
    assert page.evaluate("window.microdex.plan.view.pose.at(-1)[2]") == pytest.approx(45.0)
    assert "release" not in [r.split("\t")[0] for r in
                             page.inner_text("#plan-phases").splitlines()]


def test_design_values_have_labels_and_units(page: Any) -> None:
    tab(page, "design")
    page.click("#design-btn")
    page.wait_for_selector("#design-values tr >> nth=5")
    text = page.inner_text("#design-values")
    for raw in ("contact_area_um2", "pull_off_uN", "_um", "_GPa", "N_per_m"):
        assert raw not in text
    rows = {r.split("\t")[0]: r.split("\t")[-1] for r in text.splitlines()[1:]}
    # paper_220: S = L h = 220 µm x 100 µm; F_ad = f_ad S = 10 kPa x 22000 µm² = 220 µN (14)
    assert rows["contact area S_contact"] == "22000 µm²"
    assert rows["substrate pull-off F_ad"] == "220 µN"
    assert rows["regrasp feasible (R_d ≤ μL)"] == "yes"
    assert rows["fibre stiffness k = 3EI/H_d³"].endswith(" N/m")


def test_animation_scale_bar_labels_orientation_and_report_colours(page: Any) -> None:
    from microdex.viz.series import FINGER_COLOURS

    plan_paper_220(page)
    bar = page.locator("#anim .scale-bar")
    length = abs(float(bar.get_attribute("x2")) - float(bar.get_attribute("x1")))
    label = page.text_content("#anim .scale-label") or ""
    assert label.endswith(" µm") and float(label.split()[0]) == pytest.approx(length)
    assert float(label.split()[0]) in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000)
    labels = page.locator("#anim .finger-label")
    assert labels.all_text_contents() == ["1", "2", "3"]
    fills = [labels.nth(f).get_attribute("fill") for f in range(3)]
    assert fills == list(FINGER_COLOURS)
    assert [page.locator("#anim .tip").nth(f).get_attribute("fill") for f in range(3)] == \
        list(FINGER_COLOURS)
    page.wait_for_selector("#base-plot .scatterlayer .trace >> nth=5")
    base = page.evaluate("document.getElementById('base-plot').data.map(d => d.line.color)")
    assert base == [c for c in FINGER_COLOURS for _ in range(2)]
    offset = page.evaluate("window.microdex.anim.label_offset")
    x, y = page.evaluate("window.microdex.anim.v.pose[0]")[:2]
    for f in range(3):  # each label beside its finger's tip (y down in the overlay), outwards
        tip = page.locator("#anim .tip").nth(f)
        tx, ty = float(tip.get_attribute("cx")), float(tip.get_attribute("cy"))
        lx, ly = float(labels.nth(f).get_attribute("x")), -float(labels.nth(f).get_attribute("y"))
        assert math.hypot(lx - tx, ly - ty) == pytest.approx(offset)
        assert math.hypot(lx - x, ly - y) == pytest.approx(math.hypot(tx - x, ty - y) + offset)

    def offset() -> tuple[float, float]:
        """Screen offset of the orientation mark from the object's centre."""
        out: list[float] = page.evaluate("""() => {
            const c = (e) => { const b = e.getBoundingClientRect();
                               return [b.x + b.width / 2, b.y + b.height / 2]; };
            const m = c(document.querySelector('#anim-body .orient'));
            const o = c(document.querySelector('#anim-body polygon'));
            return [m[0] - o[0], m[1] - o[1]]; }""")
        return out[0], out[1]

    dx0, dy0 = offset()
    assert math.hypot(dx0, dy0) > 3
    n = int(page.get_attribute("#plan-slider", "max"))
    page.fill("#plan-slider", str(n))
    page.dispatch_event("#plan-slider", "input")
    assert "180.0°" in page.inner_text("#plan-time")
    dx1, dy1 = offset()  # turned by 180°: the mark is on the other side of the centre
    assert (dx1, dy1) == (pytest.approx(-dx0, abs=1.0), pytest.approx(-dy0, abs=1.0))


def test_station_run_in_simulated_time(page: Any, server: str) -> None:
    plan_paper_220(page)
    tab(page, "station")
    page.check("#st-simtime")
    page.click("#st-connect")
    wait_status(page, "sim (simulated time): idle")
    page.click("#st-run")
    wait_status(page, "run completed")
    page.wait_for_selector("#st-log tr >> nth=3")
    with httpx.Client(base_url=server) as api:
        st = api.get("/api/station").json()
        assert st["simulated_time"] and st["run"]["status"] == "completed"
        log = api.get(f"/api/station/runs/{st['run']['id']}/log").json()
    events = [r for r in log if r.get("type") == "event"]
    # a ManualClock starts at 0 s; the wall clock (perf_counter) would not
    assert events[0]["kind"] == "validated" and events[0]["t"] == 0.0
    page.uncheck("#st-simtime")
    page.click("#st-connect")
    wait_status(page, "sim: idle")


def test_closed_loop_run_shows_the_supervisors_measurements(page: Any, server: str,
                                                            shots: Path) -> None:
    """The "closed loop" box: the supervisor plays the plan on the simulated station and the
    run panel shows its corrections (pose errors), the measured adhesion and the outcome,
    the camera its own frames."""
    plan_paper_220(page)
    tab(page, "station")
    page.click("#st-connect")
    page.wait_for_selector("#st-axes tr >> nth=6")
    page.check("#st-closed")
    page.click("#st-run")
    page.wait_for_selector("#st-cl:not([hidden])")
    page.wait_for_function("document.getElementById('st-camera').naturalWidth === 1024",
                           timeout=600_000)  # the supervisor's first frame
    page.wait_for_function("/run (completed|fault|error)/.test("
                           "document.querySelector('#st-status').textContent)", timeout=900_000)
    wait_status(page, "run completed")
    with httpx.Client(base_url=server) as api:
        run = api.get("/api/station").json()["run"]
        log = api.get(f"/api/station/runs/{run['id']}/log").json()
    assert run["closed_loop"] and run["status"] == "completed"
    corrections = [r for r in log if r.get("kind") == "correct"]
    (adhesion,) = [r["adhesion_kPa"] for r in log if r.get("kind") == "detached"]
    rows = [r.split("\t") for r in page.inner_text("#st-cl-table").splitlines()[1:]]
    assert len(rows) == len(corrections) >= 1
    for row, rec in zip(rows, corrections, strict=True):  # the pose error of each correction
        assert [float(x) for x in row[2:]] == pytest.approx(
            [*rec["error_um"], rec["error_deg"]], rel=1e-3, abs=1e-4)
    status = page.inner_text("#st-cl-status")
    assert f"{log[-1]['frames']} frames" in status and "ended: completed" in status
    assert f"adhesion measured {float(f'{adhesion:.4g}'):g} kPa" in status
    assert page.inner_text("#st-object").endswith("success")
    log_text = page.inner_text("#st-log")
    assert "detached" in log_text and "adhesion" in log_text and "final" in log_text
    page.screenshot(path=shots / "station-closed-loop.png", full_page=True)
    page.uncheck("#st-closed")


@pytest.fixture(scope="module")
def stalling(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, list[Any]]]:
    from microdex.station import station_from_url

    clocks: list[Any] = []

    def factory(url: str, clock: Any = None) -> Any:
        clocks.append(StallingClock())
        return station_from_url(url, clock=clocks[-1])

    app = create_app(run_dir=tmp_path_factory.mktemp("stalling"), station_factory=factory)
    with background(app) as url:
        yield url, clocks


def test_station_log_shows_schedule_holds_in_words(browser: Any,
                                                   stalling: tuple[str, list[Any]]) -> None:
    url, clocks = stalling
    ctx, page, errors = open_page(browser, url)
    plan_paper_220(page)
    tab(page, "station")
    page.click("#st-connect")
    page.wait_for_selector("#st-axes tr >> nth=6")
    page.click("#st-run")
    wait_status(page, "run ")
    page.wait_for_function("/run (completed|fault)/.test("
                           "document.querySelector('#st-status').textContent)")
    page.wait_for_selector("#st-log tr >> nth=3")
    with httpx.Client(base_url=url) as api:
        run_id = api.get("/api/station").json()["run"]["id"]
        log = api.get(f"/api/station/runs/{run_id}/log").json()
    holds = [r for r in log if r.get("kind") == "schedule_held"]
    assert len(holds) >= 5 and clocks[-1].stalls >= len(holds)
    cells = [r.split("\t") for r in page.inner_text("#st-log").splitlines()[1:]]
    assert all(len(c) == 3 and c[2].strip() for c in cells), cells  # no blank row
    held_rows = [c for c in cells if c[1] == "schedule_held"]
    assert 1 <= len(held_rows) < len(holds)  # consecutive holds fold into one row
    assert sum(int(c[2].split(" holds")[0]) if " holds" in c[2] else 1
               for c in held_rows) == len(holds)
    assert all("schedule held" in c[2] and "control loop stalled" in c[2] for c in held_rows)
    ctx.close()
    assert not errors, errors
