"""The emulators answer like the controllers, errors included; the drivers report them."""

from __future__ import annotations

import os
import socket
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from microdex.station import (
    BackendUnavailable,
    ConnectionLost,
    Fault,
    ManualClock,
    Mcs2Stage,
    McsStage,
    MotionFault,
    SimController,
    StationError,
    TcpTransport,
    station_from_url,
    vendor_available,
)
from microdex.station.emulators import Mcs2Emulator, McsEmulator
from microdex.station.mcs import parse_reply
from microdex.station.mcs2 import IS_REFERENCED, decode_state
from microdex.station.transport import LineLink


class Raw:
    """A bare socket client: send a line, read reply lines."""

    def __init__(self, port: int, eol: bytes) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.eol = eol
        self.buf = b""

    def ask(self, line: str, replies: int = 1) -> list[str]:
        self.sock.sendall(line.encode() + self.eol)
        out = []
        for _ in range(replies):
            while b"\n" not in self.buf:
                self.buf += self.sock.recv(4096)
            raw, self.buf = self.buf.split(b"\n", 1)
            out.append(raw.decode().rstrip("\r"))
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def mcs() -> Iterator[tuple[McsEmulator, Raw]]:
    emu = McsEmulator(SimController(3, clock=ManualClock())).start()
    raw = Raw(emu.port, b"\n")
    yield emu, raw
    raw.close()
    emu.stop()


@pytest.fixture
def mcs2() -> Iterator[tuple[Mcs2Emulator, Raw]]:
    emu = Mcs2Emulator(SimController(3, clock=ManualClock())).start()
    raw = Raw(emu.port, b"\r\n")
    yield emu, raw
    raw.close()
    emu.stop()


@pytest.mark.parametrize("line, reply", [
    (":GNC", ":N3"), (":SCM0", ":E-1,0"), (":FOO1", ":E-1,2"), (":GP", ":E-1,5"),
    (":GP0,1", ":E-1,6"), (":GPx", ":E-1,1"), (":gp0", ":E-1,1"), (":GP7", ":E-1,7"),
    ("noise:GNC", ":N3"),
    (":SCLS0,-5", ":E0,7"), (":SCLS0,500000", ":E0,0"), (":GCLS0", ":CLS0,1000000"),
    (":SCLA0,2000", ":E0,0"), (":GCLA0", ":CLA0,10000"), (":GS0", ":S0,0"),
    (":GPPK0", ":PPK0,0"), (":K20", ":E-1,0"), (":K-1", ":E-1,7"), (":S0", ":E0,0"),
])
def test_mcs_replies(mcs: tuple[McsEmulator, Raw], line: str, reply: str) -> None:
    assert mcs[1].ask(line) == [reply]


def test_mcs_move_and_reference_cycle(mcs: tuple[McsEmulator, Raw]) -> None:
    emu, raw = mcs
    clock = emu.controller.clock
    start = parse_reply(raw.ask(":GP0")[0])[2][0]
    assert raw.ask(f":MPA0,{start + 100000},60000") == [":E0,0"]
    assert raw.ask(":GS0") == [":S0,4"]  # targeting
    clock.sleep(1.0)  # type: ignore[attr-defined]
    assert raw.ask(":GS0") == [":S0,3"]  # holding
    name, ch, (pos,) = parse_reply(raw.ask(":GP0")[0])
    assert (name, ch) == ("P", 0) and abs(pos - start - 100000) < 10000
    assert raw.ask(":FRM0,0,60000,1") == [":E0,0"]
    assert raw.ask(":GS0") == [":S0,7"]
    clock.sleep(20.0)  # type: ignore[attr-defined]
    assert raw.ask(":GPPK0") == [":PPK0,1"]
    emu.controller.inject(Fault("fail_move", at=0.0, channel=1))
    assert raw.ask(":MPA1,0,0") == [":E1,150"]


def test_mcs_pipelined_commands(mcs: tuple[McsEmulator, Raw]) -> None:
    assert mcs[1].ask(":GS0\n:GS1\n:GNC", 3) == [":S0,0", ":S1,0", ":N3"]
    assert mcs[1].ask("GP0\n:\n:GNC") == [":N3"]  # no colon, empty command: ignored


