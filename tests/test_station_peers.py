"""Misbehaving controllers: a proxy in front of an emulator turns its replies into a drip,
a flood, silence, garbage, a closed link or a reply cut mid-line, at connect or mid-run.

Every case must end within 5 s of the fault with one line, stop every axis (the stop is
checked on the emulator behind the proxy, which keeps forwarding the host's commands),
and, mid-run, complete the log with the fault and final records.
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from station_contract import smooth_plan

from microdex.station import (
    ConnectionLost,
    ExecutionFault,
    Executor,
    RealClock,
    SimController,
    StationError,
    read_log,
    station_from_url,
)
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator

MODES = ["drip", "flood", "silence", "garbage", "close", "partial"]
KINDS = ["mcs", "mcs2"]
BUDGET = 5.0  # s from the fault to the end of the run
PERIOD = 0.02  # the proxy's extra hops must not make the link check refuse the period


@dataclass
class Proxy:
    """A TCP proxy to `upstream` whose replies misbehave after `misbehave` is called.

    The host's commands are always forwarded (so a stop sent on a misbehaving link still
    reaches the controller), except on a link the proxy closed. In "close" mode only the
    links open at the fault are closed (a controller that reset); every other mode also
    applies to later connections; "lag" forwards every batch of replies `lag` s late.
    `fault_time` (monotonic) is when the replies went bad, `connected_at` when each host
    connection arrived.
    """

    upstream: int
    mode: str = "pass"
    fault_time: float | None = None
    substitutions: dict[bytes, bytes] = field(default_factory=dict)
    connected_at: list[float] = field(default_factory=list)
    lag: float = 0.05

    def __post_init__(self) -> None:
        self._sock = socket.socket()
        self._sock.bind(("127.0.0.1", 0))
        self._sock.listen(8)
        self._sock.settimeout(0.05)
        self.port = self._sock.getsockname()[1]
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._allowance: int | None = None  # reply lines still forwarded before the fault
        self._close_next = False
        self._links: list[tuple[socket.socket, socket.socket]] = []
        self._threads = [threading.Thread(target=self._accept, daemon=True)]
        self._threads[0].start()

    def misbehave(self, mode: str, after_lines: int = 0) -> None:
        """Turn the replies to `mode` now, or after `after_lines` more reply lines."""
        with self._lock:
            self.mode = mode
            self._allowance = None if mode == "lag" else after_lines  # lag: still forwards
            if after_lines == 0:
                self._fault_now()

    def _fault_now(self) -> None:
        self.fault_time = time.monotonic()
        if self.mode == "close":
            self._close_next = not self._links  # at connect: the first link is cut
            for link in self._links:
                for s in link:
                    with contextlib.suppress(OSError):
                        s.shutdown(socket.SHUT_RDWR)
            self._links.clear()

    def _forward(self) -> bool:
        """True if one more reply line may pass (counting it)."""
        with self._lock:
            if self._allowance is None:
                return True
            if self._allowance > 0:
                self._allowance -= 1
                if self._allowance == 0:
                    self._fault_now()
                return True
            return False

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            links = list(self._links)
        for link in links:
            for s in link:
                with contextlib.suppress(OSError):
                    s.close()
        self._sock.close()
        for t in self._threads:
            t.join(timeout=5.0)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.connected_at.append(time.monotonic())
            if self._close_next:
                self._close_next = False
                client.close()
                continue
            server = socket.create_connection(("127.0.0.1", self.upstream))
            for s in (client, server):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                healthy = self.mode == "close" and self._allowance == 0  # after the reset
                self._links.append((client, server))
            for target in (self._up, self._down):
                t = threading.Thread(target=target, args=(client, server, healthy),
                                     daemon=True)
                t.start()
                self._threads.append(t)

    def _up(self, client: socket.socket, server: socket.socket, _: bool) -> None:
        with contextlib.suppress(OSError):
            while data := client.recv(65536):
                server.sendall(data)

    def _recv(self, server: socket.socket) -> bytes | None:
        """Bytes from the controller; b"" when there are none yet, None at its end."""
        try:
            return server.recv(65536) or None
        except TimeoutError:
            return b""

    def _down(self, client: socket.socket, server: socket.socket, healthy: bool) -> None:
        """Forward reply lines while allowed, then misbehave."""
        buf = b""
        with contextlib.suppress(OSError):
            server.settimeout(0.02)
            while not self._stop.is_set():
                if b"\n" in buf:
                    line, rest = buf.split(b"\n", 1)
                    if not (healthy or self._forward()):
                        break
                    line = line.rstrip(b"\r")
                    client.sendall(self.substitutions.get(line, line) + b"\r\n")
                    buf = rest
                    continue
                data = self._recv(server)
                if data is None:
                    return
                if data and self.mode == "lag":
                    self._stop.wait(self.lag)
                buf += data
            if not self._stop.is_set():
                self._misbehave(client, server, buf)

    def _misbehave(self, client: socket.socket, server: socket.socket, buf: bytes) -> None:
        mode = self.mode
        if mode == "drip":
            while not self._stop.wait(0.5):
                client.sendall(b"7")
        elif mode == "flood":
            chunk = b"#" * 65536
            while not self._stop.is_set():
                client.sendall(chunk)
        elif mode == "garbage":
            while not self._stop.is_set():
                lines = buf.count(b"\n")
                buf = buf.rsplit(b"\n", 1)[-1]
                client.sendall(b"?!garbage\xff\r\n" * lines)
                data = self._recv(server)
                if data is None:
                    return
                buf += data
        elif mode == "partial":  # half of the next reply line, then silence
            while b"\n" not in buf and not self._stop.is_set():
                data = self._recv(server)
                if data is None:
                    return
                buf += data
            line = buf.split(b"\n", 1)[0]
            client.sendall(line[:max(1, len(line) // 2)])
        self._stop.wait()  # silence, and the end of every mode


@dataclass
class Peer:
    """An emulator on real-clock physics behind a proxy."""

    kind: str
    controller: SimController
    server: LineServer
    proxy: Proxy

    @property
    def url(self) -> str:
        return f"{self.kind}://127.0.0.1:{self.proxy.port}"

    def stops_after(self, t: float) -> list[int]:
        """Channels the controller was told to stop at or after controller time `t`."""
        return [ch for ch in range(6)
                if any(why == "stop" and when >= t for when, why in
                       self.controller.history(ch))]


@contextlib.contextmanager
def peer(kind: str) -> Iterator[Peer]:
    ctrl = SimController(6, clock=RealClock(), referenced=True, seed=4)
    server: LineServer = (McsEmulator if kind == "mcs" else Mcs2Emulator)(ctrl).start()
    proxy = Proxy(server.port)
    try:
        yield Peer(kind, ctrl, server, proxy)
    finally:
        proxy.close()
        server.stop()


def check_complete_log(path: Path) -> list[dict]:
    records = read_log(path)
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    kinds = [r.get("kind") for r in records if r["type"] == "event"]
    assert "fault" in kinds and "stop_all" in kinds
    return records


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", KINDS)
def test_misbehaving_controller_at_connect(kind: str, mode: str) -> None:
    with peer(kind) as p:
        # "partial": the first reply of the handshake passes, the next is cut mid-line
        p.proxy.misbehave(mode, after_lines=1 if mode == "partial" else 0)
        c0 = p.controller.clock.now()
        t0 = time.monotonic()
        with pytest.raises(StationError) as info:
            station_from_url(p.url).close()
        assert p.proxy.fault_time is not None
        elapsed = time.monotonic() - max(t0, p.proxy.fault_time)
        assert "\n" not in str(info.value)
        assert elapsed < BUDGET, f"{elapsed:.2f} s"
        assert p.stops_after(c0) == list(range(6)), "the handshake failure sent no stop"


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", KINDS)
def test_misbehaving_controller_mid_run(kind: str, mode: str, tmp_path: Path) -> None:
    with peer(kind) as p:
        st = station_from_url(p.url)
        fault: list[float] = []

        def on_tick(k: int, now: float) -> None:
            if k >= 15 and not fault:  # a busy host can make the schedule skip ticks
                fault.append(p.controller.clock.now())
                p.proxy.misbehave(mode)

        log = tmp_path / "run.jsonl"
        ex = Executor(st, period=PERIOD, log_path=log, on_tick=on_tick)
        try:
            with pytest.raises(ExecutionFault) as info:
                ex.run(*smooth_plan(2.0, 201, amplitude=200e-6))
            assert p.proxy.fault_time is not None
            elapsed = time.monotonic() - p.proxy.fault_time
        finally:
            st.close()
        assert elapsed < BUDGET, f"{elapsed:.2f} s"
        assert "\n" not in str(info.value)
        assert p.stops_after(fault[0]) == list(range(6))
        assert all(p.controller.physical_velocity(ch) == 0.0 for ch in range(6))
        stop = info.value.result.stop
        assert stop is not None
        if mode == "close":  # the controller came back: the stop was acknowledged
            assert stop.failures == ()
        else:  # the stop was written, but no connection could confirm it
            words = "malformed reply" if mode == "garbage" else "stop written on the failed link"
            assert len(stop.failures) == 1 and words in stop.failures[0], stop.failures
        records = check_complete_log(log)
        assert records[-1]["ticks"] >= 15


@pytest.mark.parametrize(("kind", "reply", "words"), [
    ("mcs", b":N6", r"malformed reply ':Nsix'"),
    ("mcs2", b"6", r"malformed reply 'six' for the channel count \(:DEV:NOCH\?\), not an integer"),
])
def test_a_channel_count_in_words_is_one_line(kind: str, reply: bytes, words: str) -> None:
    with peer(kind) as p:
        p.proxy.substitutions = {reply: reply[:-1] + b"six"}
        c0 = p.controller.clock.now()
        with pytest.raises(StationError, match=words) as info:
            station_from_url(p.url)
        assert "\n" not in str(info.value)
        assert p.stops_after(c0) == list(range(6))


def test_a_position_beyond_any_float_is_one_line() -> None:
    """An MCS position of 400 digits (nm) does not fit a float: a malformed reply that
    fails the link, not an OverflowError; `microdex station status` says so in one line."""
    with peer("mcs") as p:
        st = station_from_url(p.url)
        try:
            p.proxy.substitutions = {b":P0,0": b":P0," + b"9" * 400}
            with pytest.raises(StationError, match=r"malformed reply ':P0,9999") as info:
                st.stages[0].read([0])
            assert "\n" not in str(info.value)
            with pytest.raises(ConnectionLost, match="malformed reply"):  # out of step
                st.stages[0].read([1])
        finally:
            st.close()
        cli = subprocess.run([sys.executable, "-c", "from microdex.cli import app; app()",
                              "station", "status", p.url], capture_output=True, text=True,
                             timeout=60)
    assert cli.returncode == 1, cli.stderr
    assert cli.stderr.count("\n") == 1 and "malformed reply ':P0,9999" in cli.stderr


def test_an_acknowledge_in_place_of_a_position_is_out_of_step() -> None:
    """`:E0,0` (an acknowledge: a reply out of step) answering `:GP0` was reported as
    "error 0 (code 0)", an error that is none, and the link was kept."""
    with peer("mcs") as p:
        st = station_from_url(p.url)
        try:
            p.proxy.substitutions = {b":P0,0": b":E0,0"}
            with pytest.raises(StationError, match=r"expected :P, got ':E0,0'") as info:
                st.stages[0].read([0])
            assert "code 0" not in str(info.value)
            with pytest.raises(ConnectionLost, match="expected :P"):  # the link is failed
                st.stages[0].read([1])
        finally:
            st.close()


def test_a_reply_for_another_channel_is_out_of_step() -> None:
    """`:GP1` answered by channel 0's `:P0,...`: the host took it for channel 1's position,
    so a channel could run away while the host read another one."""
    with peer("mcs") as p:
        st = station_from_url(p.url)
        try:
            assert st.stages[0].read([1])[1].position == 0.0  # its reply is `:P1,0`
            p.proxy.substitutions = {b":P1,0": b":P0,0"}
            with pytest.raises(StationError, match=r"reply ':P0,0' of channel 0 to a query "
                                                   r"of channel 1") as info:
                st.stages[0].read([1])
            assert "\n" not in str(info.value)
            with pytest.raises(ConnectionLost, match="of channel 0 to a query of channel 1"):
                st.stages[0].read([2])  # the link is failed
        finally:
            st.close()


def test_a_stop_confirmed_on_a_second_connection_reads_its_errors_there() -> None:
    """The MCS2 link is reset with an error in the controller's queue; the stop, confirmed on
    a second connection, counted that error and read it on the first, dead link: a stop
    that went through was reported failed ("connection closed"), and not tried again."""
    with peer("mcs2") as p:
        assert isinstance(p.server, Mcs2Emulator)
        st = station_from_url(p.url)
        try:
            c0 = p.controller.clock.now()
            p.server.errors.append(-100)  # e.g. a command cut short on the link that died
            p.proxy.misbehave("close")
            assert st.stop_all() == []
            assert p.stops_after(c0) == list(range(6))
            assert p.server.errors == []  # read, on the connection that counted it
        finally:
            st.close()


def test_a_stop_reads_the_errors_it_counted_in_one_exchange() -> None:
    """30 errors queued on an MCS2 whose replies come 0.2 s late: the stop read them one
    exchange each (6 s; 64 of them at 0.9 s, within the link's timeout, kept a stop path
    busy a minute); it reads them all in one."""
    with peer("mcs2") as p:
        assert isinstance(p.server, Mcs2Emulator)
        st = station_from_url(p.url)
        try:
            p.proxy.lag = 0.2
            p.proxy.misbehave("lag")
            p.server.errors.extend([-100] * 30)
            t0 = time.monotonic()
            with pytest.raises(StationError, match=r"controller error -100 'Command error' "
                                                   r"\(after :STOP0"):
                st.stages[0].stop_all()
            elapsed = time.monotonic() - t0
            assert p.server.errors == []
        finally:
            st.close()
    assert elapsed < 3.0, f"{elapsed:.2f} s"


def test_an_acknowledge_of_another_channel_is_out_of_step() -> None:
    """`:SCLS1,...` acknowledged by channel 0's `:E0,0`: the host took it for channel 1's,
    so a command could go unanswered unseen (the replies then out of step)."""
    with peer("mcs") as p:
        st = station_from_url(p.url)
        try:
            stage = st.stages[0]
            stage.set_velocity(1, 1e-4)  # its acknowledge is `:E1,0`
            p.proxy.substitutions = {b":E1,0": b":E0,0"}
            with pytest.raises(StationError, match=r"acknowledge ':E0,0' of channel 0 to set "
                                                   r"speed :SCLS1,100000 \(channel 1\)") as info:
                stage.set_velocity(1, 1e-4)
            assert "\n" not in str(info.value)
            with pytest.raises(ConnectionLost, match="of channel 0 to set speed"):
                stage.read([2])  # the link is failed
        finally:
            st.close()


RUN = [sys.executable, "-c", "from microdex.cli import app; app()", "run"]


def wait_for_event(log: Path, kind: str, proc: subprocess.Popen[str], limit: float = 60.0
                   ) -> None:
    """Until the run log of `proc` holds an event of `kind` (the log is flushed per
    record); fails if the process ends first."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and f'"kind": "{kind}"' in log.read_text(encoding="utf-8"):
            return
        time.sleep(0.01)
    raise AssertionError(f"no {kind} event in {log} (exit {proc.poll()})")


