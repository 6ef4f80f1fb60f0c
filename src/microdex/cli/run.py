"""`microdex run PLAN --station sim|mcs://HOST:PORT|mcs+serial://DEVICE|mcs2://HOST:PORT
[--dry-run]`: execute a plan, exit codes as `microdex.cli.errors`."""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from microdex.cli.errors import check_not_an_input, check_writable, fail
from microdex.errors import InputError, MicrodexError
from microdex.station.errors import StationError
from microdex.station.signals import (
    StopSignals,
    describe_interrupt,
    exit_code,
    shielded,
    stop_all_shielded,
)

if TYPE_CHECKING:
    import numpy as np

    from microdex.planning import Plan


def _read_plan(path: Path) -> tuple[Any, Plan | None, np.ndarray, np.ndarray]:
    """The plan file read once and checked completely (io.plan_file: a full plan also
    against its scene's stage limits): (document, the Plan of a full plan else None, t,
    base); InputError on bad content."""
    from microdex.io.plan_file import (
        check_plan_document,
        is_full_plan,
        read_plan_document,
        trajectory,
    )
    from microdex.io.plans import plan_from_file

    doc = read_plan_document(path)
    if not is_full_plan(doc):
        return (doc, None, *trajectory(doc))
    plan = plan_from_file(check_plan_document(doc))
    return doc, plan, plan.samples.t, plan.samples.base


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
StreamOpt = Annotated[bool, typer.Option(
    "--stream", help="On mcs2://: play the plan by the controller's trajectory stream "
                     "(no host control loop; see docs/station.md).")]
StreamRateOpt = Annotated[int | None, typer.Option(
    "--stream-rate", help="Frames per second of --stream (1 to 560; default 500).")]
ClosedLoopOpt = Annotated[bool, typer.Option(
    "--closed-loop", help="Watch the object and the fibres with the camera and correct the "
                          "plan (tare, squeeze, lift, pose), on the simulated station; see "
                          "docs/closed_loop.md.")]
CameraOpt = Annotated[str | None, typer.Option(
    "--camera", help="With --closed-loop on mcs:// or mcs2://: the camera; twin is the "
                     "digital twin's (the object simulated under the measured positions), "
                     "for an emulated controller.")]
ProgressOpt = Annotated[bool, typer.Option(
    "--progress", help="Plain progress lines on stderr, one per phase (for logs and CI); "
                       "a terminal shows a live display without it.")]


def run(plan_path: PlanArg, station: StationOpt = "sim", dry_run: DryRunOpt = False,
        log: LogOpt = None, period: PeriodOpt = 0.01,
        calibration: CalibrationOpt = None, realtime: RealtimeOpt = False,
        seed: SeedOpt = 0, stream: StreamOpt = False, stream_rate: StreamRateOpt = None,
        progress: ProgressOpt = False, closed_loop: ClosedLoopOpt = False,
        camera: CameraOpt = None) -> None:
    """Execute a plan on a station; exit 1 on a run fault, 2 on bad input.

    SIGINT, SIGTERM, SIGHUP: every axis stopped, log completed, exit 130, 143, 129.
    """
    with StopSignals(until_exit=True) as signals:
        try:
            if log is not None:
                try:  # before the station is reached: the log cannot be a file
                    check_writable("--log", str(log))
                    check_not_an_input("--log", log, {"plan file": plan_path,
                                                      "calibration file": calibration})
                except InputError as e:
                    fail(e, signals=signals)
            if closed_loop:
                _refuse_with_closed_loop(dry_run=dry_run, stream=stream,
                                         stream_rate=stream_rate is not None,
                                         period=period != 0.01, calibration=calibration
                                         is not None, realtime=realtime, progress=progress)
                _closed_loop(plan_path, station, log, seed, signals, camera)
            else:
                if camera is not None:
                    fail(InputError("--camera", camera, "needs --closed-loop"))
                _execute(plan_path, station, dry_run, log, period, calibration, realtime,
                         seed, signals, stream, stream_rate, progress)
        except KeyboardInterrupt as e:  # one that came after the station was closed
            typer.echo(f"error: {describe_interrupt(e)}", err=True)
            raise typer.Exit(signals.exit_code or exit_code(signal.SIGINT)) from None
        except typer.Exit as e:  # a signal sets the status, whatever else went wrong
            raise typer.Exit(signals.exit_code or e.exit_code) from None
        except OSError as e:  # no terminal to report to (a hang-up closed it)
            if e.errno not in GONE or e.filename is not None or signals.exit_code is None:
                raise
            _without_terminal()
            raise typer.Exit(signals.exit_code) from None


