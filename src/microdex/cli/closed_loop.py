"""`microdex run PLAN --closed-loop`: the plan under the closed-loop supervisor on the
simulated station, or on mcs:// / mcs2:// stages with the digital twin's camera
(`--camera twin`), every measurement and correction in the run log
(`microdex.station.closed_loop`, shared with the web page)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from microdex.cli.errors import fail
from microdex.errors import InputError, MicrodexError
from microdex.station.signals import describe_fault, describe_interrupt, shielded

CAMERAS = ("twin",)
"""The cameras a closed loop on stages can take."""


def run_closed_loop(plan: Any, station: str, log: Path | None, seed: int,
                    signals: Any, camera: str | None = None) -> None:
    """Supervise `plan` (a full plan) on the simulated station, or on the stages of
    `station` with `camera`; exit 1 when the supervisor stops, the stages fault or the
    object's manipulation fails."""
    from microdex.station.closed_loop import ClosedLoopRun

    if plan is None:
        fail(InputError("--closed-loop", "a bare trajectory",
                        "needs a full plan (with its scene) to re-plan from measurements"),
             signals=signals)
    if station == "sim":
        if camera is not None:
            fail(InputError("--camera", camera, "is for a closed loop on mcs:// or mcs2:// "
                                                "(the simulated station has its own camera)"),
                 signals=signals)
        out = ClosedLoopRun(plan, log, seed).run()
    else:
        out = _on_stages(plan, station, log, seed, signals, camera)
    typer.echo(out.summary())
    if out.run.stopped is not None:
        fail(f"closed loop stopped, all axes at rest: {out.run.stopped}", code=1)
    if out.trace is None or not out.trace.outcome.success:
        raise typer.Exit(1)


def _on_stages(plan: Any, station: str, log: Path | None, seed: int, signals: Any,
               camera: str | None) -> Any:
    """The closed loop on a station's stages; a fault stops every axis (the plant and the
    executor see to it), completes the log and ends in one line."""
    from microdex.cli.run import _log_unstarted, close_station, stop_all
    from microdex.station.closed_loop import ClosedLoopRun
    from microdex.station.station import station_from_url

    if camera not in CAMERAS:
        given, rule = ("not given", "is needed") if camera is None else (camera, "must be twin")
        fail(InputError("--camera", given, f"{rule} for a closed loop on {station}: twin is "
                        "the digital twin's camera, for an emulated controller (no hardware "
                        "camera is wired to the closed loop yet)"), signals=signals)
    st = loop = None
    try:
        st = station_from_url(station)
        loop = ClosedLoopRun(plan, log, seed, station=st)
        return loop.run()
    except MicrodexError as e:  # StationError and ExecutionFault too: the axes are stopped
        if st is None:
            _log_unstarted(log, station, "connect", str(e))
            fail(e, signals=signals)
        signals.acknowledge()
        fail(f"closed loop stopped, all axes stopped: {e}", code=1)
    except Exception as e:  # anything else (a camera's own error): one line, not a traceback
        failed = stop_all(st)  # the run stopped them (and logged it) if it had begun
        if loop is None or loop.runlog.path is None:
            _log_unstarted(log, station, "connect" if st is None else "before the run",
                           describe_fault(e) + failed)
        signals.acknowledge()
        fail(f"closed loop stopped, all axes stopped: {describe_fault(e)}{failed}", code=1)
    except KeyboardInterrupt as e:  # a signal before the run's own handling (and log)
        if loop is None or loop.runlog.path is None:
            failed = stop_all(st)
            _log_unstarted(log, station, "connect" if st is None else "before the run",
                           describe_interrupt(e) + failed)
        raise
    finally:
        with shielded():
            close_station(st)

