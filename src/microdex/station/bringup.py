"""Station bring-up: read every channel, find the reference marks, jog one channel, home.

These are the steps before `microdex run` on a controller after power-up (docs/station.md,
"Bringing a station up"). Every motion here stops every axis of the station on any failure
or stop signal before the error goes on (`stopping_all`), and waits with a deadline.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any

from microdex.budgets import PLAUSIBLE
from microdex.errors import InputError
from microdex.station.errors import StationError
from microdex.station.signals import shielded
from microdex.station.station import AxisRef, Station

DIRECTIONS = ("forward", "backward")
"""Start directions of the reference search: towards positive or negative positions."""


@dataclass(frozen=True)
class ChannelStatus:
    """What one station axis reports: position (m), referenced, moving, fault."""

    axis: str
    stage: str
    channel: int
    position_m: float
    referenced: bool
    moving: bool
    fault: str | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self)


def channel_status(st: Station) -> list[ChannelStatus]:
    """Read every axis of `st` (one read per stage)."""
    out = []
    for stage in st.stages:
        axes = [a for a in st.axes if a.stage is stage]
        readings = stage.read([a.channel for a in axes])
        for a in axes:
            r = readings[a.channel]
            out.append(ChannelStatus(a.label, stage.name, a.channel, r.position,
                                     r.status.referenced, r.status.moving, r.status.fault))
    return out


def status_table(rows: list[ChannelStatus]) -> str:
    """A plain-text table of `channel_status` rows, positions in µm."""
    lines = [f"{'axis':<11} {'stage':<8} {'ch':>2} {'position µm':>13} "
             f"{'referenced':<10} {'moving':<6} error"]
    for r in rows:
        lines.append(f"{r.axis:<11} {r.stage[:8]:<8} {r.channel:>2} {r.position_m * 1e6:>13.3f} "
                     f"{'yes' if r.referenced else 'no':<10} {'yes' if r.moving else 'no':<6} "
                     f"{r.fault or '-'}")
    return "\n".join(lines)


@contextmanager
def stopping_all(st: Station) -> Iterator[None]:
    """On any exception or stop signal inside: stop every axis (shielded from further
    signals), note a failed stop on the exception, and let it go on. A signal held during
    the stop comes out as the shield ends; the note goes on it too."""
    try:
        yield
    except BaseException as e:
        failures: list[str] = []
        try:
            with shielded():
                failures = st.stop_all()
        except BaseException as later:
            if failures:
                later.add_note(f"stop failed: {', '.join(failures)}")
            raise
        finally:
            if failures:
                e.add_note(f"stop failed: {', '.join(failures)}")
        raise


def select_axes(st: Station, channel: int | None, field: str = "--channel") -> list[AxisRef]:
    """The axis wired to controller channel `channel`, or every axis when None; `field`
    names the argument in the error."""
    if channel is None:
        return list(st.axes)
    found = [a for a in st.axes if a.channel == channel]
    if not found:
        raise InputError(field, channel,
                         f"is not a channel of this station ({[a.channel for a in st.axes]})")
    return found


def _check_fault(rows: list[ChannelStatus]) -> None:
    """Refuse, before motion, channels that report a fault (as the executor does)."""
    faulted = [f"{r.axis} (channel {r.channel}): {r.fault}" for r in rows if r.fault]
    if faulted:
        raise StationError(f"channel fault: {'; '.join(faulted)}; clear it before moving")


def _check_speed(axes: list[AxisRef], speed: float | None) -> None:
    """Refuse, before any motion, a speed (m/s) below the stage's floor (`min_velocity`:
    slower rounds to the controller's "no limit") or beyond its limit."""
    if speed is None:
        return
    for a in axes:
        low, top = a.stage.min_velocity, a.stage.limits.velocity
        if not (math.isfinite(speed) and low <= speed <= top):
            raise InputError(f"--speed {speed * 1e6:g} µm/s", None,
                             f"must be at least {low * 1e6:g} µm/s and at most the stage's "
                             f"{top * 1e6:g} µm/s")


@contextmanager
def _at_speed(a: AxisRef, speed: float | None) -> Iterator[None]:
    """Run a motion of `a` at `speed` (m/s; as set if None) and set the speed it had back
    after a motion that ended well (a new connection's handshake sets it anyway)."""
    previous = a.stage.velocity(a.channel)
    if speed is not None:
        a.stage.set_velocity(a.channel, speed)
    yield
    a.stage.set_velocity(a.channel, previous)