@pytest.mark.parametrize("line, reply", [
    (":DEV:NOCH?", "3"), ("*IDN?", "SmarAct,MCS2-EMU,microdex,0.1"), (":CHAN0:MMOD?", "0"),
    (":CHANNEL0:MMODE?", "0"), (":SYST:ERR:COUN?", "0"), (":SYST:ERR?", '0,"No error"'),
])
def test_mcs2_queries(mcs2: tuple[Mcs2Emulator, Raw], line: str, reply: str) -> None:
    assert mcs2[1].ask(line) == [reply]


@pytest.mark.parametrize("line, code", [
    (":FOO?", -113), (":MOVE0", -109), (":MOVE0 abc", -104), (":MOVE9 0", 34),
    (":CHAN9:POS?", 34), (":CHAN0:VEL -1", -222), (":CHAN0:MMOD 3", -222),
    (":STOP0 1", -108), (":CHAN0:BOGUS 1", -113), (":CHAN0:POS? 1", -108),
])
def test_mcs2_errors_go_to_the_queue(mcs2: tuple[Mcs2Emulator, Raw], line: str,
                                     code: int) -> None:
    raw = mcs2[1]
    raw.sock.sendall(line.encode() + b"\r\n")  # no reply to an erroneous command
    assert raw.ask(":SYST:ERR:COUN?") == ["1"]
    assert raw.ask(":SYST:ERR?")[0].startswith(f"{code},")
    assert raw.ask(":SYST:ERR:COUN?") == ["0"]


def test_mcs2_move_state_bits_and_compound(mcs2: tuple[Mcs2Emulator, Raw]) -> None:
    emu, raw = mcs2
    assert raw.ask(":REF0;:SYST:ERR:COUN?") == ["0"]  # the reply syncs us with the server
    emu.controller.clock.sleep(20.0)  # type: ignore[attr-defined]
    assert int(raw.ask(":CHAN0:STAT?")[0]) & IS_REFERENCED
    raw.sock.sendall(b":CHAN0:VEL 1000000000;:MOVE0 200000000\r\n")
    pos, state = raw.ask(":CHAN0:POS?;:CHAN0:STAT?", 2)
    assert decode_state(int(state)).moving
    emu.controller.clock.sleep(1.0)  # type: ignore[attr-defined]
    pos, state = raw.ask(":CHANNEL0:POSITION?;:CHAN0:STATE?", 2)
    assert abs(int(pos) - 200_000_000) < 10_000_000
    assert not decode_state(int(state)).moving


def test_mcs2_driver_reports_controller_errors() -> None:
    ctrl = SimController(6, clock=ManualClock(), referenced=True)
    with Mcs2Emulator(ctrl) as emu:
        stage = Mcs2Stage(TcpTransport(emu.host, emu.port), clock=ctrl.clock)
        ctrl.inject(Fault("fail_move", at=0.0, channel=2))
        with pytest.raises(MotionFault, match=r"-200 'Execution error'"):
            stage.move_to(2, 1e-4)
        stage.close()


def test_mcs_driver_refuses_too_few_channels() -> None:
    ctrl = SimController(3, clock=ManualClock())
    with McsEmulator(ctrl) as emu, pytest.raises(StationError, match="3 channels"):
        McsStage(TcpTransport(emu.host, emu.port), clock=ctrl.clock, channels=range(6))


def test_silent_controller_times_out_as_lost_connection() -> None:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    try:
        with pytest.raises(ConnectionLost, match="no complete reply line within"):
            McsStage(TcpTransport("127.0.0.1", srv.getsockname()[1], timeout=0.2))
    finally:
        srv.close()


