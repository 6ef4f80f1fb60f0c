"""An MCS2 that reports more free stream buffer than it has: the host bounds what it sends
by what it has sent, the 1024-frame buffer and the frames the stream rate can have played,
and refuses an impossible report (one line, every axis stopped) before the controller's
buffer overflows.

Truth: the emulator's own buffer (`StreamPlayer`), which refuses a frame beyond 1024 with a
buffer overflow; the misreport is a subclass of the emulator that changes only its answer
to `:STR:FREE?`.
"""

from __future__ import annotations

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


class Rig:
    """A misreporting emulator on a manual clock (exact, repeatable) and a station on it."""

    def __init__(self, report: Callable[[int], int], query: str = "FREE?") -> None:
        self.clock = ManualClock()
        self.ctrl = SimController(6, clock=self.clock, seed=4, referenced=True)
        self.emu = MisreportingMcs2(self.ctrl, report, query).start()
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

    def make(report: Callable[[int], int], query: str = "FREE?") -> Rig:
        made.append(Rig(report, query))
        return made[-1]

    yield make
    for r in made:
        r.close()


def overflowed(rig: Rig) -> bool:
    return any("overflow" in why for _, why in rig.emu.stream.events)


def stream(rig: Rig, log: Path) -> ExecutionFault:
    """Stream a 3 s plan (1501 frames, more than the buffer); the fault it ends in."""
    ex = Executor(rig.station, mode="stream", stream_rate=RATE, log_path=log)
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


@pytest.mark.parametrize("where", ["before the query", "after the reply"])
def test_a_host_late_by_100_ms_is_never_refused_by_the_bound(
        where: str, rigged: Rigged, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A stalled host (or a slow link) only adds to the time the host counts: at every
    third poll 100 ms pass before the query reaches the controller (it has played 50
    frames more) or after its reply, and an honest controller plays to the end. A bound
    timed before the exchange would refuse the first of them (50 frames over it)."""
    rig = rigged(lambda free: free)
    status = rig.stage.stream_status
    polls: list[int] = []

    def late(chans: list[int]) -> tuple[int, int, dict[int, object]]:
        polls.append(1)
        stall = len(polls) % 3 == 0
        if stall and where == "before the query":
            rig.clock.sleep(0.1)
        reply = status(chans)
        if stall and where == "after the reply":
            rig.clock.sleep(0.1)
        return reply

    monkeypatch.setattr(rig.stage, "stream_status", late)
    ex = Executor(rig.station, mode="stream", stream_rate=RATE, log_path=tmp_path / "r.jsonl")
    result = ex.run(ex.prepare(*smooth_plan(3.0, 301, amplitude=150e-6)))
    assert result.status == "completed" and result.extras["frames_sent"] == 1501
    assert len(polls) >= 9 and not overflowed(rig)
