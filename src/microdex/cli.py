"""The `microdex` command line: thin over the library; bad input is one line and exit code 2."""

from __future__ import annotations

import json
import os
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import wraps
from pathlib import Path
from typing import Any, TypeVar

import typer

from microdex.cli_help import PlainHelpGroup
from microdex.errors import InputError, MicrodexError

app = typer.Typer(no_args_is_help=True, add_completion=False, cls=PlainHelpGroup,
                  rich_markup_mode=None,
                  help="Dexterous in-hand micro-manipulation with compliant fingers.")

F = TypeVar("F", bound=Callable[..., Any])

_BUDGET = typer.Option([], "--budget", metavar="NAME=VALUE",
                       help="Raise (or lower) a work budget for this command: samples, "
                            "regrasps, vertices, duration (s) or depth; see docs/limits.md.")


def _print_version(value: bool) -> None:
    if value:
        from microdex import __version__

        typer.echo(f"microdex {__version__}")
        raise typer.Exit()


_VERSION = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                        help="Print the version and exit.")


@app.callback()
def main(ctx: typer.Context, budget: list[str] = _BUDGET, version: bool = _VERSION) -> None:
    """Dexterous in-hand micro-manipulation with compliant fingers."""
    from microdex.io.budgets import parse_budgets, using

    with one_line_errors():
        budgets = parse_budgets(budget)
    ctx.with_resource(using(budgets))


@contextmanager
def one_line_errors() -> Iterator[None]:
    """Turn a MicrodexError, or a file that cannot be written, into one line on stderr and
    exit code 2. Warnings raised meanwhile are held back: dropped before an error (the error
    line is the only line), printed after success."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            yield
        except MicrodexError as e:
            typer.echo("error: " + str(e).replace("\n", "\\n"), err=True)  # one line
            raise typer.Exit(2) from None
        except OSError as e:
            if e.filename is None:  # not a file: a socket, a device; not bad input
                raise
            typer.echo(f"error: {e.filename} cannot be written or read "
                       f"({e.strerror or type(e).__name__})", err=True)
            raise typer.Exit(2) from None
    for w in caught:
        typer.echo(f"warning: {w.message}", err=True)


def check_writable(option: str, path: str) -> None:
    """Refuse, before any work, an output path whose folder cannot be made or written."""
    for parent in Path(path).absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(option, path, f"cannot be written: {parent} is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(option, path, f"cannot be written: {parent} is read-only")
            return


def guarded(fn: F) -> F:
    """Decorate a command so that its MicrodexErrors become one line and exit code 2."""
    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_line_errors():
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]


@app.command()
@guarded
def version() -> None:
    """Print the version."""
    from microdex import __version__

    typer.echo(__version__)


@app.command("design")
@guarded
def design_command(
    scene: str = typer.Argument(..., help="Scene file (TOML)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Check the fingers against the paper's design rules (2)-(8), (13)-(17)."""
    from microdex.design import design
    from microdex.io import load_scene
    from microdex.viz.tables import design_table

    report = design(load_scene(scene))
    if as_json:
        json.dump(report.to_json(), sys.stdout, indent=2, ensure_ascii=False)
        sys.stdout.write("\n")
    else:
        design_table(report).print()


@app.command("plan")
@guarded
def plan_command(
    scene: str = typer.Argument(..., help="Scene file (TOML)."),
    output: str = typer.Option("", "-o", "--output", help="Write the plan JSON here."),
    rotate: str = typer.Option("", "--rotate", help="Target rotation, e.g. -270deg."),
    translate: str = typer.Option("", "--translate", help="Target translation, e.g. 100um,0um."),
    no_release: bool = typer.Option(False, "--no-release",
                                    help="End holding the object (task.release = false)."),
    robust: bool = typer.Option(False, "--robust", help="Choose the forces for the best "
                                "simulated success under SPEC (docs/campaign.md)."),
    spec: str = typer.Argument("", metavar="[SPEC.toml]", help="With --robust: the "
                               "uncertainty (default: the paper's, campaign_paper_220.toml)."),
) -> None:
    """Plan the finger base trajectories of the scene's task and print phases and checks."""
    from dataclasses import replace

    from microdex.io import load_scene
    from microdex.planning import plan
    from microdex.viz.tables import plan_tables

    if output:
        check_writable("--output", output)
    if spec and not robust:
        raise InputError("SPEC.toml", spec, "is read only with --robust")
    s = load_scene(scene)
    task = task_with_overrides(s.task, rotate, translate)
    task = replace(task, release=False) if no_release else task
    if robust:
        from microdex.campaign.robust import robust_plan, summary

        r = robust_plan(replace(s, task=task), spec or None)
        p = r.plan
        typer.echo(summary(r))
    else:
        p = plan(s, task)
    for table in plan_tables(p):
        table.print()
    if output:
        typer.echo(f"plan written to {p.save(output)}")


