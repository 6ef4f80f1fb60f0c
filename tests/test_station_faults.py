"""Injected faults mid-trajectory stop every axis within one control period, leave a
complete parseable log, and end the run with a clear StationError."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from station_contract import (
    PERIOD,
    SIMULATED,
    Backend,
    backend_fixture,
    make_backend,
    smooth_plan,
    station_on,
    stop_time_after,
)

from microdex.station import (
    ExecutionFault,
    Executor,
    Fault,
    RealClock,
    SimController,
    SimStage,
    Station,
    StationError,
    read_log,
)

FAULT_TICK = 40


@pytest.fixture(params=SIMULATED)
def backend(request: pytest.FixtureRequest) -> Iterator[Backend]:
    yield from backend_fixture(request, seed=3, referenced=True)


def check_log(path: Path, status: str) -> list[dict]:
    records = read_log(path)
    types = [r["type"] for r in records]
    for needed in ("header", "config", "versions", "calibration", "trajectory", "command",
                   "measured", "final"):
        assert needed in types, needed
    assert types[-1] == "final"
    final = records[-1]
    assert final["status"] == status
    assert set(final["tracking"]) == {f"finger {f} {d}" for f in (1, 2, 3) for d in "xy"}
    commands = [r for r in records if r["type"] == "command"]
    assert all(len(r["q"]) == 6 for r in commands)
    measured = [r for r in records if r["type"] == "measured"]
    assert all("t" in r and len(r["q"]) == 6 for r in measured)
    return records


def run_with_fault(backend: Backend, tmp_path: Path, inject: str, plan: object = None
                   ) -> tuple[ExecutionFault, float, Executor]:
    ctrl = backend.controller
    assert ctrl is not None
    station = station_on(backend)
    fault_at: list[float] = []
    holder: list[Executor] = []

    def on_tick(k: int, now: float) -> None:
        if k != FAULT_TICK:
            return
        t_f = now + 0.3 * PERIOD  # between two exchanges
        fault_at.append(t_f)
        if inject == "disconnect":
            ctrl.inject(Fault("disconnect", at=t_f))
        elif inject == "stall":
            ctrl.inject(Fault("stall", at=t_f, channel=2))
        elif inject == "silent-stall":
            ctrl.inject(Fault("stall", at=t_f, channel=2, reported=False))
        elif inject == "estop":
            fault_at[-1] = now
            holder[0].emergency_stop("operator pressed stop")

    ex = Executor(station, period=PERIOD, log_path=tmp_path / "run.jsonl", on_tick=on_tick)
    holder.append(ex)
    with pytest.raises(ExecutionFault) as info:
        if plan is None:
            ex.run(*smooth_plan())
        else:
            ex.run(plan)
    return info.value, fault_at[0], ex


def assert_all_stopped_within(ctrl: SimController, t_from: float, budget: float) -> float:
    ctrl.clock.sleep(0.5)  # let any pending controller event (keep-alive expiry) happen
    latency = max(stop_time_after(ctrl, ch, t_from) for ch in range(6)) - t_from
    assert latency <= budget + 1e-9, f"stopped {latency * 1e3:.3f} ms after the fault"
    assert all(ctrl.physical_velocity(ch) == 0.0 for ch in range(6))
    return latency


@pytest.mark.parametrize("inject", ["disconnect", "stall", "estop"])
def test_fault_mid_trajectory_stops_all_axes_within_one_period(
        backend: Backend, tmp_path: Path, inject: str) -> None:
    ctrl = backend.controller
    assert ctrl is not None
    err, t_f, _ = run_with_fault(backend, tmp_path, inject)
    assert isinstance(err, StationError)
    message = str(err)
    assert "\n" not in message
    expected = {"disconnect": "lost connection", "stall": "finger 2 x",
                "estop": "operator pressed stop"}[inject]
    assert expected in message
    assert err.result.status == "fault"
    assert err.result.ticks >= FAULT_TICK
    assert_all_stopped_within(ctrl, t_f, PERIOD)
    records = check_log(tmp_path / "run.jsonl", "fault")
    kinds = [r.get("kind") for r in records if r["type"] == "event"]
    assert "fault" in kinds and "stop_all" in kinds
    # no setpoint was sent after the fault was known
    stop = next(r for r in records if r.get("kind") == "stop_all")
    assert all(r["t"] <= stop["t"] for r in records if r["type"] == "command")
    assert stop["latency_s"] <= PERIOD


def test_silent_stall_caught_by_following_error(backend: Backend, tmp_path: Path) -> None:
    ctrl = backend.controller
    assert ctrl is not None
    err, t_f, _ = run_with_fault(backend, tmp_path, "silent-stall")
    assert "following error" in str(err) and "finger 2 x" in str(err)
    records = check_log(tmp_path / "run.jsonl", "fault")
    detected = next(r["t"] for r in records if r.get("kind") == "fault")
    assert detected > t_f
    assert_all_stopped_within(ctrl, detected, PERIOD)
    assert err.result.stop is not None and err.result.stop.latency <= PERIOD


def test_failed_move_mid_trajectory(tmp_path: Path) -> None:
    b = make_backend("mcs2-emulator", referenced=True)
    try:
        ctrl = b.controller
        assert ctrl is not None

        def on_tick(k: int, now: float) -> None:
            if k == 10:
                ctrl.inject(Fault("fail_move", at=now, channel=4))

        ex = Executor(station_on(b), period=PERIOD, log_path=tmp_path / "r.jsonl",
                      on_tick=on_tick)
        with pytest.raises(ExecutionFault, match="-200"):
            ex.run(*smooth_plan(0.5, 51))
        check_log(tmp_path / "r.jsonl", "fault")
    finally:
        b.close()


def _sim_station(clock: object = None) -> tuple[Station, SimController]:
    ctrl = SimController(6, referenced=True, seed=1, clock=clock)  # type: ignore[arg-type]
    return Station([(SimStage(ctrl), c) for c in range(6)]), ctrl


@pytest.mark.parametrize("exc, text", [(KeyboardInterrupt, "Ctrl-C"),
                                       (RuntimeError, "unexpected RuntimeError")])
def test_interrupt_or_exception_stops_and_logs(tmp_path: Path, exc: type, text: str) -> None:
    from microdex.station import ManualClock

    station, ctrl = _sim_station(ManualClock())

    def on_tick(k: int, now: float) -> None:
        if k == 20:
            raise exc("boom")

    ex = Executor(station, period=PERIOD, log_path=tmp_path / "r.jsonl", on_tick=on_tick)
    with pytest.raises(ExecutionFault, match=text) as info:
        ex.run(*smooth_plan())
    stop = info.value.result.stop
    assert stop is not None
    assert_all_stopped_within(ctrl, stop.fault_time, PERIOD)
    check_log(tmp_path / "r.jsonl", "fault")


@pytest.mark.parametrize("where", ["mid-run", "at the fault record"])
def test_a_run_log_that_cannot_be_written_stops_every_axis(tmp_path: Path, where: str) -> None:
    """The disk fills (here: the file-size limit, RLIMIT_FSIZE, a real EFBIG) mid-run, or
    just as a fault's record is written: the run ends with a fault naming the log, every
    axis stopped (the fault record was written before the stop, whose write failure
    skipped it)."""
    import resource
    import signal

    from microdex.station import ManualClock

    station, ctrl = _sim_station(ManualClock())
    log = tmp_path / "r.jsonl"
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of the signal

    def on_tick(k: int, now: float) -> None:
        if k == 20:
            resource.setrlimit(resource.RLIMIT_FSIZE, (log.stat().st_size, limit[1]))
            if where == "at the fault record":
                raise RuntimeError("boom")

    ex = Executor(station, period=PERIOD, log_path=log, on_tick=on_tick)
    try:
        with pytest.raises(ExecutionFault) as info:
            ex.run(*smooth_plan())
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limit)
        signal.signal(signal.SIGXFSZ, previous)
    assert ("boom" if where == "at the fault record" else "r.jsonl") in str(info.value)
    stop = info.value.result.stop
    assert stop is not None
    assert_all_stopped_within(ctrl, stop.fault_time, PERIOD)
    assert read_log(log)[0]["type"] == "header"  # what was written before stays readable


def test_a_run_log_on_a_full_device_is_one_line(tmp_path: Path) -> None:
    """/dev/full: the header's write fails, before anything moves; no traceback."""
    from typer.testing import CliRunner

    from microdex.cli import app

    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "microdex.plan", "samples": {
        "t": [0.0, 0.1], "base": [[[0.0, 0.0]] * 3] * 2}}))
    res = CliRunner().invoke(app, ["run", str(plan), "--log", "/dev/full"])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "/dev/full" in res.stderr, res.stderr


