"""Stop signals in the windows between opening something and the handling that closes it:
the run log opened before the run's fault handling is in place, a controller's socket
connected before the stage that closes it exists.

Each signal is raised by a hook at exactly that point (`os.kill` of this process from the
function that opens the log or the link), in `microdex run` invoked in-process on an
emulated controller whose own record tells what the axes did: deterministic, no timing.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from station_contract import smooth_plan
from typer.testing import CliRunner, Result

from microdex.cli import app
from microdex.io.runlog import RunLog, read_log
from microdex.station import SimController
from microdex.station.emulators import Mcs2Emulator, McsEmulator

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EMULATORS = {"mcs": McsEmulator, "mcs2": Mcs2Emulator}
PERIOD = "0.2"  # the link check passes on a loaded host; nothing moves before the signal


@pytest.fixture(autouse=True)
def handlers_restored() -> Iterator[None]:
    """A command stopped by a signal ignores signals until its process exits; in-process,
    the test's handlers come back after it."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


class SignalledRunLog(RunLog):
    """A real run log; SIGTERM reaches this process as soon as its file is open."""

    def __init__(self, path: Path | str | None) -> None:
        super().__init__(path)
        if path is not None:
            os.kill(os.getpid(), signal.SIGTERM)


@contextmanager
def emulated(kind: str) -> Iterator[tuple[SimController, str]]:
    ctrl = SimController(6, referenced=True, seed=5)
    with EMULATORS[kind](ctrl) as emu:
        yield ctrl, f"{kind}://127.0.0.1:{emu.port}"


def invoke(args: list[str]) -> Result:
    return CliRunner().invoke(app, args)


def check_one_line(r: Result) -> None:
    """Exit 143, one line on stderr naming the signal, no traceback."""
    assert r.exit_code == 143, (r.exit_code, r.stderr, r.exception)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "SIGTERM" in lines[0], lines
    assert "Traceback" not in r.output


def check_stopped(ctrl: SimController) -> None:
    """Every channel told to stop, none moving."""
    assert not any(ctrl.state(ch).moving for ch in range(6))
    assert all(any(why == "stop" for _, why in ctrl.history(ch)) for ch in range(6)), \
        [ctrl.history(ch) for ch in range(6)]


def check_complete(log: Path) -> list[dict[str, Any]]:
    """Header first; a fault naming the signal, the stop of every axis, the final record."""
    records = read_log(log)
    assert records and records[0]["type"] == "header", records
    kinds = [r.get("kind") for r in records if r["type"] == "event"]
    assert "fault" in kinds, records
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault", records
    assert "SIGTERM" in records[-1]["error"]
    return records


@pytest.fixture(scope="module")
def trajectory_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t, base = smooth_plan(1.0, 101, amplitude=50e-6)
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    path.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    return path


@pytest.mark.parametrize(("kind", "extra"), [("mcs", []), ("mcs2", []),
                                             ("mcs2", ["--stream"])])
