"""The one error → exit-code mapping of microdex.cli.errors: 2 bad input, 1 station fault,
the same in every command (a station's RequestRefused is bad input)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from station_contract import smooth_plan
from test_station_command import write_plan
from typer.testing import CliRunner

from microdex.cli import app
from microdex.cli.errors import exit_code_of
from microdex.errors import InputError, PlanningError
from microdex.station.errors import (
    ConnectionLost,
    MotionFault,
    RequestRefused,
    StationError,
    TrajectoryError,
)


@pytest.mark.parametrize(("error", "code"), [
    (InputError("x", 1, "must be 2"), 2),
    (PlanningError("rule", "(9)", "no"), 2),
    (RequestRefused("period too short"), 2),
    (TrajectoryError("samples.t: not increasing"), 2),
    (ConnectionLost("gone"), 1),
    (MotionFault("stall"), 1),
    (StationError("not referenced"), 1),
])
def test_exit_code_of(error: Exception, code: int) -> None:
    assert exit_code_of(error) == code


def _invoke(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.stderr


def test_a_station_url_of_no_known_scheme_is_bad_input_in_every_command(
        tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    for args in (["run", str(plan), "--station", "ftp://x"], ["station", "status", "ftp://x"],
                 ["station", "home", "ftp://x"]):
        code, err = _invoke(*args)
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and "station URL 'ftp://x': use sim" in err, err


def test_a_period_that_is_not_positive_is_bad_input(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    code, err = _invoke("run", str(plan), "--period", "0")
    assert code == 2 and err.count("\n") == 1 and "control period 0.0 s" in err, err


def test_an_unreachable_station_is_a_fault_in_every_command(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    for args in (["run", str(plan), "--station", "mcs2://127.0.0.1:1"],
                 ["station", "status", "mcs2://127.0.0.1:1"]):
        code, err = _invoke(*args)
        assert code == 1 and err.count("\n") == 1 and "cannot connect" in err, (args, err)


@pytest.mark.parametrize("command", [["run", "PLAN", "--dry-run"], ["emulate", "mcs"],
                                     ["calibrate", "--grid", "3x3", "-o", "OUT"]])
def test_a_negative_seed_is_bad_input_in_every_command(tmp_path: Path,
                                                       command: list[str]) -> None:
    """numpy's seed sequence refuses a negative seed with a ValueError (a traceback)."""
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    args = [{"PLAN": str(plan), "OUT": str(tmp_path / "c.json")}.get(a, a) for a in command]
    code, err = _invoke(*args, "--seed", "-1")
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("error: seed: -1 must be a whole number >= 0"), err
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize(("period", "words"), [
    ("inf", "control period inf s must be positive and finite"),
    ("nan", "control period nan s must be positive and finite"),
    ("1e-9", "budget samples exceeded: control ticks of a 0.3 s plan at a period of 1e-09 s"),
    ("1e-300", "budget samples exceeded")])
def test_a_period_that_cannot_be_run_is_bad_input(tmp_path: Path, period: str,
                                                  words: str) -> None:
    """A period of 1e-9 s allocated 4.8e9 ticks mid-run (a MemoryError fault), inf sent
    NaN setpoints: refused before anything moves, in the dry run too."""
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    for dry in ([], ["--dry-run"]):
        code, err = _invoke("run", str(plan), "--period", period, *dry)
        assert code == 2 and err.count("\n") == 1 and words in err, err


@pytest.mark.parametrize("period", ["1e6", "1e300", "1.5"])
def test_a_period_longer_than_a_straight_plan_is_bad_input(tmp_path: Path,
                                                          period: str) -> None:
    """A straight plan passes the chord check at any period: at 1e6 s a real station's host
    slept 11 days between the first and last setpoints of a 0.5 s plan, and 1e300 s ended
    in "unexpected OverflowError" from the sleep. Refused before anything moves; a period
    up to 1 s still plays a shorter plan (a closed loop's short segments)."""
    t = np.array([0.0, 0.5])
    base = np.zeros((2, 3, 2))
    base[1, :, 0] = 20e-6
    plan = write_plan(tmp_path / "plan.json", t, base)
    for dry in ([], ["--dry-run"]):
        code, err = _invoke("run", str(plan), "--period", period, *dry)
        assert code == 2 and err.count("\n") == 1, err
        assert f"control period {float(period):g} s must be at most the plan's duration " \
               "(0.5 s) or 1 s" in err, err
    assert _invoke("run", str(plan), "--period", "1")[0] == 0


def test_a_period_whose_tick_count_overflows_is_bad_input(tmp_path: Path) -> None:
    """1000 s / 1e-306 s is beyond any float: the tick count raised OverflowError (a
    traceback) instead of the samples budget's one line."""
    t = np.array([0.0, 1000.0])
    base = np.zeros((2, 3, 2))
    base[1, :, 0] = 1e-6
    plan = write_plan(tmp_path / "plan.json", t, base)
    for dry in ([], ["--dry-run"]):
        code, err = _invoke("run", str(plan), "--period", "1e-306", *dry)
        assert code == 2 and err.count("\n") == 1, err
        assert "budget samples exceeded: control ticks of a 1000 s plan at a period of " \
               "1e-306 s needs inf" in err, err