@pytest.mark.parametrize(("kind", "mode", "phase"), [
    ("mcs", "drip", "mid-run"), ("mcs2", "drip", "mid-run"), ("mcs", "flood", "mid-run"),
    ("mcs2", "garbage", "mid-run"), ("mcs", "silence", "connect"),
    ("mcs2", "partial", "connect")])
def test_microdex_run_against_a_misbehaving_controller(kind: str, mode: str, phase: str,
                                                       tmp_path: Path) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=200e-6)
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    log = tmp_path / "run.jsonl"
    with peer(kind) as p:
        c0 = p.controller.clock.now()
        if phase == "connect":
            p.proxy.misbehave(mode, after_lines=1 if mode == "partial" else 0)
        proc = subprocess.Popen([*RUN, str(plan), "--station", p.url, "--log", str(log),
                                 "--period", str(PERIOD)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            if phase == "mid-run":
                wait_for_event(log, "start", proc)
                c0 = p.controller.clock.now()
                p.proxy.misbehave(mode)
            _, err = proc.communicate(timeout=60)
            ended = time.monotonic()
        finally:
            if proc.poll() is None:
                proc.kill()
        assert p.proxy.fault_time is not None and p.proxy.connected_at
        fault = max(p.proxy.fault_time, p.proxy.connected_at[0])  # at connect: the connect
        assert ended - fault < BUDGET, f"{ended - fault:.2f} s"
        assert proc.returncode == 1, err
        assert err.count("\n") == 1 and err.startswith("error: "), err
        assert p.stops_after(c0) == list(range(6))
    if phase == "mid-run":
        check_complete_log(log)
    else:  # nothing ran: the log says why
        records = read_log(log)
        assert [r["type"] for r in records] == ["header", "config", "versions", "event", "final"]
        assert records[3]["kind"] == "fault" and records[3]["phase"] == "connect"
        assert records[-1]["status"] == "fault"
        assert f"error: {records[-1]['error']}\n" == err


def test_a_link_that_turns_slow_mid_run_is_stopped(tmp_path: Path) -> None:
    """Replies 50 ms late: each tick takes ~150 ms, over the 80 ms the run allows."""
    with peer("mcs2") as p:
        st = station_from_url(p.url)
        fault: list[float] = []

        def on_tick(k: int, now: float) -> None:
            if k >= 5 and not fault:
                fault.append(p.controller.clock.now())
                p.proxy.misbehave("lag")

        ex = Executor(st, period=PERIOD, following_error=1e-3, log_path=tmp_path / "r.jsonl",
                      on_tick=on_tick)
        try:
            with pytest.raises(ExecutionFault, match=r"link too slow: a control tick on "
                                                     r"mcs2://.* took \d+\.\d ms") as info:
                ex.run(*smooth_plan(6.0, 601, amplitude=200e-6))
        finally:
            st.close()
        assert "\n" not in str(info.value)
        assert p.stops_after(fault[0]) == list(range(6))
        check_complete_log(tmp_path / "r.jsonl")


def test_a_slow_link_is_refused_before_motion() -> None:
    with peer("mcs") as p:
        p.proxy.misbehave("lag")
        st = station_from_url(p.url)
        try:
            with pytest.raises(StationError, match=r"period 20\.0 ms is shorter than a control "
                                                   r"tick .*best of 30 probes"):
                Executor(st, period=PERIOD).prepare(*smooth_plan(0.5, 51))
            assert Executor(st, period=0.5).prepare(*smooth_plan(0.5, 51)).t.size == 51
        finally:
            st.close()


# -- the transports alone -------------------------------------------------------------

def test_line_buffer_splits_lines_across_chunks() -> None:
    from microdex.station.transport import LineBuffer

    buf = LineBuffer("t", limit=16)
    buf.feed(b":P0,1")
    assert buf.pop() is None
    buf.feed(b"2\r\n:S0,3\n:E")
    assert (buf.pop(), buf.pop(), buf.pop()) == (b":P0,12", b":S0,3", None)
    buf.feed(b"-1,0\n")
    assert buf.pop() == b":E-1,0"
    buf.feed(b"x" * 17)
    with pytest.raises(ConnectionLost, match="longer than 16 bytes"):
        buf.pop()


@contextlib.contextmanager
def raw_peer(behaviour: str) -> Iterator[int]:
    """A TCP server that drips one byte every 0.3 s or floods, without a line end."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    done = threading.Event()

    def serve() -> None:
        conn, _ = srv.accept()
        with contextlib.suppress(OSError), conn:
            while not done.is_set():
                if behaviour == "drip":
                    conn.sendall(b"7")
                    done.wait(0.3)
                else:
                    conn.sendall(b"#" * 65536)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield srv.getsockname()[1]
    finally:
        done.set()
        srv.close()
        th.join(timeout=5.0)


@pytest.mark.parametrize(("behaviour", "words"), [
    ("drip", "no complete reply line within 1.0 s"), ("flood", "longer than 4096 bytes")])
def test_tcp_line_deadline_and_length(behaviour: str, words: str) -> None:
    from microdex.station.transport import TcpTransport

    with raw_peer(behaviour) as port:
        tr = TcpTransport("127.0.0.1", port, timeout=1.0)
        t0 = time.monotonic()
        with pytest.raises(ConnectionLost, match=words):
            tr.readline()
        elapsed = time.monotonic() - t0
        tr.close()
    assert elapsed < 2.5  # one deadline, not one per received byte


@pytest.mark.parametrize(("behaviour", "words"), [
    ("drip", "no complete reply line within 1.0 s"), ("flood", "longer than 4096 bytes")])
def test_serial_line_deadline_and_length(behaviour: str, words: str) -> None:
    pytest.importorskip("serial")
    import os
    import tty

    from microdex.station.transport import SerialTransport

    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)  # a full terminal buffer must not block the flood
    done = threading.Event()

    def babble() -> None:
        with contextlib.suppress(OSError):
            while not done.is_set():
                with contextlib.suppress(BlockingIOError):
                    os.write(master, b"7" if behaviour == "drip" else b"#" * 1024)
                done.wait(0.3 if behaviour == "drip" else 0.001)

    th = threading.Thread(target=babble, daemon=True)
    th.start()
    try:
        tr = SerialTransport(os.ttyname(slave), timeout=1.0)
        t0 = time.monotonic()
        with pytest.raises(ConnectionLost, match=words):
            tr.readline()
        elapsed = time.monotonic() - t0
        tr.close()
    finally:
        done.set()
        th.join(timeout=5.0)
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)
    assert elapsed < 2.5
