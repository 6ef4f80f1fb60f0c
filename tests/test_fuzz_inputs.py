"""Fuzzing the scene schema and the plan format (hypothesis, fixed seed: `derandomize`).

Every generated input either works or is refused with one line naming the field or the
budget (InputError / PlanningError in-process; exit code 2 on the CLI), never a traceback,
never slower than SLOW_S. Accepted scenes are designed and planned; every design report
and plan must be writable as JSON, and every plan read back. ~2,000 cases per run.
"""

from __future__ import annotations

import copy
import json
import math
import re
from functools import cache
from pathlib import Path
from typing import Any

from hostile_inputs import (
    EXAMPLE,
    SLOW_S,
    assert_bad_input,
    assert_fast,
    clock,
    invoke,
    plan_doc_sharing,
    plan_text,
    toml_text,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microdex.design import design
from microdex.errors import InputError, MicrodexError
from microdex.io import load_scene, plan_from_json, scene_from_dict, scene_to_dict
from microdex.io.plan_file import check_plan_document, parse_plan_text, trajectory
from microdex.io.scene_file import SCHEMA
from microdex.planning import plan

FUZZ = settings(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

UNITS = ["um", "mm", "m", "nm", "µm", "uN", "mN", "N", "kPa", "GPa", "Pa", "deg", "rad",
         "mm/s", "m/s", "mm/s^2", "m/s**2", "s", "ms", "kg", "", "%", "degC", "um**9",
         "m s^-1", "N*m", "furlong", "um/um", "1/s"]
HOSTILE = ["9**9**9 um", "2**2**2**2**2 um", "10**10**7 um", "(1+2) um", "nan um",
           "inf um", "1e400 um", "1e-400 um", "-0 um", "um", "1 um um", "1,5 um", "1e+ um",
           "0x10 um", "1_000 um", "", " ", "\x00", "auto", "1 " + "m*" * 50 + "m",
           "9" * 400 + " um", "1e-300 um", "1e300 deg", "1e-30 mm/s", "1e9 N"]
MAGNITUDE = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                      st.sampled_from([0.0, 1.0, 90.0, 180.0, 220.0, 3600.0, 1e-9, 1e9]),
                      st.integers(-10**6, 10**6).map(float))


def quantity() -> st.SearchStrategy[str]:
    """A number and a unit, well- or ill-formed."""
    number = st.one_of(MAGNITUDE.map(repr), MAGNITUDE.map(lambda x: f"{x:g}"),
                       st.integers(-400, 400).map(lambda e: f"1e{e}"))
    return st.builds(lambda n, sep, u: f"{n}{sep}{u}", number, st.sampled_from(["", " ", "  "]),
                     st.sampled_from(UNITS))


LEAF = st.one_of(quantity(), st.sampled_from(HOSTILE), st.text(max_size=12),
                 st.integers(), st.integers(10**300, 10**310), st.floats(), st.booleans())
VALUE = st.one_of(LEAF, st.lists(LEAF, max_size=4),
                  st.lists(st.lists(quantity(), min_size=2, max_size=2), max_size=12),
                  st.dictionaries(st.text(max_size=5), LEAF, max_size=3))
FACTOR = st.one_of(st.sampled_from([0.0, -1.0, 1e-300, 1e-12, 1e-6, 1e-3, 0.01, 0.1, 0.5, 2.0,
                                    10.0, 100.0, 1e3, 1e6, 1e12, 1e300]),
                   st.floats(0.3, 3.0), st.floats(-1e3, 1e3, allow_nan=False))
NUMBER = re.compile(r"(-?\d+(?:\.\d*)?(?:e[+-]?\d+)?) (\S+)$")
KEYS = [(section, key) for section, table in SCHEMA.items() for key in table]


@st.composite
def hostile_scene(draw: st.DrawFn) -> dict[str, Any]:
    """The reference scene (every key written out) with a few keys scaled, replaced,
    removed or added."""
    d = full_scene_dict()
    for _ in range(draw(st.integers(1, 2))):
        section, key = draw(st.sampled_from(KEYS))
        action = draw(st.sampled_from(["scale", "scale", "scale", "replace", "replace",
                                       "delete", "unknown"]))
        value = d.get(section, {}).get(key)
        number = NUMBER.match(value) if isinstance(value, str) else None
        if action == "scale" and number:
            d[section][key] = f"{float(number[1]) * draw(FACTOR)!r} {number[2]}"
        elif action == "scale" and isinstance(value, float):
            d[section][key] = value * draw(FACTOR)
        elif action == "delete":
            d.get(section, {}).pop(key, None)
        elif action == "unknown":
            name = draw(st.one_of(st.just(f"{key}_x"), st.text(max_size=8)))
            d.setdefault(draw(st.sampled_from([section, "extra"])), {})[name] = draw(LEAF)
        else:
            d.setdefault(section, {})[key] = draw(VALUE)
    return d


@cache
def _full_scene_text() -> str:
    return json.dumps(scene_to_dict(load_scene(EXAMPLE)))


def full_scene_dict() -> dict[str, Any]:
    """The reference scene with every key, in SI units."""
    return json.loads(_full_scene_text())


def _one_line(e: Exception) -> None:
    assert "\n" not in str(e) and str(e), repr(e)


@given(scene=hostile_scene())
@settings(FUZZ, max_examples=900)
def test_scene_schema_fuzz(scene: dict[str, Any]) -> None:
    start = clock()
    try:
        s = scene_from_dict(scene)
        report = design(s)
        json.dumps(report.to_json(), allow_nan=False)  # `design --json` can print it
        p = plan(s)
    except MicrodexError as e:
        _one_line(e)
    else:
        doc = p.to_json()
        json.dumps(doc, allow_nan=False)  # `plan -o` can write it
        again = plan_from_json(doc)
        assert again.samples.t.size == p.samples.t.size
    assert_fast(start)


NUMBERS = st.one_of(st.floats(), st.integers(-10**20, 10**20), st.booleans(), st.none(),
                    st.text(max_size=5), st.lists(st.floats(), max_size=3),
                    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
PATHS = [("format",), ("version",), ("scene",), ("task",), ("phases",), ("checks",),
         ("gait",), ("execution_time_s",), ("samples", "t"), ("samples", "base"),
         ("samples", "object_pose"), ("samples", "force"), ("samples", "contact_point"),
         ("phases", 0, "t_start"), ("phases", 0, "fingers"), ("checks", 0, "value"),
         ("checks", 0, "upper"), ("gait", "pickup"), ("gait", "regrasps"),
         ("samples", "t", 5), ("samples", "base", 3), ("samples", "base", 3, 1, 0),
         ("samples", "contact_point", 400, 1), ("scene", "stages", "velocity"),
         ("task", "rotation")]
SAMPLED = ("t", "base", "object_pose", "force")


@st.composite
def hostile_plan(draw: st.DrawFn) -> dict[str, Any]:
    """The reference plan with a field replaced, or its samples scaled, shifted, cut."""
    d = plan_doc_sharing()
    kind = draw(st.sampled_from(["field", "field", "scale", "shift", "cut", "swap"]))
    s = d["samples"]
    if kind == "field":
        *head, last = draw(st.sampled_from(PATHS))
        node: Any = d
        for k in head:  # copy the containers on the path before changing the last one
            node[k] = copy.copy(node[k])
            node = node[k]
        node[last] = draw(NUMBERS)
    elif kind == "scale":
        f = draw(st.sampled_from([0.0, -1.0, 1e-6, 1e-3, 0.5, 2.0, 1e6, 1e300, math.inf]))
        s["t"] = [x * f for x in s["t"]]
    elif kind == "shift":
        off = draw(st.sampled_from([1e-3, 1.0, 1e3, 1e300, -1.0, math.nan]))
        finger, axis = draw(st.integers(0, 2)), draw(st.integers(0, 1))
        s["base"] = [[[v + off if (i, j) == (finger, axis) else v for j, v in enumerate(xy)]
                      for i, xy in enumerate(row)] for row in s["base"]]
    elif kind == "cut":
        n = draw(st.integers(0, len(s["t"]) - 1))
        key = draw(st.sampled_from(SAMPLED))
        s[key] = s[key][:n]
    else:
        i = draw(st.integers(0, len(s["t"]) - 2))
        t = list(s["t"])
        t[i], t[i + 1] = t[i + 1], t[i]
        s["t"] = t
    return d


@given(doc=hostile_plan())
@settings(FUZZ, max_examples=800)
def test_plan_format_fuzz(doc: dict[str, Any]) -> None:
    start = clock()
    for read in (plan_from_json, check_plan_document, trajectory):
        try:
            read(doc)
        except InputError as e:
            _one_line(e)
    assert_fast(start)


@given(cut=st.integers(0, 200), junk=st.binary(max_size=20),
       where=st.sampled_from(["start", "middle", "end"]))
@settings(FUZZ, max_examples=200)
def test_plan_text_fuzz(cut: int, junk: bytes, where: str) -> None:
    text = plan_text()
    at = {"start": cut, "middle": len(text) // 2 + cut, "end": len(text) - cut}[where]
    mangled = text[:at] + junk.decode("latin-1") + text[at + len(junk):]
    start = clock()
    try:
        doc = parse_plan_text(mangled)
        if isinstance(doc, dict):
            plan_from_json(doc)
    except InputError as e:
        _one_line(e)
    assert_fast(start)


@given(scene=hostile_scene(), command=st.sampled_from(["plan", "design", "simulate"]))
@settings(FUZZ, max_examples=120)
def test_cli_scene_fuzz(tmp_path: Path, scene: dict[str, Any], command: str) -> None:
    path = tmp_path / "scene.toml"
    try:
        path.write_text(toml_text(scene), encoding="utf-8")
    except UnicodeEncodeError:  # lone surrogates cannot be a file's text
        return
    res, seconds = invoke(command, str(path))
    if res.exit_code == 2:
        assert_bad_input(res, seconds)
    else:
        assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
        assert res.exit_code in (0, 1) and seconds < SLOW_S, (res.exit_code, seconds)
        if res.exit_code == 1:  # only simulate fails, and then with its outcome
            assert command == "simulate" and res.stdout.startswith("failure"), res.output
