"""`microdex design|plan|simulate|demo|examples`: the library's main jobs, thin over it."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import typer

from microdex.cli.errors import check_not_an_input, check_writable
from microdex.errors import InputError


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


def plan_command(
    scene: str = typer.Argument(..., help="Scene file (TOML)."),
    output: str = typer.Option("", "-o", "--output", help="Write the plan JSON here."),
    rotate: str = typer.Option("", "--rotate", help="Target rotation, e.g. -270deg."),
    translate: str = typer.Option("", "--translate", help="Target translation, e.g. 100µm,0µm."),
    no_release: bool = typer.Option(False, "--no-release",
                                    help="End holding the object (task.release = false)."),
    orientations: bool = typer.Option(False, "--orientations",
                                      help="List every resting edge: its turn, whether it is "
                                           "stable, its plan time or the refusing rule."),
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

    if orientations:
        for flag, given in (("--rotate", rotate), ("--output", output),
                            ("--no-release", no_release)):
            if given:
                raise InputError(flag, given, "cannot be combined with --orientations (each "
                                              "edge sets its own turn and is released)")
    if output:
        check_writable("--output", output)
        check_not_an_input("--output", output, {"scene file": scene, "spec file": spec or None})
    if spec and not robust:
        raise InputError("SPEC.toml", spec, "is read only with --robust")
    s = load_scene(scene)
    task = task_with_overrides(s.task, rotate, translate)
    if orientations:
        from microdex.planning.orientations import orientations as listed

        for o in listed(s, task):
            typer.echo(o.line())
        return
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
        from microdex.io.text_input import path_text

        typer.echo(f"plan written to {path_text(p.save(output))}")


def task_with_overrides(task: Any, rotate: str, translate: str) -> Any:
    """The scene's task with --rotate / --translate applied (units as in scene files)."""
    from dataclasses import replace

    from microdex.io import parse_quantity

    if rotate:
        task = replace(task, rotation=parse_quantity("--rotate", rotate, "angle"))
    if translate:
        parts = translate.split(",")
        if len(parts) != 2:
            raise InputError("--translate", translate, "must be DX,DY, e.g. 100µm,0µm")
        task = replace(task, translation=tuple(
            parse_quantity("--translate", v.strip(), "length") for v in parts))
    return task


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
        from microdex.io.text_input import path_text

        typer.echo(f"trace written to {path_text(trace.save(output))}")
    if not trace.outcome.success:
        raise typer.Exit(1)


def load_plan_or_scene(source: str) -> Any:
    """A plan file as it is, or a scene file planned with its own task."""
    from microdex.io import load_plan, load_scene
    from microdex.planning import plan

    if source.endswith(".json"):
        return load_plan(source)
    return plan(load_scene(source))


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
    made = not run_dir.exists()
    try:
        path = write_report(run_dir, scene=s, design_report=report, plan=p, trace=trace)
    except BaseException:  # a signal, a full disk: no half-written run folder of its own
        if made:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
    typer.echo(run_summary(path, plan=p, trace=trace))
    if not trace.outcome.success:
        raise typer.Exit(1)


def examples_command(
    directory: str = typer.Argument(..., metavar="DIR", help="Folder to copy them into."),
) -> None:
    """Copy the shipped example scenes and campaigns into DIR (never overwrites a file)."""
    from microdex.examples_data import copy_examples
    from microdex.io.text_input import path_text

    for path in copy_examples(directory):
        typer.echo(path_text(path))