def _check_timeout(timeout: float | None) -> None:
    most = PLAUSIBLE["time"][1]
    if timeout is not None and not 0 < timeout <= most:
        raise InputError("--timeout", timeout, f"must be a positive number of seconds, at "
                                               f"most {most:g}")


def reference(st: Station, channel: int | None = None, *, direction: str = "forward",
              speed: float | None = None, timeout: float | None = None) -> list[float]:
    """Find the reference mark of one channel or of every channel, one after another.

    Each search starts towards `direction` ("forward": positive positions, "backward":
    negative; the safe side is the one free of the tools) at `speed` (m/s; the stage's
    speed limit if None) and must end within `timeout` s (default: twice the time to
    cross the travel, plus 1 s). The drivers send MCS ``:FRM<ch>,<dir>,<hold>,1`` and
    MCS2 ``:CHAN<ch>:REF:OPT <bits>`` + ``:REF<ch>`` (see `McsStage`, `Mcs2Stage`); a
    channel counts as referenced when the controller says so (MCS ``:GPPK``, MCS2
    ``:STAT?`` bit 0x0080). Returns each channel's position (m) after its search.
    """
    if direction not in DIRECTIONS:
        raise InputError("--direction", direction, "must be forward or backward")
    _check_timeout(timeout)
    axes = select_axes(st, channel)
    _check_speed(axes, speed)
    found = []
    with stopping_all(st):
        for a in axes:
            with _at_speed(a, speed):
                found.append(a.stage.reference(a.channel, direction == "backward")
                             .wait(timeout))
    return found


def jog(st: Station, channel: int, distance: float, *, speed: float | None = None,
        timeout: float | None = None) -> float:
    """Move one referenced channel by `distance` (m) from where it is; return where it
    stopped (m). Refused before motion (InputError) when the target leaves the soft limits
    (the travel, ±travel/2 around the mark, unless narrowed) or `speed` (m/s) exceeds the
    stage's limit; StationError when the channel is not referenced."""
    _check_timeout(timeout)
    if not math.isfinite(distance):
        raise InputError("distance", distance, "must be a finite number of µm")
    axes = select_axes(st, channel, "CHANNEL")
    if len(axes) != 1:
        raise InputError("CHANNEL", channel, f"is wired to {len(axes)} axes: jog one at a time")
    a = axes[0]
    _check_speed([a], speed)
    reading = a.stage.read([a.channel])[a.channel]
    _check_fault([ChannelStatus(a.label, a.stage.name, a.channel, reading.position,
                                reading.status.referenced, reading.status.moving,
                                reading.status.fault)])
    if not reading.status.referenced:
        raise StationError(f"{a.label} (channel {a.channel}) is not referenced; "
                           f"run `microdex station reference` first")
    target = reading.position + distance
    lo, hi = a.stage.soft_limits(a.channel)
    if not lo <= target <= hi:
        raise InputError(f"distance {distance * 1e6:g} µm", None,
                         f"takes channel {channel} from {reading.position * 1e3:.6f} mm to "
                         f"{target * 1e3:.6g} mm, outside its travel [{lo * 1e3:.6f}, "
                         f"{hi * 1e3:.6f}] mm")
    with stopping_all(st), _at_speed(a, speed):
        return a.stage.move_to(a.channel, target).wait(timeout)


def home(st: Station, *, speed: float | None = None,
         timeout: float | None = None) -> list[float]:
    """Move every channel to its reference position 0, one channel at a time in wiring
    order (finger 1 x, finger 1 y, finger 2 x, ...), so that no two axes move together;
    refused before motion unless every channel is referenced. Returns the end positions."""
    _check_timeout(timeout)
    rows = channel_status(st)
    _check_fault(rows)
    unreferenced = [f"{r.axis} (channel {r.channel})" for r in rows if not r.referenced]
    if unreferenced:
        raise StationError(f"not referenced: {', '.join(unreferenced)}; run "
                           f"`microdex station reference` first")
    _check_speed(list(st.axes), speed)
    ends = []
    with stopping_all(st):
        for a in st.axes:
            with _at_speed(a, speed):
                ends.append(a.stage.move_to(a.channel, 0.0).wait(timeout))
    return ends