def test_a_run_log_that_is_a_pipe_is_refused_before_the_run(tmp_path: Path) -> None:
    """Opening a named pipe for writing waited for a reader forever, before the run."""
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "microdex.plan", "samples": {
        "t": [0.0, 0.1], "base": [[[0.0, 0.0]] * 3] * 2}}))
    fifo = tmp_path / "run.jsonl"
    os.mkfifo(fifo)
    exe = Path(sys.executable).parent / "microdex"
    proc = subprocess.run([str(exe), "run", str(plan), "--log", str(fifo)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("error: --log: ") and "run.jsonl' cannot be written: it is " \
        "not a regular file" in proc.stderr, proc.stderr
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


def test_watchdog_stops_a_silent_loop(tmp_path: Path) -> None:
    from microdex.station import ManualClock

    station, ctrl = _sim_station(ManualClock())

    def on_tick(k: int, now: float) -> None:
        if k == 5:
            time.sleep(0.4)  # the control loop hangs (real time)

    ex = Executor(station, period=PERIOD, watchdog_timeout=0.1, log_path=tmp_path / "r.jsonl",
                  on_tick=on_tick)
    with pytest.raises(ExecutionFault, match="watchdog"):
        ex.run(*smooth_plan())
    assert all(ctrl.physical_velocity(ch) == 0.0 for ch in range(6))
    check_log(tmp_path / "r.jsonl", "fault")


def test_emergency_stop_from_another_thread_real_time(tmp_path: Path) -> None:
    station, ctrl = _sim_station(RealClock())
    streaming = threading.Event()
    ex = Executor(station, period=PERIOD, log_path=tmp_path / "r.jsonl",
                  on_tick=lambda k, now: streaming.set() if k == 5 else None)

    def press() -> None:
        streaming.wait(5.0)
        time.sleep(0.1)
        ex.emergency_stop("e-stop button")

    th = threading.Thread(target=press)
    th.start()
    with pytest.raises(ExecutionFault, match="e-stop button") as info:
        ex.run(*smooth_plan(0.6, 61, amplitude=30e-6))
    th.join()
    stop = info.value.result.stop
    assert stop is not None
    assert stop.real_latency < PERIOD  # the stop commands themselves
    # from the button to all axes halted, in wall time; the manual-clock drills above
    # assert one period exactly, here a loaded OS may add a scheduling stall
    assert stop.stopped_time - stop.fault_time < 3 * PERIOD
    assert all(stop_time_after(ctrl, ch, stop.fault_time) - stop.fault_time < 3 * PERIOD
               for ch in range(6))
    check_log(tmp_path / "r.jsonl", "fault")


@pytest.fixture(scope="module")
def paper_plan() -> object:
    planning = pytest.importorskip("microdex.planning")
    from microdex.io import load_scene

    examples = Path(__file__).resolve().parent.parent / "examples"
    return planning.plan(load_scene(examples / "paper_220um.toml"))


@pytest.mark.parametrize("inject", ["disconnect", "stall", "estop"])
def test_faults_at_full_speed_on_the_paper_plan(backend: Backend, tmp_path: Path, inject: str,
                                                paper_plan: object) -> None:
    """Tick 40 is mid-approach, the axes at 1 mm/s."""
    ctrl = backend.controller
    assert ctrl is not None
    err, t_f, _ = run_with_fault(backend, tmp_path, inject, paper_plan)
    assert err.result.status == "fault"
    assert_all_stopped_within(ctrl, t_f, PERIOD)
    check_log(tmp_path / "run.jsonl", "fault")


def test_an_emergency_stop_is_told_before_its_log_record_and_the_record_follows(
        tmp_path: Path) -> None:
    station, ctrl = _sim_station(RealClock())
    streaming = threading.Event()
    log = tmp_path / "r.jsonl"
    ex = Executor(station, period=PERIOD, log_path=log,
                  on_tick=lambda k, now: streaming.set() if k == 5 else None)
    told: list[tuple[object, bool, bool]] = []

    def on_stopped(record: object) -> None:  # the axes are stopped; the disk may wait
        kinds = [r.get("kind") for r in read_log(log)]
        told.append((record, all(not ctrl.state(ch).moving for ch in range(6)),
                     "stop_all" in kinds))

    def press() -> None:
        streaming.wait(5.0)
        told.append((ex.emergency_stop("e-stop button", on_stopped), True, True))

    th = threading.Thread(target=press)
    th.start()
    with pytest.raises(ExecutionFault, match="e-stop button"):
        ex.run(*smooth_plan(0.6, 61, amplitude=30e-6))
    th.join()
    (record, stopped, logged), (returned, _, _) = told
    assert stopped and not logged and record is returned
    records = read_log(log)
    stops = [i for i, r in enumerate(records) if r.get("kind") == "stop_all"]
    assert [records[i]["reason"] for i in stops] == ["e-stop button"]
    assert records[-1]["type"] == "final" and stops[0] < len(records) - 1


@pytest.mark.parametrize("mode", ["feedforward", "position"])
def test_a_stop_asked_before_the_run_is_kept(tmp_path: Path, mode: str) -> None:
    """An emergency stop that lands before `run` (the web's run thread starting, or the
    validation `run` does first) ends the run before anything moves: `run` used to clear it
    and play the whole plan. The halt is cleared once that run has ended."""
    from microdex.station import ManualClock

    station, _ = _sim_station(ManualClock())
    t, base = smooth_plan(0.3, 31, amplitude=30e-6)
    base = base + 40e-6  # the first sample away from the axes: a pre-positioning would move
    ex = Executor(station, period=PERIOD, log_path=tmp_path / "r.jsonl", mode=mode)
    before = [a.stage.read([a.channel])[a.channel].position for a in station.axes]
    ex.emergency_stop("e-stop button")
    with pytest.raises(ExecutionFault, match="e-stop button"):
        ex.run(t, base)
    after = [a.stage.read([a.channel])[a.channel].position for a in station.axes]
    assert after == before  # not pre-positioned, not a tick played
    records = read_log(tmp_path / "r.jsonl")
    kinds = [r.get("kind") for r in records]
    assert "stop_all" in kinds and "preposition" not in kinds  # the log says what happened
    assert records[kinds.index("stop_all")]["reason"] == "e-stop button"
    final = records[-1]
    assert final["type"] == "final" and final["status"] == "fault"
    assert final["error"] == "e-stop button"
    assert ex.run(t, base).status == "completed"  # the next run starts clean


def test_an_emergency_stop_during_pre_positioning_stops_the_moves_not_yet_sent(
        tmp_path: Path) -> None:
    """The operator's stop lands after the third pre-positioning move went out: the moves
    of the other three axes used to follow it (an explicit move ends a stop), and as the
    run's stop was already recorded, nothing stopped them again. (A streamed run
    pre-positions by the same `Executor._preposition`.)"""
    from microdex.station import ManualClock

    station, ctrl = _sim_station(ManualClock())
    t, base = smooth_plan(0.5, 51, amplitude=30e-6)
    base = base + 40e-6  # the first sample away from the axes: pre-positioning moves them
    ex = Executor(station, period=PERIOD, log_path=tmp_path / "r.jsonl")
    move_to = ctrl.move_to

    def operator_stop_after_channel_2(ch: int, target: float) -> None:
        move_to(ch, target)
        if ch == 2:  # another thread's stop, done before the next command goes out
            th = threading.Thread(target=ex.emergency_stop, args=("operator stop",))
            th.start()
            th.join(timeout=10.0)

    ctrl.move_to = operator_stop_after_channel_2  # type: ignore[method-assign]
    with pytest.raises(ExecutionFault) as info:
        ex.run(t, base)
    moving = [c for c in range(6) if ctrl.state(c).moving]
    assert moving == [], f"channels {moving} still moving after the operator's stop"
    assert str(info.value) == "operator stop"  # not the moves it cut short
    assert all(ctrl.history(c)[-1][1] == "stop" for c in range(3))
    final = read_log(tmp_path / "r.jsonl")[-1]
    assert final["type"] == "final" and final["error"] == "operator stop"