def _execute(plan_path: Path, station: str, dry_run: bool, log: Path | None, period: float,
             calibration: Path | None, realtime: bool, seed: int, signals: StopSignals,
             stream: bool = False, stream_rate: int | None = None,
             progress: bool = False) -> None:
    """The work of `run`, under its signal handling."""
    from microdex.cli.progress import RunProgress, progress_mode
    from microdex.planning.margins import margin_warnings
    from microdex.station.clock import ManualClock
    from microdex.station.executor import ExecutionFault, Executor
    from microdex.station.station import station_from_url
    from microdex.station.stream import DEFAULT_RATE, MAX_RATE

    st = ex = None
    try:
        if stream_rate is not None and not stream:
            raise InputError("--stream-rate", stream_rate, "needs --stream")
        if stream_rate is not None and not 1 <= stream_rate <= MAX_RATE:
            raise InputError("--stream-rate", stream_rate, f"must be 1 to {MAX_RATE} Hz")
        doc, plan, t, base = _read_plan(plan_path)  # read and checked once
        cal = None
        if calibration is not None:
            from microdex.io import load_calibration

            cal = load_calibration(calibration)
    except (MicrodexError, OSError) as e:
        fail(e, signals=signals)
    try:
        try:
            clock = ManualClock() if station == "sim" and not realtime else None
            st = station_from_url(station, calibration=cal, clock=clock, seed=seed)
        except StationError as e:
            _log_unstarted(log, station, "connect", str(e))
            fail(e, signals=signals)
        twin = _twin(plan, st) if station == "sim" and not dry_run else None
        phases = [] if plan is None else [(p.name, p.t_start, p.t_end) for p in plan.phases]
        shown = RunProgress(phases, float(t[-1]), progress_mode(progress))
        ex = Executor(st, period=period, log_path=log,
                      mode="stream" if stream else "feedforward",
                      stream_rate=stream_rate or DEFAULT_RATE,
                      on_measured=None if twin is None else twin.on_measured,
                      on_progress=None if shown.mode == "off" else shown.update)
        try:
            traj = ex.prepare(t, base)  # validated and the link probed once
        except MicrodexError as e:
            fail(e, signals=signals)
        if dry_run:
            signals.check()
            for warning in margin_warnings(doc):  # the plan's own warning checks
                typer.echo(f"warning: {warning}", err=True)
            typer.echo(f"plan valid for {station}: {traj.t.size} samples over "
                       f"{traj.duration:.3f} s")
            return
        try:
            if twin is not None and plan is not None:  # with its scene: drive the twin
                twin.follow(plan)
                with shown:
                    executed = ex.run(traj)
                _report_twin(twin.finish(executed))
                signals.check()
                return
            with shown:
                result = ex.run(traj)
        except ExecutionFault as e:
            signals.acknowledge()  # the axes are stopped and the log complete: report
            typer.echo(e.result.summary(), err=False)
            fail(e)
        except MicrodexError as e:
            fail(e, signals=signals)
        signals.check()
        typer.echo(result.summary())
    except KeyboardInterrupt as e:  # a signal outside the executor's own stop path
        failed = stop_all(st)
        if ex is None or not ex.log_opened:  # else the executor completes its own log
            _log_unstarted(log, station, "connect" if st is None else "before the run",
                           describe_interrupt(e) + failed)
        typer.echo(f"error: {describe_interrupt(e)}{failed}", err=True)
        raise typer.Exit(exit_code(signal.SIGINT)) from None
    finally:
        with shielded():
            close_station(st)


GONE = (errno.EIO, errno.EPIPE)
"""A write's errors once the terminal or the pipe read from is gone."""


def _without_terminal() -> None:
    """Send what is still to be printed to the null device: the terminal is gone (the
    axes are stopped and the log complete), and the text that could not be written must
    not fail the exit again, turning the signal's status into another."""
    null = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - open until the exit
    sys.stdout = sys.stderr = null


def _refuse_with_closed_loop(**given: bool) -> None:
    """The options `run --closed-loop` has no use for: one line naming the first given."""
    from microdex.station.closed_loop import not_with

    for name, set_ in given.items():
        if set_:
            fail(not_with(f"--{name.replace('_', '-')}", "--closed-loop"))


def _closed_loop(plan_path: Path, station: str, log: Path | None, seed: int,
                 signals: StopSignals, camera: str | None = None) -> None:
    """`run --closed-loop`: read and check the plan, then `cli.closed_loop`."""
    from microdex.cli.closed_loop import run_closed_loop

    try:
        _, plan, _, _ = _read_plan(plan_path)
    except (MicrodexError, OSError) as e:
        fail(e, signals=signals)
    run_closed_loop(plan, station, log, seed, signals, camera)


def _log_unstarted(log: Path | None, station: str, phase: str, message: str) -> None:
    """The run log of a run that never started (a log that cannot be written is not
    what to report: the fault is)."""
    from microdex.io.runlog import write_unstarted_fault

    with shielded(), contextlib.suppress(OSError):
        write_unstarted_fault(log, station, phase, message)


def stop_all(st: Any) -> str:
    """Stop every axis of station `st` (if connected), shielded from signals: "; stop
    failed: ..." or ""."""
    return "" if st is None else stop_all_shielded(st)


def close_station(st: Any) -> None:
    """Close the station; a failure is a warning, never hiding the run's outcome."""
    if st is None:
        return
    try:
        st.close()
    except Exception as e:
        print(f"warning: closing the station failed: {e}", file=sys.stderr)


def _twin(plan: Plan | None, st: Any) -> Any:
    """On the simulated station, a full plan's digital twin (its scene simulates the
    object under the measured bases); None for a bare trajectory."""
    if plan is None:
        return None
    from microdex.station.twin import DigitalTwin

    return DigitalTwin(plan.scene, st, refresh=0)


def _report_twin(run: Any) -> None:
    """The execution and the simulated object; exit 1 if the object's manipulation failed."""
    typer.echo(run.execution.summary())
    typer.echo("simulated object: " + run.trace.describe())
    if not run.trace.outcome.success:
        raise typer.Exit(1)
