"""An MCS2 that reports more free stream buffer than it has: the host bounds what it sends
by what it has sent, the 1024-frame buffer and the frames the stream rate can have played,
and refuses an impossible report (one line, every axis stopped) before the controller's
buffer overflows.

Truth: the emulator's own buffer (`StreamPlayer`), which refuses a frame beyond 1024 with a
buffer overflow; the misreport is a subclass of the emulator that changes only its answer
to `:STR:FREE?`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from station_contract import smooth_plan
from test_station_command import invoke, write_plan

from microdex.station import (
    ExecutionFault,
    Executor,
    ManualClock,
    Mcs2Stage,
    SimController,
    Station,
    TcpTransport,
    read_log,
)
from microdex.station.emulators import Mcs2Emulator
from microdex.station.emulators import mcs2_stream as ms
from microdex.station.stream import CLOCK_TOLERANCE

RATE = 500
BUFFER = ms.BUFFER_FRAMES


class MisreportingMcs2(Mcs2Emulator):
    """The MCS2 emulator answering `:STR:FREE?` (or another stream query, `query`) with
    `report(the true value)`."""

    def __init__(self, controller: SimController, report: Callable[[int], int],
                 query: str = "FREE?") -> None:
        super().__init__(controller)
        self.report = report
        self.query = query

    def _stream(self, prop: str, arg: str) -> list[str]:
        replies = super()._stream(prop, arg)
        if prop == self.query and replies:
            return [str(self.report(int(replies[0])))]
        return replies


class EarlyFreeingPlayer(ms.StreamPlayer):
    """A stream that frees a frame's place as soon as the axes start towards it (the
    emulator's own frees it once reached): an MCS2 of the other reading of the guide,
    whose free count runs one frame above the emulator's while it plays."""

    def played(self, now: float) -> int:
        reached = super().played(now)
        return min(self.sent, reached + 1) if self.state == ms.RUNNING and self.started_at \
            is not None else reached


class EarlyFreeingMcs2(MisreportingMcs2):
    """An honest MCS2 emulator (every report true) with `EarlyFreeingPlayer`."""

    def __init__(self, controller: SimController, report: Callable[[int], int],
                 query: str = "FREE?") -> None:
        super().__init__(controller, report, query)
        self.stream = EarlyFreeingPlayer(self.controller, self._error)


class BoundLiarMcs2(MisreportingMcs2):
    """An MCS2 emulator that reports the most free buffer the host accepts (`check_free`'s
    bound, from the frames it got, the time since `:STR:OPEN` and the stream rate), plus
    `over`: a liar as bold as the host allows, or one frame bolder."""

    def __init__(self, controller: SimController, over: int) -> None:
        super().__init__(controller, lambda free: free)
        self.over = over
        self.opened_at = 0.0

    def _stream(self, prop: str, arg: str) -> list[str]:
        now = self.controller.clock.now()
        if prop == "OPEN":
            self.opened_at = now
        replies = super()._stream(prop, arg)
        if prop != "FREE?" or self.stream.state == ms.IDLE:
            return replies
        sent, rate = self.stream.sent, self.stream.rate
        playable = min(sent, math.floor((now - self.opened_at) * rate
                                        * (1 + CLOCK_TOLERANCE)) + 1)
        return [str(BUFFER - (sent - playable) + self.over)]


class Rig:
    """A misreporting emulator on a manual clock (exact, repeatable) and a station on it."""

    def __init__(self, report: Callable[[int], int], query: str = "FREE?",
                 emulator: type[MisreportingMcs2] = MisreportingMcs2) -> None:
        self.clock = ManualClock()
        self.ctrl = SimController(6, clock=self.clock, seed=4, referenced=True)
        self.emu = emulator(self.ctrl, report, query).start()
        self.stage = Mcs2Stage(TcpTransport(self.emu.host, self.emu.port, timeout=10.0),
                               clock=self.clock)
        self.station = Station([(self.stage, c) for c in range(6)], name="mcs2-emulator")

    def close(self) -> None:
        self.stage.close()
        self.emu.stop()


Rigged = Callable[..., Rig]


@pytest.fixture
def rigged() -> Iterator[Rigged]:
    made: list[Rig] = []

    def make(report: Callable[[int], int], query: str = "FREE?",
             emulator: type[MisreportingMcs2] = MisreportingMcs2) -> Rig:
        made.append(Rig(report, query, emulator))
        return made[-1]

    yield make
    for r in made:
        r.close()


def overflowed(rig: Rig) -> bool:
    return any("overflow" in why for _, why in rig.emu.stream.events)


def stream(rig: Rig, log: Path) -> ExecutionFault:
    """Stream a 3 s plan (1501 frames, more than the buffer); the fault it ends in."""
    return stream_on(rig.station, log)


def stream_on(station: Station, log: Path) -> ExecutionFault:
    """`stream` on any station."""
    ex = Executor(station, mode="stream", stream_rate=RATE, log_path=log)
    traj = ex.prepare(*smooth_plan(3.0, 301, amplitude=150e-6))
    with pytest.raises(ExecutionFault) as info:
        ex.run(traj)
    return info.value


REPORTS = {
    "more free than the buffer holds": lambda free: BUFFER + 1,
    "a full buffer always free": lambda free: BUFFER,  # within the buffer: not drained
    "an overstatement of 100 frames": lambda free: min(free + 100, BUFFER),
    "a negative count": lambda free: -1,
}


