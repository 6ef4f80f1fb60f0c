"""The MCS2 trajectory stream (issue 15): a plan streamed to the emulator at 500 Hz tracks
the plan; a buffer underflow, a dropped link and a signal stop every axis."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from station_contract import smooth_plan
from test_station_chords import RADIUS, TURN, circle_plan
from test_station_command import invoke, write_plan

from microdex.station import (
    ExecutionFault,
    Executor,
    Fault,
    ManualClock,
    Mcs2Stage,
    SimController,
    Station,
    StationError,
    TcpTransport,
    read_log,
)
from microdex.station.chords import CHORD_TOLERANCE, check_stream_rate
from microdex.station.emulators import Mcs2Emulator
from microdex.station.emulators import mcs2_stream as ms
from microdex.station.errors import RequestRefused
from microdex.station.stream import POLL
from microdex.station.trajectory import ActuatorTrajectory

RATE = 500
LINK_TIMEOUT = 10.0
"""Real seconds a reply may take: the rig's time is a manual clock, and a loaded host once
kept a reply past the link's 1 s default (a "lost connection" before the drop was cut)."""


class Rig:
    """A referenced six-channel MCS2 emulator on a manual clock, and a station on it."""

    def __init__(self, seed: int = 3) -> None:
        self.clock = ManualClock()
        self.ctrl = SimController(6, clock=self.clock, seed=seed, referenced=True)
        self.emu = Mcs2Emulator(self.ctrl).start()
        self.stage = Mcs2Stage(TcpTransport(self.emu.host, self.emu.port, timeout=LINK_TIMEOUT),
                                clock=self.clock)
        self.station = Station([(self.stage, c) for c in range(6)], name="mcs2-emulator")

    def executor(self, on_tick: Callable[[int, float], None] | None = None,
                 log: Path | None = None) -> Executor:
        return Executor(self.station, mode="stream", stream_rate=RATE, on_tick=on_tick,
                        log_path=log)

    def stopped(self) -> bool:
        return all(not self.ctrl.state(c).moving and self.ctrl.physical_velocity(c) == 0.0
                   for c in range(6))

    def close(self) -> None:
        self.stage.close()
        self.emu.stop()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


def test_plan_streamed_at_500_hz_tracks_the_plan(rig: Rig, tmp_path: Path) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=150e-6)  # 1501 frames: more than the buffer
    samples: list[tuple[float, np.ndarray]] = []

    def sample(_k: int, now: float) -> None:
        if rig.emu.stream.started_at is not None and rig.emu.stream.state == ms.RUNNING:
            samples.append((now - rig.emu.stream.started_at,
                            np.array([rig.ctrl.position(c) for c in range(6)])))

    ex = rig.executor(sample, tmp_path / "run.jsonl")
    traj = ex.prepare(t, base)
    result = ex.run(traj)
    assert result.status == "completed"
    assert result.extras["frames"] == result.extras["frames_sent"] == 1501
    assert len(samples) > 40
    tol = ms.tracking_tolerance(rig.stage.limits, RATE)
    worst = 0.0
    for since_start, pos in samples:  # frame i is reached (i + 1) / rate after the start
        expected = traj.at(t[0] + since_start - 1 / RATE)[0]
        worst = max(worst, float(np.abs(pos - expected).max()))
    assert worst <= tol, (worst, tol)
    assert np.ptp(traj.q, axis=0).max() > 30 * tol  # the axes really travelled
    end = np.array([rig.ctrl.position(c) for c in range(6)])
    assert np.abs(end - traj.q[-1]).max() <= 5 * rig.stage.limits.sigma + 1e-9
    assert rig.emu.stream.events[-1][1] == "stream finished"
    assert read_log(tmp_path / "run.jsonl")[-1]["status"] == "completed"


