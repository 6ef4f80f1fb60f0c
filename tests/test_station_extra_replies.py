"""A controller that sends one reply line more than asked (or a stale line left from an
earlier command): every later reply would be read one line late, a position taken for a
state, a stale error count for the true one. The link must see it, end in one line and
stop every axis on a second connection.

Truth: the emulated controller's own channel record; the extra line comes from a subclass
of the MCS2 emulator that adds it to one batch of replies, as a real one would send it.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from station_contract import smooth_plan

from microdex.station import (
    ConnectionLost,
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
from microdex.station.transport import LineLink


class ChattyMcs2(Mcs2Emulator):
    """The MCS2 emulator answering the next batch of commands after `chatter(line)` with
    `line` added before its replies (a stale line) or after them (one line too many)."""

    def __init__(self, controller: SimController) -> None:
        super().__init__(controller)
        self.extra: tuple[str, bytes] | None = None
        self.sent_extra = threading.Event()

    def chatter(self, where: str, line: bytes) -> None:
        self.extra = (where, line)

    def answer_lines(self, buf: bytes) -> tuple[list[bytes], bytes] | None:
        answered = super().answer_lines(buf)
        if answered is None or not answered[0] or self.extra is None:
            return answered
        (where, line), self.extra = self.extra, None
        out = answered[0]
        out = [line + self.eol, *out] if where == "before" else [*out, line + self.eol]
        self.sent_extra.set()
        return out, answered[1]


@contextlib.contextmanager
def rig() -> Iterator[tuple[ChattyMcs2, SimController, Mcs2Stage, ManualClock]]:
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, seed=3, referenced=True)
    with ChattyMcs2(ctrl) as emu:
        stage = Mcs2Stage(TcpTransport(emu.host, emu.port, timeout=10.0), clock=clock)
        try:
            yield emu, ctrl, stage, clock
        finally:
            stage.close()


def stopped_since(ctrl: SimController, t: float) -> list[int]:
    return [ch for ch in range(6)
            if any(why == "stop" and when >= t for when, why in ctrl.history(ch))]


@pytest.mark.parametrize("where", ["before", "after"])
@pytest.mark.parametrize("line", [b"0", b"123456", b'0,"No error"'])
def test_an_extra_reply_line_fails_the_link_and_the_stop_goes_through(
        where: str, line: bytes) -> None:
    """Before: the stale line was read as channel 0's position and every reply after it
    one late; after: the next read took it for channel 0's position."""
    with rig() as (emu, ctrl, stage, clock):
        ctrl.move_to(2, 50e-6)  # a moving axis, for the stop to stop
        emu.chatter(where, line)
        with pytest.raises(ConnectionLost, match="reply line more than asked") as info:
            stage.read(list(range(6)))
        assert "\n" not in str(info.value)
        if where == "after":  # before: the replies' last line is the one left over
            assert repr(line.decode()) in str(info.value)
        with pytest.raises(ConnectionLost, match="reply line more than asked"):
            stage.read([0])  # the link is failed: nothing read from it is trusted
        t_stop = clock.now()
        stage.stop_all()  # raises if no second connection confirmed it
        assert stopped_since(ctrl, t_stop) == list(range(6))
        assert not ctrl.state(2).moving


@pytest.mark.parametrize("where", ["before", "after"])
def test_an_extra_reply_line_mid_run_stops_every_axis_and_completes_the_log(
        where: str, tmp_path: Path) -> None:
    with rig() as (emu, ctrl, stage, clock):
        armed: list[float] = []

        def on_tick(k: int, now: float) -> None:
            if k == 20:
                armed.append(clock.now())
                emu.chatter(where, b"0")

        log = tmp_path / "run.jsonl"
        ex = Executor(Station([(stage, c) for c in range(6)]), period=0.01, log_path=log,
                      on_tick=on_tick)
        with pytest.raises(ExecutionFault, match="reply line more than asked") as info:
            ex.run(*smooth_plan(0.5, 51, amplitude=50e-6))
        assert "\n" not in str(info.value)
        assert info.value.result.ticks <= 22  # seen at the exchange that got it
        stop = info.value.result.stop
        assert stop is not None and stop.failures == ()
        assert stopped_since(ctrl, armed[0]) == list(range(6))
        assert not any(ctrl.state(c).moving for c in range(6))
    records = read_log(log)
    assert records[-1]["type"] == "final" and "more than asked" in records[-1]["error"]
    assert any(r.get("kind") == "stop_all" for r in records)


def test_a_stale_line_waiting_before_an_exchange_is_seen_before_the_write() -> None:
    """A line the peer sent on its own, before the host asked anything: the exchange
    refuses to write (its replies would be read one late) and names the line."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    got: list[bytes] = []

    def peer() -> None:
        conn, _ = srv.accept()
        with conn:
            conn.sendall(b"stale\r\n")
            conn.settimeout(2.0)
            with contextlib.suppress(OSError):
                got.append(conn.recv(100))

    th = threading.Thread(target=peer, daemon=True)
    th.start()
    tr = TcpTransport("127.0.0.1", srv.getsockname()[1], timeout=1.0)
    link = LineLink(tr, eol=b"\r\n")
    try:
        assert select.select([tr._sock], [], [], 5.0)[0]  # the stale line has arrived
        with pytest.raises(ConnectionLost, match=r"more than asked \('stale', before the exchange"):
            link.exchange([":DEV:NOCH?"], 1)
    finally:
        link.close()
        th.join(timeout=5)
        srv.close()
    assert got in ([], [b""])  # nothing was written


def test_a_stray_carriage_return_is_no_reply_line() -> None:
    """A peer ending its lines LF CR leaves a CR behind each: no line, and the next reply
    reads the same with it (it is stripped), so it does not fail the link."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)

    def peer() -> None:
        conn, _ = srv.accept()
        with conn:
            conn.settimeout(5.0)
            for reply in (b"6\n\r", b"7\n\r"):
                with contextlib.suppress(OSError):
                    conn.recv(100)
                    conn.sendall(reply)

    th = threading.Thread(target=peer, daemon=True)
    th.start()
    link = LineLink(TcpTransport("127.0.0.1", srv.getsockname()[1], timeout=2.0))
    try:
        assert link.exchange(["Q"], 1) == ["6"]
        assert link.exchange(["Q"], 1)[0].strip() == "7"
        assert link.broken is None
    finally:
        link.close()
        th.join(timeout=5)
        srv.close()