@pytest.mark.parametrize("case", list(REPORTS))
def test_an_impossible_free_buffer_report_is_refused_before_an_overflow(
        case: str, rigged: Rigged, tmp_path: Path) -> None:
    rig = rigged(REPORTS[case])
    fault = stream(rig, tmp_path / "run.jsonl")
    message = str(fault)
    assert "\n" not in message and "free stream buffer" in message, message
    assert not overflowed(rig), rig.emu.stream.events  # the host sent no frame too many
    assert any("aborted" in why for _, why in rig.emu.stream.events)
    assert all(not rig.ctrl.state(c).moving and rig.ctrl.physical_velocity(c) == 0.0
               for c in range(6))
    records = read_log(tmp_path / "run.jsonl")
    assert records[-1]["type"] == "final" and "free stream buffer" in records[-1]["error"]
    assert any(r.get("kind") == "stop_all" for r in records)


def test_an_understated_free_buffer_is_played_to_the_end(
        rigged: Rigged, tmp_path: Path) -> None:
    # less free than there is is possible (a report taken earlier): the host sends less
    rig = rigged(lambda free: max(free - 30, 0))
    ex = Executor(rig.station, mode="stream", stream_rate=RATE, log_path=tmp_path / "r.jsonl")
    result = ex.run(ex.prepare(*smooth_plan(3.0, 301, amplitude=150e-6)))
    assert result.status == "completed" and result.extras["frames_sent"] == 1501


def test_cli_ends_an_overstating_controller_in_one_line(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(3.0, 301, amplitude=150e-6))
    ctrl = SimController(6, referenced=True, seed=5)  # real clock, like the CLI
    with MisreportingMcs2(ctrl, lambda free: BUFFER) as emu:
        code, _, err = invoke(str(plan), "--station", f"mcs2://127.0.0.1:{emu.port}",
                              "--stream", "--log", str(tmp_path / "run.jsonl"))
        assert not any("overflow" in why for _, why in emu.stream.events), emu.stream.events
        assert not any(ctrl.state(c).moving for c in range(6))
    assert code == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "free stream buffer" in lines[0], lines


@pytest.mark.parametrize("state", [3, 7, -1])
def test_an_unknown_stream_state_is_refused_at_the_first_poll(state: int, rigged: Rigged,
                                                              tmp_path: Path) -> None:
    # not idle, armed or running: the host used to go on polling a stream of unknown state
    # until its end margin (5 s past the plan) ran out
    rig = rigged(lambda _: state, "STAT?")
    fault = stream(rig, tmp_path / "run.jsonl")
    assert f"stream state {state}" in str(fault), fault
    assert fault.result.ticks == 1
    assert any("aborted" in why for _, why in rig.emu.stream.events)
    assert all(not rig.ctrl.state(c).moving for c in range(6))


@pytest.mark.parametrize("emulator", [MisreportingMcs2, EarlyFreeingMcs2])
@pytest.mark.parametrize("stall_s", [0.1, 0.3])
@pytest.mark.parametrize("where", ["before the query", "after the reply"])
def test_a_late_host_is_never_refused_by_the_bound(
        where: str, stall_s: float, emulator: type[MisreportingMcs2], rigged: Rigged,
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A stalled host (or a slow link) only adds to the time the host counts: at every
    third poll 100 or 300 ms pass before the query reaches the controller (it has played
    50 or 150 frames more) or after its reply, and an honest controller plays to the end.
    A bound timed before the exchange would refuse the first of them; one without its
    frame of slack would refuse, at the first poll, a controller that frees a frame's
    place as the axes start towards it (`EarlyFreeingMcs2`)."""
    rig = rigged(lambda free: free, "FREE?", emulator)
    status = rig.stage.stream_status
    polls: list[int] = []

    def late(chans: list[int]) -> tuple[int, int, dict[int, object]]:
        polls.append(1)
        stall = len(polls) % 3 == 0
        if stall and where == "before the query":
            rig.clock.sleep(stall_s)
        reply = status(chans)
        if stall and where == "after the reply":
            rig.clock.sleep(stall_s)
        return reply

    monkeypatch.setattr(rig.stage, "stream_status", late)
    ex = Executor(rig.station, mode="stream", stream_rate=RATE, log_path=tmp_path / "r.jsonl")
    result = ex.run(ex.prepare(*smooth_plan(3.0, 301, amplitude=150e-6)))
    assert result.status == "completed" and result.extras["frames_sent"] == 1501
    assert len(polls) >= 9 and not overflowed(rig)


@pytest.mark.parametrize("over", [0, 1])
def test_the_bound_is_the_most_the_host_trusts(over: int, tmp_path: Path) -> None:
    """A liar at the bound (`over` 0) is trusted: the host fills what it claims, one frame
    or more beyond what its buffer holds (its stream started after the open, and frees a
    frame once reached), and the controller's own overflow stop ends the stream: a fault
    in one line, every axis stopped. One frame bolder (`over` 1) is refused before a frame
    too many is sent. Nothing beyond the bound is ever sent (docs/station.md)."""
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, seed=4, referenced=True)
    with BoundLiarMcs2(ctrl, over) as emu:
        stage = Mcs2Stage(TcpTransport(emu.host, emu.port, timeout=10.0), clock=clock)
        try:
            station = Station([(stage, c) for c in range(6)], name="mcs2-emulator")
            rig_fault = stream_on(station, tmp_path / "run.jsonl")
        finally:
            stage.close()
    message = str(rig_fault)
    assert "\n" not in message
    if over:
        assert "free stream buffer reported" in message, message
        assert not any("overflow" in why for _, why in emu.stream.events)
    else:
        assert "Buffer overflow" in message, message
        assert any("overflow" in why for _, why in emu.stream.events)
    assert all(not ctrl.state(c).moving and ctrl.physical_velocity(c) == 0.0
               for c in range(6))
    records = read_log(tmp_path / "run.jsonl")
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert any(r.get("kind") == "stop_all" for r in records)
