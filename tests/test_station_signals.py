"""SIGTERM, SIGHUP and repeated SIGINT during `microdex run` on the MCS and MCS2 emulators:
every axis stopped, the run log complete, exit 128 + the signal, overrun below one period.

`microdex run` runs in its own process, as in the lab; the emulator runs here, so its
controller tells what the axes did. Each signal is sent once the run log shows streaming
under way (an event, not a guess of how long start-up takes on a busy machine).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from station_contract import smooth_plan

from microdex.station import (
    ExecutionFault,
    Executor,
    ManualClock,
    SimController,
    Station,
    read_log,
)
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator
from microdex.station.signals import StopSignal, StopSignals, exit_code, shielded
from microdex.station.simulated_stage import SimStage
from microdex.station.transport import LineLink, TcpTransport

CLI = [sys.executable, "-c", "from microdex.cli import app; app()"]
# control period (s): at load 13 on 2 cores (CPU-bound processes beside the tests) a stop
# took up to 124 ms to arrive, and the link check measured 106 ms for a control tick
PERIOD = 0.2
STREAMING = 8  # commands in the log before the signal: mid-stream, near full speed
EMULATORS = {"mcs": McsEmulator, "mcs2": Mcs2Emulator}
INT, TERM, HUP = signal.SIGINT, signal.SIGTERM, signal.SIGHUP


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # peak 118 um/s (24 um a period); at 1.6 s, 95 % of it, and 2.4 s of slack for a
    # test process that a loaded host keeps waiting before it sends the signal
    t, base = smooth_plan(4.0, 401, amplitude=300e-6)
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    path.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    return path


@contextmanager
def emulated(kind: str) -> Iterator[tuple[SimController, LineServer]]:
    ctrl = SimController(6, referenced=True, seed=7)  # real clock: time.perf_counter
    with EMULATORS[kind](ctrl) as emu:
        yield ctrl, emu


def wait_for_commands(log: Path, proc: subprocess.Popen[str], n: int) -> None:
    """Return once the run log holds `n` command records (streaming under way)."""
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        if log.exists() and log.read_text(encoding="utf-8").count('"type": "command"') >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before streaming: {proc.communicate()}")
        time.sleep(0.002)
    raise AssertionError("the run never started streaming")


def run_and_signal(plan: Path, url: str, log: Path, signals: list[tuple[int, float]]
                   ) -> tuple[int, str, float]:
    """Run the plan, send `signals` ((signum, gap before it in s), ...) once streaming is
    under way; (exit code, stderr, perf_counter time of the first signal)."""
    proc = subprocess.Popen([*CLI, "run", str(plan), "--station", url, "--log", str(log),
                             "--period", str(PERIOD)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_commands(log, proc, STREAMING)
        t_first = time.perf_counter()
        for signum, gap in signals:
            t_next = time.perf_counter() + gap
            while time.perf_counter() < t_next:
                pass  # spin: sleep() could not place a 1 ms gap
            os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err, t_first


def check_stopped(ctrl: SimController, records: list[dict], t_signal: float) -> None:
    """Every axis stopped by a stop command after the signal; no overrun past the last
    commanded plan position above one period of the plan's motion."""
    assert not any(ctrl.state(ch).moving for ch in range(6))
    stops = [min((t for t, why in ctrl.history(ch) if why == "stop" and t >= t_signal),
                 default=None) for ch in range(6)]
    assert all(t is not None for t in stops), [ctrl.history(ch) for ch in range(6)]
    commands = np.array([r["plan"] for r in records if r["type"] == "command"])
    step = np.abs(np.diff(commands, axis=0)).max(axis=0)  # one period of motion, per axis
    direction = np.sign(commands[-1] - commands[-2])
    stopped = np.array([ctrl.position(ch) for ch in range(6)])
    overrun = direction * (stopped - commands[-1])
    latency = max(stops) - t_signal  # type: ignore[type-var, operator]
    print(f"signal to last axis stopped {latency * 1e3:.2f} ms; overrun past the last "
          f"command {overrun.max() * 1e6:+.2f} um (one period of motion "
          f"{step.max() * 1e6:.2f} um)")
    assert np.all(overrun < step), (overrun, step)


def check_log(records: list[dict], signame: str) -> None:
    """Fault event, stop_all, then the final record naming the signal; nothing after."""
    kinds = [r.get("kind") for r in records if r["type"] == "event"]
    assert "fault" in kinds and "stop_all" in kinds, kinds
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert signame in records[-1]["error"] and records[-1]["stop"] is not None
    stop = next(r for r in records if r.get("kind") == "stop_all")
    assert all(r["t"] <= stop["t"] for r in records if r["type"] == "command")
    assert records[-1]["signals"][0] == signame


