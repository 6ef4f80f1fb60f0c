"""Property-based fuzz of the web API: hundreds of generated requests, never a 5xx."""

from __future__ import annotations

import copy
import json
import os
import tempfile
import warnings
from collections import Counter
from pathlib import Path
from typing import Any
from urllib.parse import quote

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microdex.errors import InputError
from microdex.station import station_from_url
from microdex.web import create_app
from microdex.web.state import Budgets

SLOW_HOST = Budgets(scene=120.0, plan=240.0, simulate=240.0)

with warnings.catch_warnings():  # starlette's TestClient prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
MIN_REQUESTS = 500


def sim_only(url: str, clock: Any = None) -> Any:
    """The fuzzed server never dials out: only the simulated station."""
    if url != "sim":
        raise InputError("station url", url, "must be sim in this test")
    return station_from_url("sim", clock=clock)


json_leaf = (st.none() | st.booleans() | st.integers(-10**12, 10**12)
             | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=30)
             | st.sampled_from(["220 um", "-1 um", "3 kg", "auto", "1e400 m", "nan", "0",
                                "90 deg", "10 kPa", "1e-30 m", "inf N", "", "∞ µm"]))
json_values = st.recursive(json_leaf, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=12), inner, max_size=4),
                           max_leaves=12)
ids = st.text(max_size=20) | st.sampled_from(["", "..", "../..", "0" * 12, "a/b", "%00"])


def mutated_scene(scene: dict[str, Any]) -> st.SearchStrategy[dict[str, Any]]:
    """A valid scene with one key replaced, removed, added, or a section broken."""
    keys = [(sec, k) for sec, d in scene.items() for k in d]

    def mutate(choice: tuple[str, str], how: int, value: Any) -> dict[str, Any]:
        s = copy.deepcopy(scene)
        sec, key = choice
        if how == 0:
            s[sec][key] = value
        elif how == 1:
            del s[sec][key]
        elif how == 2:
            s[sec]["extra_" + key] = value
        else:
            s[sec] = value
        return s

    plausible = st.sampled_from(["300 um", "5 um", "150 um", "0.3", 0.3, "2 kPa", "100 uN",
                                 "500 GPa", "1 mm/s", "auto", True, "0 deg", "45 deg"])
    return (st.builds(mutate, st.sampled_from(keys), st.integers(0, 3), json_values)
            | st.builds(mutate, st.sampled_from(keys), st.just(0), plausible)
            | st.builds(mutate, st.sampled_from(keys), st.just(1), st.none()))


