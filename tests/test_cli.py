"""The command line: simulate's exit codes and the demo's run folder."""

import json
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microdex.cli import app


def test_simulate_scene_success_and_trace(examples_dir: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["simulate", str(examples_dir / "paper_220um.toml"),
                                   "-o", str(tmp_path / "tr")])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("success")
    summary = json.loads((tmp_path / "tr" / "summary.json").read_text())
    assert summary["outcome"]["success"] is True


def test_simulate_failing_plan_exits_1(examples_dir: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    plan_path = tmp_path / "plan.json"
    assert runner.invoke(app, ["plan", str(examples_dir / "paper_220um.toml"),
                               "-o", str(plan_path)]).exit_code == 0
    d = json.loads(plan_path.read_text())
    d["scene"]["contact"]["friction"] = 0.05  # the physics the plan did not expect
    plan_path.write_text(json.dumps(d))
    res = runner.invoke(app, ["simulate", str(plan_path)])
    assert res.exit_code == 1
    assert res.stdout.startswith("failure")


def test_simulate_bad_input_exits_2(tmp_path: Path) -> None:
    p = tmp_path / "x.json"
    p.write_text("{}")
    res = CliRunner().invoke(app, ["simulate", str(p)])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1


def test_demo_writes_a_complete_run_folder(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["demo", "--runs", str(tmp_path)])
    assert res.exit_code == 0, res.output
    (run,) = tmp_path.iterdir()
    for name in ("report.html", "plan.json", "summary.json", "samples.parquet",
                 "forces.png", "trajectories.png", "animation.gif"):
        assert (run / name).stat().st_size > 0, name
    assert f"report: {run / 'report.html'}" in res.stdout


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_demo_writes_leaves_no_run_folder(tmp_path: Path,
                                                             signum: int) -> None:
    """Sent as soon as the run folder appears (its figures and animation take seconds
    more): one line, 128 + N, and no half-written folder (SIGTERM printed nothing and left
    plan.json and design.json without their report; Ctrl-C too, silently)."""
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-c", "from microdex.cli import app; app()",
                             "demo", "--runs", str(runs)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120  # a hang bound only: the event is the folder
        while not (runs.exists() and any(runs.iterdir())) and proc.poll() is None:
            assert time.monotonic() < deadline, "no run folder"
            time.sleep(0.01)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signum, (proc.returncode, err)
    assert err.count("\n") == 1 and err.startswith("error: interrupted by "), err
    assert signal.Signals(signum).name in err
    assert not any(runs.iterdir()), list(runs.rglob("*"))


def _print_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                   file: object = None, line: str | None = None) -> None:
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def test_warnings_never_precede_the_error_line() -> None:
    """A numpy RuntimeWarning raised on the way to a bad-input error is dropped (the error
    is the only line); after a success it is printed, after the output."""
    import numpy as np
    import typer

    from microdex.cli.errors import guarded
    from microdex.errors import InputError

    demo_app = typer.Typer()

    @demo_app.command()
    @guarded
    def divide(fail: bool = False) -> None:
        with np.errstate(divide="warn"):
            value = np.float64(1.0) / np.float64(0.0)
        if fail:
            raise InputError("x", float(value), "must be finite")
        typer.echo(f"value {value}")

    with warnings.catch_warnings():  # warnings printed to stderr, as outside pytest
        warnings.simplefilter("always")
        warnings.showwarning = _print_warning
        res = CliRunner().invoke(demo_app, ["--fail"])
        assert res.exit_code == 2 and res.stderr == "error: x: inf must be finite\n"
        res = CliRunner().invoke(demo_app, [])
    assert res.exit_code == 0 and res.stdout == "value inf\n"
    assert res.stderr.startswith("warning: divide by zero")


def test_version_flag() -> None:
    from microdex import __version__

    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout == f"microdex {__version__}\n"


def test_help_shows_no_bool_type_and_capital_argument_names() -> None:
    top = CliRunner().invoke(app, ["--help"], terminal_width=120)
    assert top.exit_code == 0 and "--version" in top.stdout and "<bool>" not in top.stdout
    for command, usage in [("plan", "plan [OPTIONS] SCENE"),
                           ("emulate", "emulate [OPTIONS] KIND"),
                           ("run", "run [OPTIONS] PLAN_PATH"),
                           ("examples", "examples [OPTIONS] DIR")]:
        res = CliRunner().invoke(app, [command, "--help"], terminal_width=120)
        assert res.exit_code == 0, res.output
        assert usage in res.stdout, res.stdout
        assert "<bool>" not in res.stdout and "{" not in res.stdout
