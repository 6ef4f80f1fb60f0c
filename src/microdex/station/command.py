"""`microdex run PLAN --station sim|mcs://HOST:PORT|mcs+serial://DEVICE|mcs2://HOST:PORT
[--dry-run]`."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from microdex.errors import MicrodexError
from microdex.station.errors import StationError


def load_plan(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a plan JSON file → (t, base), checked completely (io.plan_file: a full plan
    also against its scene's stage limits); InputError on bad content."""
    from microdex.io.plan_file import (
        check_plan_document,
        is_full_plan,
        read_plan_document,
        trajectory,
    )

    doc = read_plan_document(path)
    if is_full_plan(doc):
        checked = check_plan_document(doc)
        return checked.t, checked.base
    return trajectory(doc)


PlanArg = Annotated[Path, typer.Argument(help="Plan JSON file (format microdex.plan).")]
StationOpt = Annotated[str, typer.Option("--station",
                                         help="sim, mcs://HOST:PORT, mcs+serial://DEVICE or "
                                              "mcs2://HOST:PORT")]
DryRunOpt = Annotated[bool, typer.Option("--dry-run",
                                         help="Validate against the station, move nothing.")]
LogOpt = Annotated[Path | None, typer.Option("--log", help="Run log (JSON lines).")]
PeriodOpt = Annotated[float, typer.Option("--period", help="Control period (s).")]
CalibrationOpt = Annotated[Path | None, typer.Option(
    "--calibration", help="Calibration JSON (work frame → actuators); identity if omitted.")]
RealtimeOpt = Annotated[bool, typer.Option(
    "--realtime", help="Pace the simulated station on the wall clock (default: simulated "
                       "time, exact and repeatable; real stations always run in real time).")]


SeedOpt = Annotated[int, typer.Option(
    "--seed", help="Seed of the simulated station's positioning errors.")]


def run(plan_path: PlanArg, station: StationOpt = "sim", dry_run: DryRunOpt = False,
        log: LogOpt = None, period: PeriodOpt = 0.01,
        calibration: CalibrationOpt = None, realtime: RealtimeOpt = False,
        seed: SeedOpt = 0) -> None:
    """Execute a plan on a station; exit 1 on a run fault, 2 on bad input."""
    from microdex.station.clock import ManualClock
    from microdex.station.executor import ExecutionFault, Executor
    from microdex.station.station import station_from_url

    try:
        t, base = load_plan(plan_path)
        cal = None
        if calibration is not None:
            from microdex.calibration import load_calibration

            cal = load_calibration(calibration)
    except (MicrodexError, OSError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    try:
        clock = ManualClock() if station == "sim" and not realtime else None
        st = station_from_url(station, calibration=cal, clock=clock, seed=seed)
    except StationError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from None
    try:
        ex = Executor(st, period=period, log_path=log)
        try:
            traj = ex.prepare(t, base)
        except MicrodexError as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(2) from None
        if dry_run:
            typer.echo(f"plan valid for {station}: {traj.t.size} samples over "
                       f"{traj.duration:.3f} s")
            return
        try:
            if station == "sim" and _has_scene(plan_path):
                _run_twin(plan_path, st, period, log)
                return
            result = ex.run(traj)
        except ExecutionFault as e:
            typer.echo(e.result.summary(), err=False)
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(1) from None
        except MicrodexError as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(1) from None
        typer.echo(result.summary())
    finally:
        try:
            st.close()
        except Exception as e:  # closing must not hide the run's outcome
            print(f"warning: closing the station failed: {e}", file=sys.stderr)


def _has_scene(plan_path: Path) -> bool:
    """A full plan file (with its scene) can drive the digital twin; bare bases cannot."""
    from microdex.io.plan_file import is_full_plan, read_plan_document

    return is_full_plan(read_plan_document(plan_path))


def _run_twin(plan_path: Path, st: Any, period: float, log: Path | None) -> None:
    """On the simulated station, also simulate the object under the measured bases."""
    from microdex.planning import load_plan as load_full_plan
    from microdex.station.twin import DigitalTwin

    plan = load_full_plan(plan_path)
    run = DigitalTwin(plan.scene, st, refresh=0).run(plan, period=period, log_path=log)
    typer.echo(run.execution.summary())
    typer.echo("simulated object: " + run.trace.describe())
    if not run.trace.outcome.success:
        raise typer.Exit(1)