def test_emulator_drops_link_on_injected_disconnect() -> None:
    ctrl = SimController(6, clock=ManualClock(), referenced=True)
    with Mcs2Emulator(ctrl) as emu:
        stage = Mcs2Stage(TcpTransport(emu.host, emu.port), clock=ctrl.clock)
        stage.move_to(0, 2e-3)
        ctrl.inject(Fault("disconnect", at=ctrl.clock.now()))
        with pytest.raises(ConnectionLost, match=r"closed by the controller|failed"):
            stage.position(0)
        with pytest.raises(ConnectionLost):
            stage.stop_all()
        assert not ctrl.state(0).moving  # the MCS2 emulator stops on disconnect
        stage.close()


def test_parse_reply_rejects_garbage() -> None:
    with pytest.raises(StationError, match="malformed"):
        parse_reply("hello")


@pytest.mark.skipif(vendor_available(), reason="smaract.ctl is installed here")
def test_vendor_backend_missing_is_a_clear_error() -> None:
    import microdex.station  # noqa: F401  (importing the layer must not need the SDK)

    assert "smaract.ctl" not in sys.modules
    with pytest.raises(BackendUnavailable, match=r"smaract\.ctl.*not installed"):
        station_from_url("smaract-ctl://network:sn:MCS2-00001234")


class FlakyTransport:
    """Replies 'ok<n>' per line written; readline can be told to raise once."""

    name = "fake"
    timeout = 1.0

    def __init__(self) -> None:
        self.queue: list[bytes] = []
        self.fail_at: int | None = None
        self.reads = 0

    def write(self, data: bytes) -> None:
        self.queue += [b"ok" + line for line in data.split(b"\n") if line]

    def readline(self, deadline: float | None = None) -> bytes:
        self.reads += 1
        if self.fail_at == self.reads:
            raise KeyboardInterrupt
        return self.queue.pop(0)

    def unread(self) -> bytes:
        return b"".join(line + b"\n" for line in self.queue)

    def close(self) -> None:
        pass


def test_interrupted_exchange_does_not_confuse_the_next() -> None:
    from microdex.station.transport import LineLink

    tr = FlakyTransport()
    link = LineLink(tr)
    tr.fail_at = 2
    with pytest.raises(KeyboardInterrupt):
        link.exchange(["a", "b", "c"], 3)
    assert link.owed == 2
    assert link.exchange(["stop"], 1) == ["okstop"]
    assert link.owed == 0