def test_buffer_underflow_stops_every_axis(rig: Rig) -> None:
    t, base = smooth_plan(4.0, 401, amplitude=150e-6)  # 2001 frames; the buffer holds 1024

    def stall(k: int, _now: float) -> None:
        if k == 3:
            rig.clock.advance(3.0)  # the host falls silent for 3 s: the buffer runs dry

    ex = rig.executor(stall)
    traj = ex.prepare(t, base)
    with pytest.raises(ExecutionFault, match="Buffer underflow") as fault:
        ex.run(traj)
    sent = fault.value.result.extras["frames_sent"]
    assert ms.BUFFER_FRAMES <= sent < 2001
    started = rig.emu.stream.started_at
    assert started is not None
    dry = started + sent / RATE  # when the last frame sent was reached
    assert rig.stopped()
    when, _ = next(e for e in rig.emu.stream.events if "underflow" in e[1])
    assert dry < when <= dry + 3.0 + POLL
    # every axis rests where the last buffered frame put it, short of the plan's end
    last = traj.at(t[0] + (sent - 1) / RATE)[0]
    pos = np.array([rig.ctrl.position(c) for c in range(6)])
    assert np.abs(pos - last).max() <= ms.tracking_tolerance(rig.stage.limits, RATE)
    assert np.abs(pos - traj.q[-1]).max() > 50e-6
    rig.clock.advance(1.0)
    assert np.array_equal(pos, [rig.ctrl.position(c) for c in range(6)])


def test_dropped_link_stops_every_axis(rig: Rig) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=150e-6)
    ex = rig.executor()
    traj = ex.prepare(t, base)
    cut: list[float] = []

    def drop(k: int, now: float) -> None:
        if k == 10:
            cut.append(now)
            rig.ctrl.inject(Fault("disconnect", at=now))

    ex.on_tick = drop
    with pytest.raises(ExecutionFault, match="lost connection") as info:
        ex.run(traj)
    assert cut, f"the link was lost before it was cut: {info.value}"
    assert rig.stopped()
    stops = [t for c in range(6) for t, why in rig.ctrl.history(c) if why == "stop"]
    assert len(stops) >= 6 and min(stops) - cut[0] <= POLL
    assert np.abs(np.array([rig.ctrl.position(c) for c in range(6)]) - traj.q[-1]).max() > 50e-6


def test_signal_aborts_the_stream_and_stops_every_axis(rig: Rig) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=150e-6)

    def interrupt(k: int, _now: float) -> None:
        if k == 8:
            raise KeyboardInterrupt

    ex = rig.executor(interrupt)
    with pytest.raises(ExecutionFault):
        ex.run(ex.prepare(t, base))
    assert rig.stopped()
    assert any("aborted" in why for _, why in rig.emu.stream.events)
    assert rig.emu.stream.state == ms.IDLE


def test_a_stream_rate_coarse_against_the_plan_is_refused(rig: Rig) -> None:
    t, base = circle_plan()
    before = [rig.ctrl.physical_position(ch) for ch in range(6)]
    with pytest.raises(RequestRefused, match=r"^stream_rate 20 Hz: the straight moves") as e:
        Executor(rig.station, mode="stream", stream_rate=20).prepare(t, base)
    rate = faster_rate(str(e.value))
    assert Executor(rig.station, mode="stream", stream_rate=rate).prepare(t, base)
    assert [rig.ctrl.physical_position(ch) for ch in range(6)] == before


def faster_rate(message: str) -> int:
    """The stream rate the refusal names: a whole number of Hz the stream takes (it named
    an interval, at 300 Hz one of 600 Hz, above MAX_RATE), within the sagitta's closed
    form."""
    assert "\n" not in message and "the plan's path by" in message, message
    rate = int(message.split("use stream_rate ")[1].split(" Hz")[0])
    assert 1 <= rate <= ms_max_rate()
    assert math.sqrt(3) * RADIUS * (1 - math.cos(math.pi / (rate * TURN))) <= CHORD_TOLERANCE
    return rate


def ms_max_rate() -> int:
    from microdex.station.stream import MAX_RATE

    return MAX_RATE


def test_a_fast_curve_names_a_rate_the_stream_can_run_or_none() -> None:
    # the circle 16 times faster: at 300 Hz a chord spans 2π 16/300 (√3 × its sagitta
    # 1.21 µm), at 560 Hz 2π 16/560 (0.35 µm); 40 times faster 560 Hz leaves it by 2.17 µm
    t, base = circle_plan()
    for speed, rate, words in ((16, 300, "use stream_rate 560 Hz or more (at most 560)"),
                               (40, 560, "no stream rate up to 560 Hz keeps within it")):
        traj = ActuatorTrajectory(t=t / speed, q=base.reshape(t.size, 6), labels=tuple("abcdef"))
        with pytest.raises(RequestRefused, match=rf"^stream_rate {rate} Hz: the straight") as e:
            check_stream_rate(traj, rate, ms_max_rate())
        assert str(e.value).endswith(words), str(e.value)
        sagitta = math.sqrt(3) * RADIUS * (1 - math.cos(math.pi * speed / rate))
        off = float(str(e.value).split("plan's path by ")[1].split(" µm")[0])
        assert off == pytest.approx(sagitta * 1e6, rel=5e-3)  # printed to 3 digits