def task_with_overrides(task: Any, rotate: str, translate: str) -> Any:
    """The scene's task with --rotate / --translate applied (units as in scene files)."""
    from dataclasses import replace

    from microdex.io import parse_quantity

    if rotate:
        task = replace(task, rotation=parse_quantity("--rotate", rotate, "angle"))
    if translate:
        parts = translate.split(",")
        if len(parts) != 2:
            raise InputError("--translate", translate, "must be DX,DY, e.g. 100um,0um")
        task = replace(task, translation=tuple(
            parse_quantity("--translate", v.strip(), "length") for v in parts))
    return task


@app.command("simulate")
@guarded
def simulate_command(
    source: str = typer.Argument(..., help="Scene file (TOML, planned first) or plan (JSON)."),
    output: str = typer.Option("", "-o", "--output", help="Write the trace to this folder."),
) -> None:
    """Simulate a plan in the quasi-static simulator; print the outcome and the events.

    Exit code 0 when the simulated manipulation succeeds, 1 when it fails, 2 on bad input.
    """
    from microdex.sim import simulate

    if output:
        check_writable("--output", str(Path(output) / "summary.json"))
    trace = simulate(load_plan_or_scene(source))
    typer.echo(trace.describe())
    if output:
        typer.echo(f"trace written to {trace.save(output)}")
    if not trace.outcome.success:
        raise typer.Exit(1)


def load_plan_or_scene(source: str) -> Any:
    """A plan file as it is, or a scene file planned with its own task."""
    from microdex.io import load_scene
    from microdex.planning import load_plan, plan

    if source.endswith(".json"):
        return load_plan(source)
    return plan(load_scene(source))


@app.command()
@guarded
def demo(
    scene: str = typer.Option("", help="Scene file of the demo (default: the shipped "
                                        "examples/paper_220um.toml)."),
    runs: str = typer.Option("runs", help="Folder in which the run folder is made."),
) -> None:
    """The main job: design, plan and simulate the paper's reference case; write a report."""
    import time

    from microdex.design import design
    from microdex.examples_data import DEMO_SCENE, shipped_path
    from microdex.io import load_scene
    from microdex.planning import plan
    from microdex.sim import simulate
    from microdex.viz.report import run_summary, write_report
    from microdex.viz.tables import design_table, plan_tables

    check_writable("--runs", str(Path(runs) / "run"))
    scene = scene or str(shipped_path(DEMO_SCENE))
    s = load_scene(scene)
    report = design(s)
    design_table(report).print()
    p = plan(s)
    for table in plan_tables(p):
        table.print()
    trace = simulate(p)
    run_dir = Path(runs) / f"{Path(scene).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    path = write_report(run_dir, scene=s, design_report=report, plan=p, trace=trace)
    typer.echo(run_summary(path, plan=p, trace=trace))
    if not trace.outcome.success:
        raise typer.Exit(1)


@app.command("examples")
@guarded
def examples_command(
    directory: str = typer.Argument(..., metavar="DIR", help="Folder to copy them into."),
) -> None:
    """Copy the shipped example scenes and campaigns into DIR (never overwrites a file)."""
    from microdex.examples_data import copy_examples

    for path in copy_examples(directory):
        typer.echo(str(path))


def _register_subsystem_commands() -> None:
    """Commands whose implementation lives with their subsystem."""
    from microdex.calibration.command import calibrate
    from microdex.campaign.command import campaign
    from microdex.station.command import run, station_app
    from microdex.station.emulate_command import emulate
    from microdex.web.command import serve

    app.command("campaign")(campaign)
    app.command("calibrate")(calibrate)
    app.command("run")(guarded(run))
    app.command("emulate")(guarded(emulate))
    app.command("serve")(serve)
    app.add_typer(station_app, name="station", cls=PlainHelpGroup)


_register_subsystem_commands()
