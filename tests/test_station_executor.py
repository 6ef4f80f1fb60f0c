"""Executor: validation before motion, synchronous streaming, tracking report, run log."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from station_contract import PERIOD, StallingClock, make_backend, smooth_plan, station_on
from test_station_command import invoke, write_plan

from microdex.station import (
    ExecutionResult,
    Executor,
    ManualClock,
    SimController,
    SimStage,
    Station,
    StationError,
    TrajectoryError,
    read_log,
    station_from_url,
)
from microdex.station.errors import RequestRefused


class Offset:
    """A toy calibration: actuator = work + (finger + 1) × 1 mm in x."""

    def work_to_actuator(self, finger: int, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts) + np.array([(finger + 1) * 1e-3, 0.0])


def sim_station(calibration: object = None, referenced: bool = True
                ) -> tuple[Station, SimController]:
    ctrl = SimController(6, clock=ManualClock(), seed=5, referenced=referenced)
    return Station([(SimStage(ctrl), c) for c in range(6)], calibration=calibration), ctrl


def test_completes_and_reports_tracking_per_axis(tmp_path: Path) -> None:
    station, ctrl = sim_station()
    t, base = smooth_plan()
    result = Executor(station, period=PERIOD, log_path=tmp_path / "run.jsonl").run(t, base)
    assert isinstance(result, ExecutionResult)
    assert result.status == "completed" and result.error is None
    assert result.ticks == 101
    assert result.achieved_period == pytest.approx(PERIOD)
    assert [a.axis for a in result.tracking] == [f"finger {f} {d}" for f in (1, 2, 3)
                                                 for d in "xy"]
    sigma = station.axes[0].stage.limits.sigma
    for a in result.tracking:
        assert 0 < a.rms <= 2 * sigma
        assert a.rms <= a.max <= 6 * sigma
    for j in range(6):  # ends on the plan's last sample
        assert abs(ctrl.position(j) - base[-1, j // 2, j % 2]) <= 5 * sigma
    assert "tracking RMS" in result.summary()
    records = read_log(tmp_path / "run.jsonl")
    assert records[-1]["type"] == "final" and records[-1]["status"] == "completed"
    assert sum(r["type"] == "command" for r in records) == result.ticks


def test_all_six_axes_move_in_sync() -> None:
    station, ctrl = sim_station()
    t, base = smooth_plan()
    seen: list[float] = []

    def on_tick(k: int, now: float) -> None:
        if k == 50:
            seen.extend(ctrl.position(j) for j in range(6))

    samples: list[tuple[float, np.ndarray]] = []
    Executor(station, period=PERIOD, on_tick=on_tick,
             on_measured=lambda now, q: samples.append((now, q))).run(t, base)
    assert len(samples) == 101 and all(q.shape == (6,) for _, q in samples)
    assert np.allclose(samples[50][1], seen, atol=1e-12)
    mid = np.interp(0.5, t, base[:, 0, 0]), np.interp(0.5, t, base[:, 2, 1])
    assert abs(seen[0] - mid[0]) < 10e-6 and abs(seen[5] - mid[1]) < 10e-6


def test_calibration_maps_work_to_actuator(tmp_path: Path) -> None:
    station, ctrl = sim_station(Offset())
    t, base = smooth_plan(0.3, 31)
    Executor(station, period=PERIOD, log_path=tmp_path / "r.jsonl").run(t, base)
    for f in range(3):
        assert ctrl.position(2 * f) == pytest.approx(base[-1, f, 0] + (f + 1) * 1e-3, abs=8e-6)
    cal = next(r for r in read_log(tmp_path / "r.jsonl") if r["type"] == "calibration")
    assert cal["calibration"]["type"] == "Offset"


def test_accepts_a_plan_object() -> None:
    station, _ = sim_station()
    t, base = smooth_plan(0.2, 21)
    plan = SimpleNamespace(samples=SimpleNamespace(t=t, base=base))
    assert Executor(station, period=PERIOD).run(plan).status == "completed"


def _positions(ctrl: SimController) -> list[float]:
    return [ctrl.position(j) for j in range(6)]


@pytest.mark.parametrize("edit, match", [
    (lambda t, b: b.__setitem__((slice(60, 70), 1, 1), 9.5e-3),
     r"finger 2 y at t = 0\.3000 s: position 9\.500000 mm beyond travel 9\.000000 mm"),
    (lambda t, b: b.__setitem__((slice(60, None), 0, 0), 3e-3),
     r"finger 1 x at t = 0\.2950 s: velocity .* exceeds 1 mm/s"),
    (lambda t, b: b.__setitem__((slice(None), 2, 0), b[:, 2, 0] + 20e-6 * (t > 0.5)),
     r"finger 3 x at t = 0\.5000 s: velocity"),
])
def test_validation_refuses_before_motion(edit: object, match: str) -> None:
    station, ctrl = sim_station()
    t, base = smooth_plan()
    edit(t, base)  # type: ignore[operator]
    before = _positions(ctrl)
    with pytest.raises(TrajectoryError, match=match) as info:
        Executor(station, period=PERIOD).run(t, base)
    assert "\n" not in str(info.value)
    ctrl.clock.sleep(0.1)
    assert _positions(ctrl) == before
    assert all(not ctrl.history(j) for j in range(6))


def test_soft_limits_and_acceleration_checked() -> None:
    station, _ = sim_station()
    station.axes[3].stage.set_soft_limits(3, -1e-3, 0.07e-3)
    t, base = smooth_plan()
    with pytest.raises(TrajectoryError, match=r"finger 2 y at t = .* beyond soft limit 0\.07"):
        Executor(station).prepare(t, base)
    station.axes[3].stage.set_soft_limits(3, -9e-3, 9e-3)
    t = np.linspace(0, 1, 101)
    base = np.zeros((101, 3, 2))
    base[50:, 0, 0] = (t[50:] - t[50]) * 0.9e-3  # a velocity step: infinite acceleration
    with pytest.raises(TrajectoryError, match=r"finger 1 x at t = 0\.5000 s: acceleration"):
        Executor(station).prepare(t, base)


@pytest.mark.parametrize("t, base, match", [
    (np.array([0.0]), np.zeros((1, 3, 2)), r"samples\.t"),
    (np.array([0.0, 1.0]), np.zeros((2, 2, 2)), r"samples\.base: shape"),
    (np.array([0.0, 0.0, 1.0]), np.zeros((3, 3, 2)), "strictly increasing"),
    (np.array([0.0, 1.0]), np.full((2, 3, 2), np.nan), "not finite"),
])
def test_bad_arrays_one_line(t: np.ndarray, base: np.ndarray, match: str) -> None:
    station, _ = sim_station()
    with pytest.raises(TrajectoryError, match=match):
        Executor(station).prepare(t, base)


def test_unreferenced_station_refused_before_motion() -> None:
    station, ctrl = sim_station(referenced=False)
    before = _positions(ctrl)
    with pytest.raises(StationError, match=r"finger 1 x .* not referenced"):
        Executor(station, period=PERIOD).run(*smooth_plan(0.2, 21))
    assert _positions(ctrl) == before


@pytest.mark.parametrize("kind", ["mcs-emulator", "mcs2-emulator"])
def test_runs_on_emulators(kind: str, tmp_path: Path) -> None:
    b = make_backend(kind, seed=2, referenced=True)
    try:
        result = Executor(station_on(b), period=PERIOD, log_path=tmp_path / "r.jsonl").run(
            *smooth_plan(0.5, 51))
        assert result.status == "completed"
        assert max(a.max for a in result.tracking) < 10e-6
        assert read_log(tmp_path / "r.jsonl")[-1]["status"] == "completed"
    finally:
        b.close()


def test_station_from_url_sim_and_errors() -> None:
    st = station_from_url("sim", clock=ManualClock())
    assert [a.label for a in st.axes][:2] == ["finger 1 x", "finger 1 y"]
    assert all(a.stage.is_referenced(a.channel) for a in st.axes)
    with pytest.raises(StationError, match="use sim"):
        station_from_url("ftp://x")
    with pytest.raises(StationError, match="needs a port"):
        station_from_url("mcs://127.0.0.1")
    with pytest.raises(StationError, match="cannot connect"):
        station_from_url("mcs2://127.0.0.1:1")
    with pytest.raises(StationError, match="6 channel"):
        station_from_url("sim", channels=[0, 1])
    with pytest.raises(StationError, match="needs a device"):
        station_from_url("mcs+serial://")
    with pytest.raises(StationError, match="baud='fast' must be a whole number from 1 to"):
        station_from_url("mcs+serial:///dev/ttyUSB0?baud=fast")


@pytest.mark.parametrize("baud", ["99999999999999999999", "0", "12000001"])
def test_a_baud_rate_beyond_any_serial_port_is_refused_in_one_line(baud: str) -> None:
    """A rate too large for the port's C long raised OverflowError (a traceback) from
    deep in pyserial; every rate outside 1 to MAX_BAUD is refused before the port opens."""
    pytest.importorskip("serial")
    import os

    master, slave = os.openpty()
    try:
        with pytest.raises(RequestRefused, match=rf"baud={baud!r} must be a whole number "
                                                 rf"from 1 to 12000000") as info:
            station_from_url(f"mcs+serial://{os.ttyname(slave)}?baud={baud}")
        assert "\n" not in str(info.value)
    finally:
        os.close(master)
        os.close(slave)


def test_station_from_url_over_a_serial_port(tmp_path: Path) -> None:
    pytest.importorskip("serial")
    from microdex.station.emulators import McsEmulator
    from microdex.station.emulators.pty_port import PtyPort

    with pytest.raises(StationError, match="cannot open serial://"):
        station_from_url(f"mcs+serial://{tmp_path / 'no-such-port'}")
    ctrl = SimController(6, clock=ManualClock(), referenced=True, seed=2)
    server = McsEmulator(ctrl)
    with PtyPort(server) as port:
        st = station_from_url(f"mcs+serial://{port.path}?baud=9600&keepalive=1",
                              clock=ctrl.clock)
        try:
            result = Executor(st, period=PERIOD, log_path=tmp_path / "r.jsonl").run(
                *smooth_plan(0.3, 31))
        finally:
            st.close()
    server.stop()
    assert result.status == "completed" and max(a.max for a in result.tracking) < 10e-6
    assert server.commands_served > 6 * 31  # every tick went through the terminal
    start = next(r for r in read_log(tmp_path / "r.jsonl") if r.get("kind") == "start")
    assert start["keepalive"] == ["mcs"]  # ?keepalive=1: the :K watchdog was armed


def test_a_period_shorter_than_a_tick_on_the_link_is_refused_before_motion(
        tmp_path: Path) -> None:
    pytest.importorskip("serial")
    from microdex.station.emulators import McsEmulator
    from microdex.station.emulators.pty_port import PtyPort

    ctrl = SimController(6, clock=ManualClock(), referenced=True, seed=2)
    server = McsEmulator(ctrl)
    plan = write_plan(tmp_path / "p.json", *smooth_plan(0.3, 31))
    before = [ctrl.physical_position(ch) for ch in range(6)]
    with PtyPort(server, baud=115200) as port:  # a tick takes 35-70 ms at this speed
        url = f"mcs+serial://{port.path}"
        code, _, err = invoke(str(plan), "--station", url, "--period", "0.01")
        assert code == 2 and err.count("\n") == 1, err
        assert "period 10.0 ms is shorter than a control tick on mcs+serial://" in err
        assert "use a period of 0." in err
        assert [ctrl.physical_position(ch) for ch in range(6)] == before  # nothing moved
        st = station_from_url(url, clock=ctrl.clock)
        try:  # a period the line can carry is accepted
            assert Executor(st, period=0.3).prepare(*smooth_plan(0.3, 31)).t.size == 31
        finally:
            st.close()
    server.stop()


def test_station_rejects_bad_wiring() -> None:
    stage = SimStage(SimController(6, clock=ManualClock()))
    with pytest.raises(StationError, match="two axes"):
        Station([(stage, 0)] * 6)
    with pytest.raises(StationError, match="6 axes"):
        Station([(stage, 0)])


def test_log_parseable_after_a_torn_write(tmp_path: Path) -> None:
    station, _ = sim_station()
    path = tmp_path / "run.jsonl"
    Executor(station, period=PERIOD, log_path=path).run(*smooth_plan(0.2, 21))
    text = path.read_text()
    cut = text[: len(text) - 40]  # a crash in the middle of the last record
    path.write_text(cut)
    records = read_log(path)
    assert records and records[0]["type"] == "header"
    assert records[-1]["type"] != "final"


def test_station_is_a_calibration_finger_stage() -> None:
    station, ctrl = sim_station()
    station.move_finger_to(1, (0.2e-3, -0.1e-3))
    assert ctrl.position(2) == pytest.approx(0.2e-3, abs=8e-6)
    assert ctrl.position(3) == pytest.approx(-0.1e-3, abs=8e-6)
    before = _positions(ctrl)
    with pytest.raises(StationError, match="finger 3 y"):
        station.move_finger_to(2, (0.0, 20e-3))
    assert _positions(ctrl) == before
    pytest.importorskip("microdex.calibration")
    from microdex.calibration import FingerStage

    assert callable(FingerStage.move_finger_to)


def test_a_stalled_loop_holds_the_schedule_instead_of_racing(tmp_path: Path) -> None:
    # 0.3 s without the host at tick 30 of a 1 s plan (peak 157 um/s): racing through the
    # missed ticks would put the plan 47 um ahead of the axes, over the 20 um limit.
    station, ctrl = sim_station()
    clock = ctrl.clock
    assert isinstance(clock, ManualClock)
    stall = 0.3
    ex = Executor(station, period=PERIOD, log_path=tmp_path / "run.jsonl",
                  on_tick=lambda k, now: clock.advance(stall) if k == 30 else None)
    result = ex.run(*smooth_plan(1.0, 201))
    assert result.status == "completed"
    assert result.extras["held_s"] == pytest.approx(stall, abs=PERIOD)
    assert max(a.max for a in result.tracking) < 10e-6
    held = [r for r in read_log(tmp_path / "run.jsonl") if r.get("kind") == "schedule_held"]
    assert len(held) == 1 and held[0]["k"] == 30
    assert held[0]["keepalive_expired"]  # the axes were stopped, then streamed again
    assert any("keep-alive expired" in e for _, e in ctrl.events)


def test_a_stall_at_full_speed_resumes_where_the_axes_went(tmp_path: Path) -> None:
    # 1 mm/s peak and a 60 ms stall inside the keep-alive: the axes ran on towards their
    # look-ahead targets, so holding the schedule at the stalled tick would leave the plan
    # tens of um behind them; it resumes at the plan tick nearest the measured axes
    station, ctrl = sim_station()
    clock = ctrl.clock
    assert isinstance(clock, ManualClock)
    ex = Executor(station, period=PERIOD, keepalive=0.5, log_path=tmp_path / "run.jsonl",
                  on_tick=lambda k, now: clock.advance(0.06) if k == 50 else None)
    result = ex.run(*smooth_plan(1.0, 201, amplitude=620e-6))
    assert result.status == "completed"  # within the 20 um following error throughout
    (held,) = [r for r in read_log(tmp_path / "run.jsonl") if r.get("kind") == "schedule_held"]
    assert held["k"] == 50 and held["resume_k"] > 50 and not held["keepalive_expired"]
    assert 0 <= result.extras["held_s"] < 0.06


def test_system_exit_in_a_tick_stops_every_axis_and_completes_the_log(tmp_path: Path) -> None:
    station, ctrl = sim_station()
    t, base = smooth_plan()

    def leave(k: int, _now: float) -> None:
        if k == 40:
            raise SystemExit(3)

    ex = Executor(station, period=PERIOD, on_tick=leave, log_path=tmp_path / "run.jsonl")
    with pytest.raises(SystemExit):
        ex.run(t, base)
    assert all(not ctrl.state(c).moving for c in range(6))
    assert all(any(why == "stop" for _, why in ctrl.history(c)) for c in range(6))
    final = read_log(tmp_path / "run.jsonl")[-1]
    assert final["type"] == "final" and final["status"] == "fault"
    assert "SystemExit" in final["error"]


def test_the_loop_bounds_follow_from_the_plan() -> None:
    """n ticks = ceil(duration / period) + 1 (the last on the plan's end); the watchdog
    outlives a run that beats twice a tick: (2 n + 2) silent gaps at most."""
    from microdex.station.schedule import tick_count, watchdog_lifetime

    assert tick_count(1.0, 0.01) == 101
    assert tick_count(0.995, 0.01) == 101  # ceil(99.5) + 1
    assert tick_count(1.0 + 1e-12, 0.01) == 101  # rounding noise adds no tick
    assert watchdog_lifetime(101, 0.25) == pytest.approx(204 * 0.25)


def test_a_stalling_host_loop_resumes_in_feedforward_without_a_following_error(
        tmp_path: Path, examples_dir) -> None:
    """Every 40th wait of the loop overruns by 25 ms (2.5 periods): each stall is held
    (`schedule_held`) and the paper plan still completes. After a stall the axes' speed is
    not the last speed limit sent; ramping from it had finger 2 x 21 µm behind at 0.93 s."""
    from microdex.io import load_scene
    from microdex.planning import plan

    clock = StallingClock()
    station = station_from_url("sim", clock=clock, seed=0)
    log = tmp_path / "run.jsonl"
    result = Executor(station, period=PERIOD, log_path=log).run(
        plan(load_scene(examples_dir / "paper_220um.toml")))
    assert result.status == "completed", result.error
    holds = [r for r in read_log(log) if r.get("kind") == "schedule_held"]
    assert len(holds) >= 5 and clock.stalls >= len(holds)


@pytest.mark.parametrize(("option", "value"), [
    ("following_error", float("nan")), ("following_error", 0.0), ("following_error", -1e-6),
    ("keepalive", float("nan")), ("keepalive", 0.0), ("keepalive", float("inf")),
    ("watchdog_timeout", float("nan")), ("watchdog_timeout", -1.0),
    ("settle_timeout", float("nan")), ("settle_timeout", 0.0)])
def test_a_safety_bound_that_cannot_hold_is_refused(option: str, value: float) -> None:
    """A NaN following error never tripped (|e| > nan is false) and a NaN watchdog timeout
    killed the watchdog thread as it started: both runs went on unguarded; a keep-alive
    of 0 s switched the controller's keep-alive off. Refused in one line, nothing moved."""
    stage = SimStage(channels=range(6), clock=ManualClock(), referenced=True)
    station = Station([(stage, c) for c in range(6)])
    unit = "m" if option == "following_error" else "s"
    with pytest.raises(RequestRefused, match=rf"^{option} {value!r} {unit} must be positive "
                                             r"and finite$") as info:
        Executor(station, **{option: value})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("url", "words"), [
    ("mcs://127.0.0.1:1?keepalive=yes", r"keepalive='yes' must be 1, true, 0 or false"),
    ("mcs://127.0.0.1:1?keepalive", r"keepalive='' must be 1, true, 0 or false"),
    ("mcs://127.0.0.1:1?keepAlive=1", r"unknown option 'keepAlive': mcs:// takes keepalive"),
    ("mcs2://127.0.0.1:1?keepalive=1", r"unknown option 'keepalive': mcs2:// takes none"),
    ("mcs://127.0.0.1:1?baud=9600", r"unknown option 'baud': mcs:// takes keepalive"),
])
def test_a_url_option_it_would_ignore_is_refused_before_connecting(url: str,
                                                                   words: str) -> None:
    """A misspelt or inapplicable option was dropped without a word: `?keepalive=yes`, or
    `?keepalive=1` on the MCS2 (which has none), ran with no keep-alive armed while the
    operator counted on it to stop the axes of a host that dies."""
    with pytest.raises(RequestRefused, match=words) as info:
        station_from_url(url)  # nothing listens on port 1: the refusal comes first
    assert "\n" not in str(info.value)