def test_stream_needs_an_mcs2_station() -> None:
    from microdex.station import station_from_url

    st = station_from_url("sim", clock=ManualClock())
    with pytest.raises(StationError, match="one MCS2 controller"):
        Executor(st, mode="stream").prepare(*smooth_plan(0.2, 21))


def test_emulator_refuses_bad_stream_commands() -> None:
    ctrl = SimController(6, clock=ManualClock(), referenced=True)
    emu = Mcs2Emulator(ctrl)
    emu.handle(":STR:RATE 561")
    assert emu.errors == [ms.INVALID_STREAM_CONFIGURATION]
    emu.handle(":STR:FRAM 0,0")
    assert emu.errors[-1] == ms.INVALID_STREAM_HANDLE
    emu.handle(":STR:OPEN 0")
    emu.handle(":STR:FRAM 0,1000,1,2000")
    assert emu.handle(":STR:FREE?") == [str(ms.BUFFER_FRAMES - 1)]
    emu.handle(":MOVE0 5")
    assert emu.errors[-1] == ms.BUSY_STREAMING
    emu.handle(":STR:FRAM 1,0,0,0")  # channels out of order: the stream stops
    assert emu.errors[-1] == ms.INVALID_FRAME_SIZE
    assert emu.handle(":STR:STAT?") == [str(ms.IDLE)]
    emu.handle(":STR:OPEN 0")
    for i in range(ms.BUFFER_FRAMES + 1):  # never started (no close): the buffer fills
        emu.handle(f":STREAM:FRAME 0,{i}")
        if i < ms.PREFILL - 1:
            assert emu.handle(":STR:STAT?") == [str(ms.ARMED)]
    assert emu.errors[-1] == ms.BUFFER_OVERFLOW
    assert not any(ctrl.state(c).moving for c in range(6))


def test_cli_streams_a_plan_to_the_emulator(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.5, 51, amplitude=20e-6))
    ctrl = SimController(6, referenced=True, seed=5)  # real clock, like the CLI
    with Mcs2Emulator(ctrl) as emu:
        code, out, err = invoke(str(plan), "--station", f"mcs2://127.0.0.1:{emu.port}",
                                "--stream", "--log", str(tmp_path / "run.jsonl"))
    assert code == 0, (out, err)
    assert out.count("tracking RMS") == 6
    records = read_log(tmp_path / "run.jsonl")
    assert records[-1]["status"] == "completed" and records[-1]["frames_sent"] == 251
    code, _, err = invoke(str(plan), "--stream", "--stream-rate", "900")
    assert code == 2 and "--stream-rate" in err
    code, _, err = invoke(str(plan), "--stream")  # on the simulated station
    assert code == 2 and "one MCS2 controller" in err