CASES = {
    "SIGTERM": [(TERM, 0.0)],
    "SIGHUP": [(HUP, 0.0)],
    "two SIGINT 0 ms apart": [(INT, 0.0), (INT, 0.0)],
    "two SIGINT 1 ms apart": [(INT, 0.0), (INT, 0.001)],
    "two SIGINT 4 ms apart": [(INT, 0.0), (INT, 0.004)],
    "two SIGINT 10 ms apart": [(INT, 0.0), (INT, 0.010)],
    # a signal every ms for 60 ms: one lands in every part of the stop path and the log
    "SIGINT then a burst": [(INT, 0.0)] + [((INT, TERM, HUP)[i % 3], 0.001) for i in range(60)],
}


RUNS = [(case, kind) for case in CASES for kind in EMULATORS
        # the 1 ms and 10 ms gaps on the MCS only: time on a shared host
        if kind == "mcs" or case not in ("two SIGINT 1 ms apart", "two SIGINT 10 ms apart")]


@pytest.mark.parametrize(("case", "kind"), RUNS)
def test_a_signal_mid_run_stops_every_axis_and_completes_the_log(
        case: str, kind: str, plan_file: Path, tmp_path: Path) -> None:
    sent = CASES[case]
    first = sent[0][0]
    log = tmp_path / "run.jsonl"
    with emulated(kind) as (ctrl, emu):
        code, err, t_signal = run_and_signal(plan_file, f"{kind}://127.0.0.1:{emu.port}", log,
                                             sent)
        records = read_log(log)
        check_stopped(ctrl, records, t_signal)
    if len({s for s, _ in sent}) > 1:  # of signals pending together, the lowest goes first
        first = signal.Signals[records[-1]["signals"][0]]
    signame = signal.Signals(first).name
    assert code == exit_code(first) == 128 + first, err
    assert err.count("\n") == 1 and err.startswith("error: ") and signame in err, err
    assert "Traceback" not in err
    check_log(records, signame)
    assert sum(r["type"] == "command" for r in records) < 19  # of 21: stopped mid-run


def test_sigterm_with_the_keepalive_armed_is_stopped_by_the_host(plan_file: Path,
                                                                  tmp_path: Path) -> None:
    # the keep-alive would stop the axes of a killed host too: the stop must be the host's
    log = tmp_path / "run.jsonl"
    with emulated("mcs") as (ctrl, emu):
        code, err, t_signal = run_and_signal(
            plan_file, f"mcs://127.0.0.1:{emu.port}?keepalive=1", log, [(TERM, 0.0)])
        records = read_log(log)
        check_stopped(ctrl, records, t_signal)
    assert code == 143, err
    check_log(records, "SIGTERM")


