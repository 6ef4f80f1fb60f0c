"""The web API, endpoint by endpoint, with FastAPI's TestClient: answers and refusals."""

from __future__ import annotations

import copy
import json
import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI

with warnings.catch_warnings():  # starlette's TestClient prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from microdex.errors import InputError, MicrodexError, PlanningError
from microdex.io import load_scene, plan_from_json, scene_from_dict
from microdex.web import create_app
from microdex.web.state import Budgets
from microdex.web.toml_text import campaign_from_toml, table_toml

LOCAL = "http://127.0.0.1"
PAGE = {"X-Microdex": "1"}  # what the page sends with every request
BUSY = Budgets(scene=300.0, plan=600.0, simulate=600.0)
"""budgets for work that must finish on a busy machine: beside two CPU-bound processes the
nice-10 workers get about a tenth of a core (a 0.5 s design report took over 10 s, the
default scene budget); the budgets themselves are tested in test_web_workers and
test_web_isolation"""


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> FastAPI:
    return create_app(run_dir=tmp_path_factory.mktemp("runs"), budgets=BUSY)


@pytest.fixture(scope="module")
def client(app: FastAPI) -> TestClient:
    return TestClient(app, base_url=LOCAL, headers=PAGE)


@pytest.fixture(scope="module")
def scene(client: TestClient) -> dict[str, Any]:
    out: dict[str, Any] = client.get("/api/examples/paper_220um").json()["scene"]
    return out


@pytest.fixture(scope="module")
def plan_id(client: TestClient, scene: dict[str, Any]) -> str:
    r = client.post("/api/plan", json={"scene": scene})
    assert r.status_code == 200, r.text
    out: str = r.json()["id"]
    return out


def one_line_error(r: Any, status: int) -> str:
    assert r.status_code == status, r.text
    msg: str = r.json()["error"]
    assert msg and "\n" not in msg and "Traceback" not in msg
    return msg


# ---------------------------------------------------------------- server, page, schema

def test_health(client: TestClient) -> None:
    h = client.get("/api/health").json()
    assert h["token_required"] is False and h["version"]