def test_sigterm_mid_stream_stops_every_axis(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(4.0, 401, amplitude=300e-6))
    log = tmp_path / "run.jsonl"
    ctrl = SimController(6, referenced=True, seed=7)  # real clock: the CLI's process
    with Mcs2Emulator(ctrl) as emu:
        proc = subprocess.Popen([sys.executable, "-c", "from microdex.cli import app; app()",
                                 "run", str(plan), "--station", f"mcs2://127.0.0.1:{emu.port}",
                                 "--stream", "--log", str(log)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 120.0
            while emu.stream.state != ms.RUNNING or emu.stream.played(ctrl.clock.now()) < 100:
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < deadline, "the stream never started"
                time.sleep(0.005)
            t_signal = ctrl.clock.now()
            os.kill(proc.pid, signal.SIGTERM)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 143, err
    assert not any(ctrl.state(c).moving for c in range(6))
    assert all(any(why == "stop" and t >= t_signal for t, why in ctrl.history(c))
               for c in range(6))
    assert any("aborted" in why for _, why in emu.stream.events)
    records = read_log(log)
    assert records[-1]["status"] == "fault" and "SIGTERM" in records[-1]["error"]


def test_system_exit_in_a_tick_still_aborts_stops_and_logs(rig: Rig, tmp_path: Path) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=150e-6)

    def leave(k: int, _now: float) -> None:
        if k == 8:
            raise SystemExit(3)

    ex = rig.executor(leave, tmp_path / "run.jsonl")
    with pytest.raises(SystemExit):
        ex.run(ex.prepare(t, base))
    assert rig.emu.stream.state == ms.IDLE
    assert any("aborted" in why for _, why in rig.emu.stream.events)
    assert rig.stopped()
    final = read_log(tmp_path / "run.jsonl")[-1]
    assert final["type"] == "final" and final["status"] == "fault"
    assert "SystemExit" in final["error"]


def test_emergency_stop_after_prepositioning_keeps_the_stream_shut(rig: Rig,
                                                                   tmp_path: Path) -> None:
    t, base = smooth_plan(1.0, 101, amplitude=150e-6)
    ex = rig.executor(log=tmp_path / "run.jsonl")
    traj = ex.prepare(t, base)
    preposition = ex._preposition
    opened: list[int] = []
    player_open = rig.emu.stream.open

    def then_stop(tr: object) -> None:  # the operator's stop lands between the two
        preposition(tr)  # type: ignore[arg-type]
        ex.emergency_stop("operator stop")

    def watch_open(mode: int) -> None:
        opened.append(mode)
        player_open(mode)

    ex._preposition = then_stop  # type: ignore[method-assign]
    rig.emu.stream.open = watch_open  # type: ignore[method-assign]
    with pytest.raises(ExecutionFault, match=r"^operator stop$") as fault:
        ex.run(traj)
    assert opened == [] and rig.emu.stream.state == ms.IDLE
    assert fault.value.result.extras["frames_sent"] == 0
    assert rig.stopped()
    final = read_log(tmp_path / "run.jsonl")[-1]
    assert final["type"] == "final" and final["error"] == "operator stop"


@pytest.mark.parametrize("rate", [0, 561, 9999, 500.5, True])
def test_a_bad_stream_rate_is_refused_by_the_executor(rig: Rig, tmp_path: Path,
                                                      rate: object) -> None:
    with pytest.raises(StationError, match=rf"^stream_rate {rate!r}: must be a whole number "
                                           r"of Hz from 1 to 560$"):
        Executor(rig.station, mode="stream", stream_rate=rate,  # type: ignore[arg-type]
                 log_path=tmp_path / "run.jsonl")
    assert not (tmp_path / "run.jsonl").exists()


def test_a_stream_rate_changed_after_checks_faults_with_a_complete_log(
        rig: Rig, tmp_path: Path) -> None:
    ex = rig.executor(log=tmp_path / "run.jsonl")
    traj = ex.prepare(*smooth_plan(0.5, 51))
    ex.stream_rate = 9999
    with pytest.raises(ExecutionFault, match="stream_rate 9999"):
        ex.run(traj)
    records = read_log(tmp_path / "run.jsonl")
    assert records[0]["type"] == "header" and records[-1]["type"] == "final"
    assert all(not rig.ctrl.state(c).moving for c in range(6))


def test_cli_refuses_a_stream_rate_without_stream(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.2, 21))
    code, _, err = invoke(str(plan), "--stream-rate", "200", "--log", str(tmp_path / "r.jsonl"))
    assert code == 2 and err.count("\n") == 1, err
    assert "--stream-rate: 200 needs --stream" in err
    assert not (tmp_path / "r.jsonl").exists()


def test_a_failed_abort_after_an_earlier_stop_stops_every_axis_again(rig: Rig) -> None:
    """The emergency stop's record exists before the stream is aborted: if the abort then
    fails, the stream (which may have opened after that stop) is stopped once more."""
    t, base = smooth_plan(3.0, 301, amplitude=150e-6)
    after_stop: list[int] = []

    def stops(c: int) -> int:
        return sum(why == "stop" for _, why in rig.ctrl.history(c))

    def stop_now(k: int, now: float) -> None:
        if k == 5:
            ex.emergency_stop("operator stop")
            after_stop.extend(stops(c) for c in range(6))

    def refused() -> None:
        raise StationError("stream abort refused")

    ex = rig.executor(stop_now)
    traj = ex.prepare(t, base)
    rig.stage.stream_abort = refused  # type: ignore[method-assign]
    with pytest.raises(ExecutionFault, match="operator stop"):
        ex.run(traj)
    assert all(stops(c) > after_stop[c] for c in range(6))
    assert rig.stopped()