def test_sigterm_while_connecting_to_a_silent_controller(plan_file: Path,
                                                        tmp_path: Path) -> None:
    # the signal lands in the handshake's exchange, outside any run: still one line, 143,
    # and a run log that says the run never started
    log = tmp_path / "run.jsonl"
    with socket.create_server(("127.0.0.1", 0)) as server:
        proc = subprocess.Popen([*CLI, "run", str(plan_file), "--log", str(log), "--station",
                                 f"mcs://127.0.0.1:{server.getsockname()[1]}"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            server.settimeout(120.0)
            conn, _ = server.accept()
            with conn:
                conn.settimeout(120.0)
                assert conn.recv(100)  # the first command: the CLI now waits for its reply
                t_signal = time.monotonic()
                os.kill(proc.pid, TERM)
                _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 143, err
    assert err.count("\n") == 1 and "SIGTERM" in err, err
    assert time.monotonic() - t_signal < 30.0  # the 1 s reply timeout, then out
    records = read_log(log)
    assert [r["type"] for r in records] == ["header", "config", "versions", "event", "final"]
    assert records[3]["kind"] == "fault" and records[3]["phase"] == "connect"
    assert "SIGTERM" in records[-1]["error"] and records[-1]["status"] == "fault"


# -- the machinery in-process ---------------------------------------------------------------
def test_the_first_signal_raises_later_ones_are_recorded() -> None:
    with StopSignals() as guard:
        with pytest.raises(StopSignal, match="SIGTERM") as info:
            signal.raise_signal(TERM)
        signal.raise_signal(INT)  # ignored: a stop is under way
        signal.raise_signal(HUP)
    assert info.value.exit_code == 143
    assert guard.names() == ["SIGTERM", "SIGINT", "SIGHUP"] and guard.exit_code == 143
    assert signal.getsignal(TERM) == signal.SIG_DFL  # handlers restored


def test_a_shield_holds_a_first_signal_until_it_ends() -> None:
    done = []
    with StopSignals() as guard, pytest.raises(StopSignal, match="SIGHUP"), shielded():
        signal.raise_signal(HUP)
        signal.raise_signal(INT)
        done.append("finished")
    assert done == ["finished"] and guard.first == HUP


def test_a_shield_without_a_guard_delivers_the_signal_after_it() -> None:
    done = []
    with pytest.raises(KeyboardInterrupt) as info, shielded():
        signal.raise_signal(INT)
        done.append("finished")
    assert done == ["finished"] and type(info.value) is KeyboardInterrupt
    assert signal.getsignal(INT) is signal.default_int_handler


class SignalledMidReply:
    """A real TCP link to the emulator, with SIGTERM arriving at the second reply."""

    name = "signalled"
    timeout = 1.0

    def __init__(self, tcp: TcpTransport) -> None:
        self.tcp, self.reads = tcp, 0

    def write(self, data: bytes) -> None:
        self.tcp.write(data)

    def readline(self, deadline: float | None = None) -> bytes:
        self.reads += 1
        if self.reads == 2:
            signal.raise_signal(TERM)
        return self.tcp.readline(deadline)

    def unread(self) -> bytes:
        return self.tcp.unread()

    def close(self) -> None:
        self.tcp.close()


def test_a_signal_during_a_controller_exchange_is_raised_after_it() -> None:
    # raised inside, it would drop a reply the link counts on: the stop would then time out
    got: list[list[str]] = []
    with emulated("mcs") as (_, emu):
        link = LineLink(SignalledMidReply(TcpTransport("127.0.0.1", emu.port)))
        with StopSignals(), pytest.raises(StopSignal, match="SIGTERM"):
            got.append(link.exchange([":GP0", ":GP1", ":GP2"], 3))
            time.sleep(5.0)  # the held signal ends this as soon as the exchange is over
        assert [len(r) for r in got] == [3] and link.owed == 0
        assert link.exchange([":S0"], 1) == [":E0,0"]
        link.close()


def test_sigalrm_in_use_elsewhere_is_left_alone() -> None:
    # a test timeout (pytest-timeout) or a lab script may time itself with SIGALRM: then
    # the signal is raised at once, and their timer and handler stay as they were
    fired: list[int] = []
    previous = signal.signal(signal.SIGALRM, lambda *_: fired.append(1))
    signal.setitimer(signal.ITIMER_REAL, 60.0)
    try:
        with emulated("mcs") as (_, emu):
            link = LineLink(SignalledMidReply(TcpTransport("127.0.0.1", emu.port)))
            with StopSignals(), pytest.raises(StopSignal, match="SIGTERM"):
                link.exchange([":GP0", ":GP1", ":GP2"], 3)
            link.close()
        assert 0 < signal.getitimer(signal.ITIMER_REAL)[0] <= 60.0 and not fired
        assert signal.getsignal(signal.SIGALRM) is not signal.SIG_DFL
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_a_signal_during_another_faults_stop_path_waits_for_it(tmp_path: Path) -> None:
    # a Ctrl-C pressed while a fault's stop is under way does not cut the stop short
    ctrl = SimController(6, referenced=True, seed=1, clock=ManualClock())  # exact, fast
    station = Station([(SimStage(ctrl), c) for c in range(6)])
    stop_all = station.stop_all

    def interrupted_stop_all() -> list[str]:
        signal.raise_signal(INT)  # arrives between the fault and the stop commands
        return stop_all()

    station.stop_all = interrupted_stop_all  # type: ignore[method-assign]

    def on_tick(k: int, now: float) -> None:
        if k == 10:
            raise RuntimeError("camera unplugged")

    ex = Executor(station, period=0.01, log_path=tmp_path / "r.jsonl", on_tick=on_tick)
    with StopSignals() as guard, pytest.raises(ExecutionFault, match="camera unplugged"):
        ex.run(*smooth_plan(1.0, 101, amplitude=50e-6))
    assert guard.names() == ["SIGINT"]
    assert not any(ctrl.state(ch).moving for ch in range(6))
    assert all(any(why == "stop" for _, why in ctrl.history(ch)) for ch in range(6))
    records = read_log(tmp_path / "r.jsonl")
    assert records[-1]["type"] == "final" and records[-1]["signals"] == ["SIGINT"]


# -- microdex calibrate --station: the other command that moves stages ----------------------
@pytest.fixture(scope="module")
def fibres_video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A video of three fibre tips in view, read through the command's OpenCV camera."""
    cv2 = pytest.importorskip("cv2")
    from microdex.vision import CameraModel, Optics, StationView, render

    cam = CameraModel(magnification=5.0)
    tips = np.array([[-250e-6, 150e-6], [0.0, 250e-6], [250e-6, 150e-6]])
    image = render(StationView.of(tips), cam, Optics(noise_sigma=2.0), np.random.default_rng(1))
    path = tmp_path_factory.mktemp("video") / "fibres.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 10,
                             (cam.width, cam.height), isColor=False)
    for _ in range(400):  # more frames than the grids snap before the signal
        writer.write(image)
    writer.release()
    return path


def wait_for_motion(ctrl: SimController, proc: subprocess.Popen[str]) -> None:
    """Return once an axis of the emulated controller moves (the grid has begun)."""
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        if any(ctrl.state(ch).moving for ch in range(6)):
            return
        if proc.poll() is not None:
            raise AssertionError(f"calibrate ended before moving: {proc.communicate()}")
        time.sleep(0.001)
    raise AssertionError("calibrate never moved an axis")


@pytest.mark.parametrize(("kind", "sent"), [("mcs", [(TERM, 0.0)]),
                                            ("mcs2", [(INT, 0.0), (INT, 0.0)])])
def test_a_signal_mid_calibration_stops_every_axis_and_writes_no_file(
        kind: str, sent: list[tuple[int, float]], fibres_video: Path, tmp_path: Path) -> None:
    output = tmp_path / "calib.json"
    with emulated(kind) as (ctrl, emu):
        proc = subprocess.Popen(
            [*CLI, "calibrate", "--camera", f"opencv:{fibres_video}", "--station",
             f"{kind}://127.0.0.1:{emu.port}", "--grid", "7x7", "-o", str(output)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for_motion(ctrl, proc)
            t_signal = time.perf_counter()
            for signum, _ in sent:
                os.kill(proc.pid, signum)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert not any(ctrl.state(ch).moving for ch in range(6))
        assert all(any(why == "stop" and t >= t_signal for t, why in ctrl.history(ch))
                   for ch in range(6)), (err, t_signal, [ctrl.history(ch) for ch in range(6)])
    assert proc.returncode == exit_code(sent[0][0]), err
    assert err.count("\n") == 1 and signal.Signals(sent[0][0]).name in err, err
    assert not output.exists()


class SignalledCalibration:
    """The identity calibration; a SIGHUP arrives as the run log describes it."""

    def work_to_actuator(self, finger: int, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts, dtype=float)

    def to_dict(self) -> dict[str, str]:
        signal.raise_signal(HUP)
        return {"type": "identity"}


@pytest.mark.parametrize("mode", ["feedforward", "stream"])
def test_a_signal_while_the_log_header_is_written_completes_the_log(
        mode: str, tmp_path: Path) -> None:
    """The header used to be written before the run's fault handling: a signal there ended
    the run with the log's header only, no fault, stop or final record."""
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, referenced=True, seed=3)
    server = None
    if mode == "stream":
        server = Mcs2Emulator(ctrl).start()
        from microdex.station import Mcs2Stage

        stage = Mcs2Stage(TcpTransport(server.host, server.port, timeout=2.0), clock=clock)
    else:
        stage = SimStage(ctrl)
    station = Station([(stage, c) for c in range(6)], calibration=SignalledCalibration())
    log = tmp_path / "r.jsonl"
    try:
        ex = Executor(station, log_path=log, mode=mode)
        traj = ex.prepare(*smooth_plan(0.5, 51))
        with StopSignals(), pytest.raises(ExecutionFault, match="interrupted by SIGHUP"):
            try:
                ex.run(traj)
            except KeyboardInterrupt as e:  # not the run's one-line fault
                pytest.fail(f"the signal escaped the run: {e}")
    finally:
        stage.close()
        if server is not None:
            server.stop()
    records = read_log(log)
    kinds = [r.get("kind") for r in records if r["type"] == "event"]
    assert "fault" in kinds and "stop_all" in kinds
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert all(not ctrl.state(c).moving for c in range(6))