def test_openapi_lists_every_endpoint(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/api/health", "/api/examples", "/api/examples/{name}", "/api/scenes/validate",
              "/api/scenes/upload", "/api/design", "/api/plan", "/api/plans/{plan_id}",
              "/api/simulate", "/api/campaigns", "/api/campaigns/parameters",
              "/api/campaigns/{job_id}", "/api/campaigns/{job_id}/cancel",
              "/api/campaigns/{job_id}/stream", "/api/station", "/api/station/connect",
              "/api/station/runs", "/api/station/runs/{run_id}",
              "/api/station/runs/{run_id}/log", "/api/station/runs/{run_id}/stream",
              "/api/station/estop", "/api/station/camera.png"):
        assert p in paths, p
    body = paths["/api/plan"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert body["$ref"].endswith("/PlanIn")
    assert client.get("/docs").status_code == 404  # Swagger UI would load from a CDN


def test_page_and_static_files(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200 and "microdex" in page.text and "app.js" in page.text
    assert "cdn" not in page.text.lower() and "https://" not in page.text
    js = client.get("/static/app.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert "https://" not in js.text
    assert client.get("/static/style.css").status_code == 200
    plotly = client.get("/static/plotly.min.js")
    assert plotly.status_code == 200 and len(plotly.content) > 1_000_000
    assert client.get("/favicon.svg").status_code == 200
    for bad in ("/static/../pyproject.toml", "/static/index.html.bak", "/static/%2e%2e%2fapp.py"):
        assert client.get(bad).status_code == 404


# ---------------------------------------------------------------- scene

def test_examples_by_name(client: TestClient) -> None:
    names = [e["name"] for e in client.get("/api/examples").json()]
    assert {"paper_220um", "paper_design", "su8_400um"} <= set(names)
    out = client.get("/api/examples/paper_220um").json()
    assert out["summary"]["edge_lengths_um"] == pytest.approx([220.0] * 4)
    assert out["scene"]["fingers"]["radius"] == "3.5 µm"
    ref = load_scene(Path(__file__).parent.parent / "examples" / "paper_220um.toml")
    got = scene_from_dict(out["scene"])
    assert got.finger.radius == pytest.approx(ref.finger.radius)
    assert got.task.rotation == pytest.approx(ref.task.rotation)


@pytest.mark.parametrize("name", ["nope", "..", "paper_220um.toml", "..%2Fpyproject"])
def test_unknown_example_is_404_never_a_path(client: TestClient, name: str) -> None:
    assert client.get(f"/api/examples/{name}").status_code == 404


def test_validate_edited_scene(client: TestClient, scene: dict[str, Any]) -> None:
    s = copy.deepcopy(scene)
    s["object"]["side"] = "300 um"
    out = client.post("/api/scenes/validate", json={"scene": s}).json()
    assert out["summary"]["edge_lengths_um"][0] == pytest.approx(300.0)


@pytest.mark.parametrize(("section", "key", "value", "expect"), [
    ("object", "side", "abc", "object.side"),
    ("fingers", "radius", "-3 um", "fingers.radius"),
    ("fingers", "radius", "3 kg", "fingers.radius"),
    ("contact", "friction", "x", "contact.friction"),
    ("object", "colour", "red", "object.colour"),
])
def test_bad_scene_values_are_one_line_422(client: TestClient, scene: dict[str, Any],
                                           section: str, key: str, value: str,
                                           expect: str) -> None:
    s = copy.deepcopy(scene)
    s[section][key] = value
    msg = one_line_error(client.post("/api/scenes/validate", json={"scene": s}), 422)
    assert msg.startswith(expect)


def test_bad_scene_shapes(client: TestClient, scene: dict[str, Any]) -> None:
    assert "[extra]" in one_line_error(
        client.post("/api/scenes/validate", json={"scene": {**scene, "extra": {}}}), 422)
    assert "[object]" in one_line_error(
        client.post("/api/scenes/validate", json={"scene": {"fingers": {}}}), 422)
    assert "scene" in one_line_error(client.post("/api/scenes/validate", json={}), 422)
    assert "unknown" not in one_line_error(
        client.post("/api/scenes/validate", json={"scene": scene, "path": "/etc"}), 422)
    r = client.post("/api/scenes/validate", content=b"{not json",
                    headers={"content-type": "application/json"})
    one_line_error(r, 422)


def test_upload_scene_file(client: TestClient, examples_dir: Path) -> None:
    raw = (examples_dir / "su8_400um.toml").read_bytes()
    r = client.post("/api/scenes/upload", files={"file": ("../../su8.toml", raw)})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["name"] == "su8.toml"  # the client's file name is only displayed
    assert out["summary"]["edge_lengths_um"][0] == pytest.approx(400.0)


def test_upload_refusals(client: TestClient, examples_dir: Path) -> None:
    raw = (examples_dir / "paper_220um.toml").read_bytes()
    big = raw + b"#" * (64 * 1024)
    assert "64 KiB" in one_line_error(
        client.post("/api/scenes/upload", files={"file": ("big.toml", big)}), 413)
    assert "not UTF-8" in one_line_error(
        client.post("/api/scenes/upload", files={"file": ("x.toml", b"\xff\xfe\x00")}), 422)
    assert "not valid TOML" in one_line_error(
        client.post("/api/scenes/upload", files={"file": ("x.toml", b"[object\nside=")}), 422)
    bad = raw.replace(b'side = "220 um"', b'side = "220 kg"')
    assert one_line_error(client.post("/api/scenes/upload", files={"file": ("x.toml", bad)}),
                          422).startswith("object.side")
    assert "file" in one_line_error(client.post("/api/scenes/upload"), 422)


@pytest.mark.parametrize("tail", [b"a" + b".a" * 25_000 + b" = 1\n",
                                  b"[fingers" + b".a" * 25_000 + b"]\n"])
def test_an_uploaded_key_dotted_beyond_the_depth_budget_is_refused_before_parsing(
        client: TestClient, examples_dir: Path, tail: bytes) -> None:
    """A 50 KB upload of one dotted key kept a worker parsing until the server's time
    budget stopped it (503): tomllib's time is quadratic in a key's parts."""
    raw = (examples_dir / "paper_220um.toml").read_bytes() + tail
    msg = one_line_error(client.post("/api/scenes/upload", files={"file": ("d.toml", raw)}),
                         422)
    assert "budget depth" in msg and "25001 deep" in msg and "d.toml" in msg, msg


def test_campaign_files_give_their_scene_and_table(client: TestClient,
                                                  examples_dir: Path) -> None:
    raw = (examples_dir / "campaign_paper_220.toml").read_bytes()
    table = tomllib.loads(raw.decode())["campaign"]
    for r in (client.get("/api/examples/campaign_paper_220"),
              client.post("/api/scenes/upload", files={"file": ("c.toml", raw)})):
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["scene"]["object"]["side"] == "220 µm" and out["campaign"] == table
        assert tomllib.loads(out["campaign_toml"])["campaign"] == table  # the same, as TOML
    other = raw.replace(b'scene = "paper_220um.toml"', b'scene = "mine.toml"')
    msg = one_line_error(client.post("/api/scenes/upload", files={"file": ("c.toml", other)}),
                         422)
    assert msg.startswith("c.toml: scene") and "'mine.toml'" in msg and "shipped" in msg


@pytest.mark.parametrize("table", [
    {"trials": 1, "seed": 0, "vary": {"friction": {"dist": "uniform", "low": 0.2,
                                                   "high": 0.3}}, "name": "x y", "on": True},
    {"trials": 2, "sweep": {"friction": [0.2, 0.25, 1e-06]}, "weird key": {"a.b": "ü\"q"}},
])
def test_campaign_table_toml_round_trip(table: dict[str, Any]) -> None:
    text = table_toml("campaign", table)
    assert tomllib.loads(text) == {"campaign": table}
    assert campaign_from_toml(text) == table
    assert campaign_from_toml(text.split("\n", 1)[1]) == table  # the keys without [campaign]


def test_campaign_toml_refusals() -> None:
    with pytest.raises(InputError, match=r"^campaign is not valid TOML \("):
        campaign_from_toml("trials = = 3")
    with pytest.raises(InputError, match=r"^campaign: 'int' must be a table"):
        campaign_from_toml("campaign = 3")
    with pytest.raises(InputError, match=r"^campaign\.seed is given twice"):
        campaign_from_toml("seed = 1\n[campaign]\nseed = 2\n")


def test_simulated_time_is_for_sim_only(client: TestClient) -> None:
    r = client.post("/api/station/connect",
                    json={"url": "mcs://127.0.0.1:9", "simulated_time": True})
    assert one_line_error(r, 422).startswith("simulated_time: True is for the simulated station")


# ---------------------------------------------------------------- design

def test_design_report(client: TestClient, scene: dict[str, Any]) -> None:
    d = client.post("/api/design", json={"scene": scene}).json()
    assert d["feasible"] and not d["violations"]
    assert {lim["equation"] for lim in d["limits"]} >= {"(17)", "(16a)", "(16b)", "(8)"}
    assert d["report"]["grasp_force_min_uN"] == pytest.approx(453.5, abs=0.1)


def test_design_violation_names_its_equation(client: TestClient,
                                             scene: dict[str, Any]) -> None:
    s = copy.deepcopy(scene)
    s["fingers"]["radius"] = "9 um"
    s["design"] = {"side_min": "100 um", "side_max": "500 um"}
    d = client.post("/api/design", json={"scene": s}).json()
    assert not d["feasible"]
    v = {x["equation"]: x for x in d["violations"]}
    assert "(17)" in v and "eq. (17)" in v["(17)"]["message"] and not v["(17)"]["ok"]


# ---------------------------------------------------------------- plan

def test_plan(client: TestClient, scene: dict[str, Any]) -> None:
    p = client.post("/api/plan", json={"scene": scene}).json()
    names = [ph["name"] for ph in p["phases"]]
    assert names[:3] == ["approach", "grasp", "lift"] and names.count("rotate") == 2
    # the paper's 450 µN is below what the stages' relative error demands: a warning only
    assert [c["rule"] for c in p["checks"] if not c["ok"]] == ["grasp force with stage error"]
    assert all(c["warning"] for c in p["checks"] if not c["ok"])
    v = p["view"]
    n = len(v["t"])
    assert 100 < n <= 700 and len(v["base_um"]) == len(v["tip_um"]) == len(v["pose"]) == n
    assert len(v["supports_um"]) == 3 and len(v["body_um"]) == 4
    assert v["pose"][-1][2] == pytest.approx(180.0, abs=0.5)
    assert p["execution_time_s"] > 1


def test_plan_target_override(client: TestClient, scene: dict[str, Any]) -> None:
    p = client.post("/api/plan", json={"scene": scene, "rotation": "30 deg",
                                       "translation": ["0 um", "0 um"]})
    assert p.status_code == 422  # no edge rests on the substrate: it cannot be released
    s = copy.deepcopy(scene)
    s["task"]["release"] = False
    p = client.post("/api/plan", json={"scene": s, "rotation": "90 deg",
                                       "translation": ["50 um", "20 um"]})
    assert p.status_code == 200, p.text
    assert p.json()["view"]["pose"][-1][2] == pytest.approx(90.0, abs=0.5)


@pytest.mark.parametrize(("extra", "status", "expect"), [
    ({"rotation": "45 deg"}, 422, "release"),
    ({"rotation": "abc"}, 422, "task.rotation"),
    ({"rotation": "90 um"}, 422, "task.rotation"),
    ({"translation": ["1 um"]}, 422, "body.translation"),
    ({"translation": ["1 um", "2 um", "3 um"]}, 422, "body.translation"),
    ({"steps": 3}, 422, "body.steps: is not a known field"),
])
def test_plan_refusals(client: TestClient, scene: dict[str, Any], extra: dict[str, Any],
                       status: int, expect: str) -> None:
    msg = one_line_error(client.post("/api/plan", json={"scene": scene, **extra}), status)
    assert expect in msg


def test_impossible_task_gives_the_planners_line(client: TestClient,
                                                 scene: dict[str, Any]) -> None:
    s = copy.deepcopy(scene)
    s["fingers"]["radius"] = "40 um"
    msg = one_line_error(client.post("/api/plan", json={"scene": s}), 422)
    assert "finger radius" in msg and "µm" in msg


def test_plan_file_round_trip(client: TestClient, plan_id: str) -> None:
    r = client.get(f"/api/plans/{plan_id}")
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    p = plan_from_json(r.json())
    assert len(p.phases) >= 8
    assert client.get("/api/plans/0123456789ab").status_code == 404


# ---------------------------------------------------------------- simulate

def test_simulate_paper_220(client: TestClient, plan_id: str) -> None:
    s = client.post("/api/simulate", json={"plan_id": plan_id}).json()
    assert s["success"] and s["cause"] is None and s["text"].startswith("success")
    assert len(s["t"]) == len(s["force_uN"]) and all(len(r) == 3 for r in s["force_uN"])
    peak = max(abs(r[1][1]) for r in s["force_uN"])  # finger 2 y-force at pick-up
    assert 100 < peak < 300  # about half the 220 µN pull-off, Fig. 11b
    kinds = {e["kind"] for e in s["events"]}
    assert {"contact_made", "substrate_detach", "substrate_attach"} <= kinds
    assert s["phases"][0]["name"] == "approach"


def test_simulate_refusals(client: TestClient) -> None:
    assert "not known" in one_line_error(
        client.post("/api/simulate", json={"plan_id": "nope"}), 404)
    one_line_error(client.post("/api/simulate", json={"plan_id": 3}), 422)
    one_line_error(client.post("/api/simulate", json={"plan": {}}), 422)
    one_line_error(client.post("/api/simulate", json=[1, 2]), 422)


# ---------------------------------------------------------------- error handler

def test_microdex_errors_become_4xx_with_their_line() -> None:
    app = create_app()

    @app.get("/boom/{kind}")
    def boom(kind: str) -> None:
        if kind == "input":
            raise InputError("object.side", "3 kg", "must be a length")
        if kind == "planning":
            raise PlanningError("finger radius", "(17)", "too thick\nreally")
        raise MicrodexError("station: link lost")

    c = TestClient(app, base_url=LOCAL, headers=PAGE)
    assert one_line_error(c.get("/boom/input"), 422) == "object.side: '3 kg' must be a length"
    assert one_line_error(c.get("/boom/planning"), 422) == \
        "finger radius (17): too thick really"
    assert one_line_error(c.get("/boom/other"), 400) == "station: link lost"
    assert "not" in one_line_error(c.get("/nowhere"), 404).lower()
    assert one_line_error(c.post("/api/health"), 405)


class _EndingRun:
    """A run that ends at the first look at `running`, between two snapshots."""

    id, plan_id, message, result = "r1", "p1", None, None

    def __init__(self) -> None:
        self.status = "running"

    @property
    def running(self) -> bool:
        self.status = "completed"
        return False

    def progress(self) -> dict[str, Any]:
        return {"fraction": 1.0}


def test_the_streams_end_event_carries_the_runs_final_status(
        client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that ends while the stream takes its snapshot: `end` says how it ended, not
    the snapshot's "running" (the page showed "run running" after a completed run)."""
    import microdex.web.station as routes

    assert client.post("/api/station/connect", json={"url": "sim"}).status_code == 200
    monkeypatch.setattr(routes, "run_of", lambda run_id, session: _EndingRun())
    text = client.get("/api/station/runs/r1/stream").text
    end = text.split("event: end\ndata: ", 1)[1].split("\n", 1)[0]
    assert json.loads(end)["status"] == "completed"


@pytest.mark.parametrize(("raw", "rule"), [
    ('"SU-8\\u001b[2J"', "printable"),
    ('"\\u202eevil"', "printable"), ('"' + "x" * 101 + '"', "100 characters")])
def test_a_text_field_with_a_control_character_or_too_long_is_422(
        client: TestClient, scene: dict[str, Any], raw: str, rule: str) -> None:
    """An escape sequence, a right-to-left override or a text of any length went through
    to every output (a lone surrogate: below)."""
    s = copy.deepcopy(scene)
    s["object"]["material"] = "PLACEHOLDER"
    body = json.dumps({"scene": s}).replace('"PLACEHOLDER"', raw)
    for path in ("/api/scenes/validate", "/api/plan"):
        r = client.post(path, content=body, headers={"content-type": "application/json"})
        msg = one_line_error(r, 422)
        assert msg.startswith("object.material: ") and rule in msg, msg


def test_a_printable_unicode_material_is_kept(client: TestClient,
                                              scene: dict[str, Any]) -> None:
    s = copy.deepcopy(scene)
    s["object"]["material"] = "Si₃N₄ / SU-8 (höhe 5 µm) 🙂"
    r = client.post("/api/scenes/validate", json={"scene": s})
    assert r.status_code == 200 and r.json()["scene"]["object"]["material"] == \
        s["object"]["material"]


@pytest.mark.parametrize(("path", "template", "where"), [
    ("/api/scenes/validate", '{"scene": {"object": {}, "campaign": {"trials": %s}}}',
     "scene.campaign.trials"),
    ("/api/scenes/validate", '{"scene": {"object": {}, "campaign": {%s: 1}}}',
     "scene.campaign"),
    ("/api/campaigns", '{"scene": {"object": {}}, "campaign": {"trials": 2, %s: 1}}',
     "campaign"),
    ("/api/campaigns", '{"scene": {"object": {}}, "campaign": {"vary": {%s: "1 um"}}}',
     "campaign.vary"),
    ("/api/design", '{"scene": {"object": {"material": [%s]}}}', "scene.object.material[0]"),
])
def test_a_lone_surrogate_anywhere_in_a_body_is_one_line_422(
        client: TestClient, path: str, template: str, where: str) -> None:
    """JSON may escape half a surrogate pair ("\\ud800"), which no UTF-8 answer can hold:
    a campaign table or key holding one was echoed back (or named in the error) and the
    server answered 500."""
    body = template % '"\\ud800"'
    msg = one_line_error(client.post(path, content=body,
                                     headers={"content-type": "application/json"}), 422)
    assert f"body.{where}" in msg and "lone surrogate" in msg, msg