def requests(scene: dict[str, Any]) -> st.SearchStrategy[tuple[str, str, dict[str, Any]]]:
    """(method, path, httpx keyword arguments) over every endpoint."""
    body = json_values
    scene_like = mutated_scene(scene) | st.dictionaries(st.text(max_size=8), json_values,
                                                        max_size=3)
    scene_body = (st.just({"scene": scene}) | st.fixed_dictionaries({"scene": scene_like})
                  | body)
    rotation = json_leaf | st.sampled_from(["180 deg", "-180 deg", "360 deg", "0 deg"])
    translation = json_values | st.lists(st.sampled_from(["0 um", "20 um", "-30 um"]),
                                         min_size=2, max_size=2)
    valid_plan = st.fixed_dictionaries({"scene": st.just(scene)}, optional={
        "rotation": st.sampled_from(["180 deg", "-180 deg", "360 deg", "0 deg"]),
        "translation": st.lists(st.sampled_from(["0 um", "20 um", "-30 um"]),
                                min_size=2, max_size=2).map(lambda v: [v[0], "0 um"])})
    plan_body = valid_plan | body | st.fixed_dictionaries(
        {"scene": scene_like},
        optional={"rotation": rotation, "translation": translation, "x": json_leaf})
    text = st.text(max_size=40)

    def get(path: Any) -> Any:
        return st.tuples(st.just("GET"), path,
                         st.fixed_dictionaries({}, optional={"params": st.dictionaries(
                             st.sampled_from(["everything", "token", "x"]), text)}))

    def post(path: Any, b: Any) -> Any:
        raw = st.fixed_dictionaries({"content": st.binary(max_size=200) | st.sampled_from([
            b'{"scene": NaN}', b'{"plan_id": Infinity}', b'{"url": "sim", "url": 1}',
            b'{"scene": {"object": {"shape": "square", "side": NaN, "thickness": "1 um"}}}',
            b"[" * 5000, b'"' + b"\\u0000" * 100 + b'"']),
                                     "headers": st.just({"content-type": "application/json"})})
        return st.tuples(st.just("POST"), path, st.fixed_dictionaries({"json": b}) | raw)

    def at(prefix: str, suffix: str = "") -> Any:
        return ids.map(lambda i: f"{prefix}{quote(i, safe='')}{suffix}")

    toml_text = EXAMPLE.read_bytes()
    upload = st.tuples(st.just("POST"), st.just("/api/scenes/upload"), st.one_of(
        st.builds(lambda b: {"files": {"file": ("s.toml", b)}}, st.binary(max_size=300)),
        st.builds(lambda a, b: {"files": {"file": ("s.toml", toml_text.replace(a, b))}},
                  st.sampled_from([b"220 um", b"[object]", b"0.25", b'"square"']),
                  st.binary(max_size=12)),
        st.builds(lambda d: {"data": d}, st.dictionaries(text, text, max_size=2))))
    return st.one_of(
        get(st.sampled_from(["/api/health", "/api/examples", "/api/station",
                             "/api/campaigns/parameters", "/", "/static/app.js"])),
        get(at("/api/examples/")), get(at("/api/plans/")), get(at("/api/campaigns/")),
        get(at("/api/station/runs/")), get(at("/api/station/runs/", "/log")),
        get(at("/static/")), get(st.just("/api/station/camera.png")),
        post(st.just("/api/scenes/validate"), scene_body),
        post(st.just("/api/design"), scene_body),
        post(st.just("/api/plan"), plan_body),
        post(st.just("/api/simulate"), st.fixed_dictionaries({"plan_id": json_leaf}) | body),
        post(st.just("/api/campaigns"), body),
        post(at("/api/campaigns/", "/cancel"), body),
        post(st.just("/api/station/connect"),
             st.fixed_dictionaries({"url": text | st.just("sim")}) | body),
        post(st.just("/api/station/runs"),
             st.fixed_dictionaries({"plan_id": json_leaf}, optional={"period_s": json_leaf})
             | body),
        post(st.just("/api/station/estop"), body),
        upload,
    )


def test_fuzzed_requests_never_get_a_5xx() -> None:
    with tempfile.TemporaryDirectory() as runs:
        raise_ = bool(os.environ.get("MICRODEX_FUZZ_RAISE"))  # tracebacks when debugging
        # the workers run at nice 10: on a loaded machine a design can pass the default
        # 10 s budget, a 503 by design (the budgets' own tests: test_web_isolation.py)
        app = create_app(run_dir=Path(runs), station_factory=sim_only, budgets=SLOW_HOST)
        client = TestClient(app,
                            base_url="http://127.0.0.1", raise_server_exceptions=raise_,
                            headers={"X-Microdex": "1"})
        scene = client.get("/api/examples/paper_220um").json()["scene"]
        seen: list[tuple[str, str, int]] = []

        @settings(max_examples=MIN_REQUESTS + 100, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))
        @given(req=requests(scene))
        def one(req: tuple[str, str, dict[str, Any]]) -> None:
            method, path, kw = req
            r = client.request(method, path, **kw)
            seen.append((method, path, r.status_code))
            assert r.status_code < 500, (method, path, kw, r.status_code, r.text[:300])
            if r.status_code >= 400 and r.headers.get("content-type", "").startswith(
                    "application/json"):
                msg = r.json()["error"]
                assert isinstance(msg, str) and "\n" not in msg

        one()
        assert len(seen) >= MIN_REQUESTS
        by_path = {p.split("/")[2] if p.startswith("/api/") else p for _, p, _ in seen}
        assert {"plan", "design", "scenes", "station", "campaigns", "simulate"} <= by_path
        for ok in ("/api/scenes/validate", "/api/plan", "/api/design"):  # valid ones too
            assert any(code == 200 for _, p, code in seen if p == ok), ok
        if os.environ.get("MICRODEX_FUZZ_REPORT"):
            print(json.dumps(Counter((p.split("/")[2] if p.startswith("/api/") else p, c)
                                     for _, p, c in seen).most_common()))