def test_an_exchange_has_one_deadline_however_many_lines_it_reads() -> None:
    """Each reply line 0.3 s after the last, the link's timeout 0.5 s: three lines take
    0.6 s, so the exchange fails (a per-line deadline would wait n_replies × timeout)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)

    def peer() -> None:
        conn, _ = srv.accept()
        with conn:
            conn.recv(100)
            for reply in (b"a\n", b"b\n", b"c\n"):
                conn.sendall(reply)
                time.sleep(0.3)

    th = threading.Thread(target=peer, daemon=True)
    th.start()
    link = LineLink(TcpTransport("127.0.0.1", srv.getsockname()[1], timeout=0.5))
    try:
        with pytest.raises(ConnectionLost, match=r"no complete reply line within 0\.5 s"):
            link.exchange(["Q"], 3)
    finally:
        link.close()
        th.join(timeout=5)
        srv.close()


@pytest.mark.parametrize("kind", ["mcs", "mcs2"])
def test_no_setpoint_goes_out_after_a_stop_until_an_explicit_move(kind: str) -> None:
    ctrl = SimController(6, clock=ManualClock(), referenced=True)
    emulator, driver = (McsEmulator, McsStage) if kind == "mcs" else (Mcs2Emulator, Mcs2Stage)
    with emulator(ctrl) as emu:
        stage = driver(TcpTransport(emu.host, emu.port), clock=ctrl.clock)
        stage.stop_all()  # e.g. an emergency stop while the loop was stalled mid-tick
        with pytest.raises(StationError, match="setpoint refused: the axes were stopped"):
            stage.read_and_move({0: 1e-3}, [0])  # the stalled loop's setpoint
        assert not ctrl.state(0).moving and ctrl.state(0).position == 0.0
        assert stage.read([0])[0].position == 0.0  # reads and settings still pass
        stage.set_velocity(0, stage.limits.velocity / 2)
        stage.move_to(0, 0.5e-3)  # an explicit new move ends the stop
        ctrl.clock.advance(0.1)
        stage.read_and_move({0: 0.6e-3}, [0])
        assert ctrl.state(0).moving
        stage.close()


def test_a_reopened_serial_port_drops_what_the_stuck_link_still_had_to_read() -> None:
    """The urgent stop's second connection on a serial line is the same byte stream: the
    replies still owed to the stuck exchange must not be taken for the stop's."""
    pytest.importorskip("serial")
    import tty

    from microdex.station.transport import SerialTransport

    master, slave = os.openpty()
    tty.setraw(slave)
    first = SerialTransport(os.ttyname(slave), timeout=0.5)

    def owed() -> None:  # the stuck exchange's replies, still crossing the line
        for i in range(5):
            os.write(master, f":P{i},1234\n".encode())
            time.sleep(0.01)

    writer = threading.Thread(target=owed)
    try:
        writer.start()
        second = first.reopen(0.5)
        writer.join()
        try:
            os.write(master, b":E0,0\n")  # the stop's acknowledgement
            assert second.readline() == b":E0,0"
        finally:
            second.close()
    finally:
        writer.join()
        first.close()
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize(("kind", "unit"), [("mcs", 1e-9), ("mcs2", 1e-12)])
def test_a_speed_that_rounds_to_no_limit_is_refused(kind: str, unit: float) -> None:
    """A speed below half the controller's unit (nm/s, pm/s) would be sent as 0, which
    SmarAct reads as "no limit"; below 0.1 µm/s a move outlasts any deadline."""
    ctrl = SimController(6, clock=ManualClock(), referenced=True)
    emulator, driver = (McsEmulator, McsStage) if kind == "mcs" else (Mcs2Emulator, Mcs2Stage)
    with emulator(ctrl) as emu:
        stage = driver(TcpTransport(emu.host, emu.port), clock=ctrl.clock)
        before = ctrl.velocity(0)
        for v in (0.4 * unit, 1e-300, 0.99e-7, float("nan")):
            with pytest.raises(StationError, match=r"velocity .* m/s not in \[1e-07, "):
                stage.set_velocity(0, v)
            with pytest.raises(StationError, match="velocity"):
                stage.read_and_move({}, [0], {0: v})
            assert ctrl.velocity(0) == before  # nothing reached the controller
        stage.set_velocity(0, 1e-7)  # the floor itself is a real, non-zero limit
        assert ctrl.velocity(0) == pytest.approx(1e-7, rel=1e-9)
        stage.close()


def test_a_slow_move_waits_at_most_the_capped_default_deadline() -> None:
    from microdex.station.base import WAIT_MAX
    from microdex.station.simulated_stage import SimStage

    clock = ManualClock()
    stage = SimStage(clock=clock, referenced=True)
    stage.set_velocity(0, stage.min_velocity)  # 18 mm at 0.1 µm/s: 50 h uncapped
    t0 = clock.now()
    with pytest.raises(StationError, match="move not finished after 600 s"):
        stage.move_to(0, 8e-3).wait()
    assert WAIT_MAX <= clock.now() - t0 <= WAIT_MAX + 0.1


def test_a_keepalive_below_a_millisecond_is_not_switched_off() -> None:
    """`:K<ms>` of a 0.4 ms keep-alive rounded to `:K0`, which switches the MCS keep-alive
    off: a lost host then left the axes going. It is armed at the shortest, 1 ms."""
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, referenced=True, seed=1)
    with McsEmulator(ctrl) as server:
        stage = McsStage(TcpTransport(server.host, server.port, timeout=2.0),
                         clock=clock, keepalive_command=True)
        try:
            stage.move_to(0, 2e-3)
            assert stage.set_keepalive(0.4e-3)
            clock.advance(0.05)  # the host falls silent, the axis still far from its target
            assert [why for _, why in ctrl.history(0)] == ["keepalive"]
            assert not ctrl.state(0).moving
        finally:
            stage.close()
