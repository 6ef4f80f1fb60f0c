"""`microdex run PLAN --station sim`: the plan file opened once, checked once, the plan
validated against the station and the link probed once (issue #16)."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

import microdex.io.plan_file as plan_file
import microdex.io.plans as plans
from microdex.cli import app
from microdex.station import executor

_OPENED: list[str] = []
_WATCHED: set[str] = set()


def _audit(event: str, args: tuple[Any, ...]) -> None:
    """Every open of a watched file, whoever opens it (an audit hook sees them all)."""
    if event == "open" and args and str(args[0]) in _WATCHED:
        _OPENED.append(str(args[0]))


sys.addaudithook(_audit)


def _counting(counts: Counter[str], name: str, fn: Any) -> Any:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        counts[name] += 1
        return fn(*args, **kwargs)
    return wrapper


@pytest.fixture
def counts(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    """Calls of the plan checker, of the station validation and of the link probe."""
    c: Counter[str] = Counter()
    check = _counting(c, "check", plan_file.check_plan_document)
    monkeypatch.setattr(plan_file, "check_plan_document", check)
    monkeypatch.setattr(plans, "check_plan_document", check)
    monkeypatch.setattr(executor, "validate", _counting(c, "validate", executor.validate))
    monkeypatch.setattr(executor.Executor, "_check_link",
                        _counting(c, "probe", executor.Executor._check_link))
    monkeypatch.setattr(executor.Executor, "prepare",
                        _counting(c, "prepare", executor.Executor.prepare))
    return c


def _run(path: Path, *extra: str) -> tuple[int, str, str]:
    _OPENED.clear()
    _WATCHED.clear()
    _WATCHED.add(str(path))
    try:
        res = CliRunner().invoke(app, ["run", str(path), "--station", "sim", *extra])
    finally:
        _WATCHED.clear()
    return res.exit_code, res.stdout, res.stderr


def test_full_plan_on_sim_read_checked_and_probed_once(
        paper_220_plan: Any, tmp_path: Path, counts: Counter[str]) -> None:
    path = paper_220_plan.save(tmp_path / "p220.json")
    code, out, err = _run(path, "--seed", "1")
    assert code == 0, err
    assert "simulated object: success" in out  # the twin ran on the measured bases
    assert len(_OPENED) == 1
    assert counts == {"check": 1, "prepare": 1, "validate": 1, "probe": 1}


def test_dry_run_reads_once(paper_220_plan: Any, tmp_path: Path,
                            counts: Counter[str]) -> None:
    path = paper_220_plan.save(tmp_path / "p220.json")
    code, out, err = _run(path, "--dry-run")
    assert code == 0, err
    assert "plan valid for sim" in out
    assert len(_OPENED) == 1
    assert counts == {"check": 1, "prepare": 1, "validate": 1, "probe": 1}
