"""`microdex station status|reference|jog|home URL`: bring a station up."""

from __future__ import annotations

import signal
from typing import Annotated, Any

import typer

from microdex.cli.errors import exit_code_of, fail
from microdex.cli.run import close_station
from microdex.errors import MicrodexError
from microdex.station.signals import StopSignals, describe_interrupt, exit_code, shielded

station_app = typer.Typer(no_args_is_help=True, add_completion=False, rich_markup_mode=None,
                          help="Bring a station up: status, reference, jog, home.")
UrlArg = Annotated[str, typer.Argument(
    metavar="URL", help="sim, mcs://HOST:PORT, mcs+serial://DEVICE or mcs2://HOST:PORT")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
ChannelOpt = Annotated[int | None, typer.Option(
    "--channel", help="Only this controller channel (default: every channel).")]
DirectionOpt = Annotated[str, typer.Option(
    "--direction", help="Start the search forward (positive) or backward: the safe side.")]
SpeedOpt = Annotated[float | None, typer.Option(
    "--speed", help="Speed (µm/s) of the motion, at most the stage's limit.")]
TimeoutOpt = Annotated[float | None, typer.Option(
    "--timeout", help="Deadline (s) of each channel's motion (default: from the travel).")]


@station_app.command("status")
def status_command(url: UrlArg, json_out: JsonOpt = False) -> None:
    """Each channel's position, referenced or not, moving, error."""
    import json

    from microdex.station.bringup import channel_status, status_table

    rows = _bringup(url, channel_status)
    typer.echo(json.dumps([r.as_dict() for r in rows], indent=1) if json_out
               else status_table(rows))


@station_app.command("reference")
def reference_command(url: UrlArg, channel: ChannelOpt = None,
                      direction: DirectionOpt = "forward", speed: SpeedOpt = None,
                      timeout: TimeoutOpt = None) -> None:
    """Find the reference marks, one channel after another; any failure or signal stops
    every axis."""
    from microdex.station.bringup import channel_status, reference, status_table

    def work(st: Any) -> Any:
        reference(st, channel, direction=direction, speed=_si(speed), timeout=timeout)
        return channel_status(st)

    typer.echo(status_table(_bringup(url, work)))


@station_app.command("jog", context_settings={"ignore_unknown_options": True})
def jog_command(url: UrlArg,
                channel: Annotated[int, typer.Argument(help="Controller channel.")],
                distance: Annotated[float, typer.Argument(
                    help="Relative move (µm); negative ones as -100.")],
                speed: SpeedOpt = None, timeout: TimeoutOpt = None) -> None:
    """Move one referenced channel by DISTANCE µm, within its travel."""
    from microdex.station.bringup import jog

    where = _bringup(url, lambda st: jog(st, channel, distance * 1e-6, speed=_si(speed),
                                         timeout=timeout))
    typer.echo(f"channel {channel} at {where * 1e6:.3f} µm")


@station_app.command("home")
def home_command(url: UrlArg, speed: SpeedOpt = None, timeout: TimeoutOpt = None) -> None:
    """Move every referenced channel to 0, one at a time."""
    from microdex.station.bringup import channel_status, home, status_table

    def work(st: Any) -> Any:
        home(st, speed=_si(speed), timeout=timeout)
        return channel_status(st)

    typer.echo(status_table(_bringup(url, work)))


def _si(speed_um_s: float | None) -> float | None:
    return None if speed_um_s is None else speed_um_s * 1e-6


def _bringup(url: str, work: Any) -> Any:
    """Connect, do `work(station)`, close: exit codes as `exit_code_of`, 128 + N on
    signal N (every axis already stopped by `bringup.stopping_all`)."""
    from microdex.station.clock import ManualClock
    from microdex.station.station import station_from_url

    with StopSignals(until_exit=True) as signals:
        st = None
        try:
            st = station_from_url(url, clock=ManualClock() if url == "sim" else None)
            return work(st)
        except KeyboardInterrupt as e:
            typer.echo(f"error: {describe_interrupt(e)}{_notes(e)}", err=True)
            raise typer.Exit(signals.exit_code or exit_code(signal.SIGINT)) from None
        except MicrodexError as e:
            fail(f"{e}{_notes(e)}", exit_code_of(e), signals)
        finally:
            with shielded():
                close_station(st)


def _notes(e: BaseException) -> str:
    """A failed stop noted on `e`, as "; stop failed: ..."."""
    return "".join(f"; {n}" for n in getattr(e, "__notes__", ()))