def test_a_signal_as_the_run_log_opens_stops_the_axes_and_completes_it(
        kind: str, extra: list[str], trajectory_file: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The log used to be opened before the run's fault handling was installed: a signal
    there left an empty log (no header, fault or final record)."""
    monkeypatch.setattr("microdex.station.executor.RunLog", SignalledRunLog)
    log = tmp_path / "run.jsonl"
    with emulated(kind) as (ctrl, url):
        r = invoke(["run", str(trajectory_file), "--station", url, "--log", str(log),
                    "--period", PERIOD, *extra])
        check_stopped(ctrl)
    check_one_line(r)
    records = check_complete(log)
    assert records[-1]["signals"] == ["SIGTERM"] and records[-1]["stop"] is not None
    assert any(rec.get("kind") == "stop_all" for rec in records)


@pytest.fixture(scope="module")
def full_plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("full") / "p.json"
    r = invoke(["plan", str(EXAMPLES / "paper_220um.toml"), "-o", str(path)])
    assert r.exit_code == 0, r.output
    return path


def test_a_signal_as_the_closed_loop_log_opens_completes_it(
        full_plan_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("microdex.station.closed_loop.RunLog", SignalledRunLog)
    log = tmp_path / "run.jsonl"
    with emulated("mcs2") as (ctrl, url):
        r = invoke(["run", str(full_plan_file), "--closed-loop", "--station", url,
                    "--camera", "twin", "--log", str(log)])
        check_stopped(ctrl)
    check_one_line(r)
    records = read_log(log)
    assert records[0]["type"] == "header", records
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault", records
    assert "SIGTERM" in records[-1]["error"]


class Listener:
    """A TCP server that accepts one connection and reports whether the peer closed it
    (end of file) before anything was sent."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.received: bytes | None = None
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        self.server.settimeout(60.0)
        conn, _ = self.server.accept()
        with conn:
            conn.settimeout(10.0)
            try:
                self.received = conn.recv(100)  # b"": closed by the peer
            except TimeoutError:
                self.received = None

    def result(self) -> bytes | None:
        self._thread.join(timeout=30.0)
        self.server.close()
        return self.received


def signal_after_connecting(monkeypatch: pytest.MonkeyPatch) -> None:
    """A SIGTERM as soon as a controller's link is connected, before its handshake."""
    from microdex.station import station as station_module

    link = station_module._link

    def signalled_link(*args: Any, **kwargs: Any) -> Any:
        transport = link(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return transport

    monkeypatch.setattr(station_module, "_link", signalled_link)


@pytest.mark.parametrize("kind", ["mcs", "mcs2"])
def test_a_signal_between_connect_and_handshake_closes_the_socket(
        kind: str, trajectory_file: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Nothing has moved; the command still ends in one line, the socket closed at once
    (it used to stay open with the interruption's traceback) and a log that says the run
    never started."""
    signal_after_connecting(monkeypatch)
    listener = Listener()
    log = tmp_path / "run.jsonl"
    r = invoke(["run", str(trajectory_file), "--station", f"{kind}://127.0.0.1:{listener.port}",
                "--log", str(log)])
    assert listener.result() == b"", "the socket was left open (or a command was sent)"
    check_one_line(r)
    records = read_log(log)
    assert records[-1]["type"] == "final" and "SIGTERM" in records[-1]["error"]


def check_unstarted(log: Path, phase: str) -> None:
    """The log of a run that never started: header, the fault in `phase`, final record."""
    records = read_log(log)
    assert [r["type"] for r in records] == ["header", "config", "versions", "event", "final"]
    assert records[3]["kind"] == "fault" and records[3]["phase"] == phase, records
    assert records[-1]["status"] == "fault" and "SIGTERM" in records[-1]["error"]


def test_a_signal_after_the_dry_checks_before_the_run_log_writes_an_unstarted_log(
        trajectory_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The command counted the run as started (its log the executor's) from before the
    progress display began: a signal there left no log at all."""
    from microdex.cli.progress import RunProgress

    def signalled_enter(self: RunProgress) -> RunProgress:
        os.kill(os.getpid(), signal.SIGTERM)
        return self

    monkeypatch.setattr(RunProgress, "__enter__", signalled_enter)
    log = tmp_path / "run.jsonl"
    with emulated("mcs") as (ctrl, url):
        r = invoke(["run", str(trajectory_file), "--station", url, "--log", str(log),
                    "--period", PERIOD])
        check_stopped(ctrl)
    check_one_line(r)
    check_unstarted(log, "before the run")


def test_a_signal_while_connecting_a_closed_loop_writes_an_unstarted_log(
        full_plan_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    signal_after_connecting(monkeypatch)
    listener = Listener()
    log = tmp_path / "run.jsonl"
    r = invoke(["run", str(full_plan_file), "--closed-loop", "--station",
                f"mcs2://127.0.0.1:{listener.port}", "--camera", "twin", "--log", str(log)])
    assert listener.result() == b""
    check_one_line(r)
    check_unstarted(log, "connect")


def test_a_signal_while_a_closed_loop_is_set_up_stops_and_writes_an_unstarted_log(
        full_plan_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Between the connection and the run's own log (the plant, the digital twin being
    built): the stages stopped, one line, a log that says the run never started."""
    from microdex.station.station_plant import StationPlant

    class SignalledPlant(StationPlant):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr("microdex.station.closed_loop.StationPlant", SignalledPlant)
    log = tmp_path / "run.jsonl"
    with emulated("mcs2") as (ctrl, url):
        r = invoke(["run", str(full_plan_file), "--closed-loop", "--station", url,
                    "--camera", "twin", "--log", str(log)])
        check_stopped(ctrl)
    check_one_line(r)
    check_unstarted(log, "before the run")


# -- the window itself, in-process ---------------------------------------------------------
def test_deferred_holds_a_signal_until_its_release_raises_it() -> None:
    from microdex.station.signals import StopSignal, StopSignals, deferred

    done: list[str] = []
    with StopSignals() as guard, deferred() as release:
        signal.raise_signal(signal.SIGHUP)
        signal.raise_signal(signal.SIGINT)  # recorded, ignored: one is held
        done.append("opened")
        with pytest.raises(StopSignal, match="SIGHUP"):
            release()
        release()  # once only
    assert done == ["opened"] and guard.names() == ["SIGHUP", "SIGINT"]


def test_deferred_without_a_guard_delivers_the_signal_at_the_release() -> None:
    from microdex.station.signals import deferred

    done: list[str] = []
    with deferred() as release:
        signal.raise_signal(signal.SIGINT)
        done.append("opened")
        assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
        with pytest.raises(KeyboardInterrupt) as info:
            release()
    assert done == ["opened"] and type(info.value) is KeyboardInterrupt
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_deferred_window_left_by_an_exception_does_not_raise_the_signal() -> None:
    from microdex.station.signals import StopSignals, deferred

    with StopSignals() as guard, pytest.raises(OSError, match="disk"), deferred():
        signal.raise_signal(signal.SIGTERM)
        raise OSError("disk full")  # the opening failed: that is what to report
    assert guard.exit_code == 143


class WatchedMcs(McsEmulator):
    """The MCS emulator; `ended` is set when a host connection ends (the host closed it)."""

    def __init__(self, controller: SimController) -> None:
        super().__init__(controller)
        self.ended = threading.Event()

    def _serve(self, conn: socket.socket) -> None:
        super()._serve(conn)
        self.ended.set()


def test_a_signal_after_the_handshake_as_the_station_is_assembled_closes_the_link(
        trajectory_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from microdex.station import station as station_module

    class SignalledStation(station_module.Station):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(station_module, "Station", SignalledStation)
    log = tmp_path / "run.jsonl"
    with WatchedMcs(SimController(6, referenced=True, seed=5)) as emu:
        r = invoke(["run", str(trajectory_file), "--station", f"mcs://127.0.0.1:{emu.port}",
                    "--log", str(log)])
        assert emu.ended.wait(10.0), "the link was left open"
    check_one_line(r)
    check_unstarted(log, "connect")


@pytest.mark.parametrize("window", ["deferred", "shielded"])
def test_a_signal_as_an_own_window_ends_still_gives_the_handlers_back(
        window: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a guard in force the window installs its own and ends it at the release; a
    signal arriving as it ends (here: as its handlers are being restored) is delivered to
    the previous handlers after them. It used to be raised by the window's own handler
    before the restore, which then never ran: the process kept a dead guard that ignored
    every later signal."""
    from microdex.station import signals as sig

    exit_guard = sig.StopSignals.__exit__

    def signalled_exit(self: sig.StopSignals, *args: Any) -> None:
        if not self.received:
            signal.raise_signal(signal.SIGINT)
        exit_guard(self, *args)

    monkeypatch.setattr(sig.StopSignals, "__exit__", signalled_exit)
    with pytest.raises(KeyboardInterrupt) as info:
        if window == "deferred":
            with sig.deferred() as release:
                release()
        else:
            with sig.shielded():
                pass
    assert type(info.value) is KeyboardInterrupt  # the previous handler's, not the guard's
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert sig.active() is None
