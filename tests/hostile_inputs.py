"""Helpers of the hostile-input tests: scene files written from mappings, the reference
plan as a JSON document, and the CLI contract for bad input (exit 2, one line, fast)."""

from __future__ import annotations

import copy
import json
import time
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from click.testing import Result
from typer.testing import CliRunner

from microdex.cli import app
from microdex.io import load_scene
from microdex.planning import plan

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
SLOW_S = 5.0
"""No answer to an input may take more CPU seconds (the issue's bound; plans take ~0.1 s).
CPU time of this process, not wall time, so that a busy machine does not fail the bound."""
HANG_S = 60.0
"""Wall seconds after which an answer counts as hung, on any machine."""


def clock() -> tuple[float, float]:
    """Now, as (CPU seconds of this process, wall seconds), for `assert_fast`."""
    return time.process_time(), time.perf_counter()


def assert_fast(start: tuple[float, float], limit: float = SLOW_S) -> float:
    """The work since `start` took under `limit` CPU seconds and did not hang; returns them."""
    cpu, wall = time.process_time() - start[0], time.perf_counter() - start[1]
    assert cpu < limit and wall < HANG_S, (cpu, wall)
    return cpu


def toml_text(d: dict[str, Any]) -> str:
    """A scene mapping as TOML (JSON values are TOML values for strings, numbers, lists)."""
    lines = []
    for section, table in d.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v, ensure_ascii=False)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def scene_dict() -> dict[str, Any]:
    """A fresh copy of the reference scene's mapping."""
    return tomllib.loads(EXAMPLE.read_text(encoding="utf-8"))


def scene_file(path: Path, **changes: Any) -> Path:
    """The reference scene with `section__key=value` changes, written to `path`."""
    d = scene_dict()
    for name, value in changes.items():
        section, key = name.split("__")
        d.setdefault(section, {})[key] = value
    path.write_text(toml_text(d), encoding="utf-8")
    return path


@cache
def plan_text() -> str:
    """The reference plan's file text."""
    return json.dumps(plan(load_scene(EXAMPLE)).to_json())


@cache
def _plan_doc() -> dict[str, Any]:
    return json.loads(plan_text())


def plan_doc() -> dict[str, Any]:
    """A fresh deep copy of the reference plan's JSON document."""
    return copy.deepcopy(_plan_doc())


def plan_doc_sharing() -> dict[str, Any]:
    """The reference plan's document, copied only at its top and its samples: replace
    fields and lists, never change the shared lists in place."""
    d = dict(_plan_doc())
    d["samples"] = dict(d["samples"])
    return d


def invoke(*args: str) -> tuple[Result, float]:
    """Run the CLI in-process; the result and the CPU seconds it took (checked not hung)."""
    start = clock()
    res = CliRunner().invoke(app, list(args))
    return res, assert_fast(start, HANG_S)


def assert_bad_input(res: Result, seconds: float, *words: str) -> str:
    """Exit 2, exactly one stderr line `error: ...` (no traceback, no warning), fast; the
    line names `words`. Returns the line."""
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2, (res.exit_code, res.stdout[-500:], res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert seconds < SLOW_S, seconds
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]
