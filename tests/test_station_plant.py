"""The closed loop on stages (issue 13): `StationPlant` drives the MCS2 emulator through the
safe executor and sees the object through the digital twin's camera.

Truth: the emulated controller's own channel positions (independent of the plant's
bookkeeping), the task's target pose, and the simulated station's run on the same seed.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from station_contract import Backend, make_backend, station_on
from typer.testing import CliRunner

from microdex import load_scene
from microdex.cli import app
from microdex.io.runlog import RunLog
from microdex.planning import Plan, plan
from microdex.sim.adapter import task_target
from microdex.station import Fault, read_log
from microdex.station.closed_loop import ClosedLoopOutcome, ClosedLoopRun
from microdex.station.station_plant import StationPlant

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = load_scene(EXAMPLES / "paper_220um.toml")
SEED = 3
STOP_AT = 7.2  # s of plan time: inside a move of 1.5 s (6.72-8.19 s, the re-planned regrasp)


@pytest.fixture(scope="module")
def nominal() -> Plan:
    return plan(SCENE)


@pytest.fixture()
def emulator() -> Iterator[Backend]:
    b = make_backend("mcs2-emulator", seed=SEED, referenced=True)
    try:
        yield b
    finally:
        b.close()


@pytest.fixture(scope="module")
def both(nominal: Plan, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[tuple[ClosedLoopOutcome, ClosedLoopOutcome, ClosedLoopRun, Backend]]:
    b = make_backend("mcs2-emulator", seed=SEED, referenced=True)
    try:
        log = tmp_path_factory.mktemp("plant") / "run.jsonl"
        loop = ClosedLoopRun(nominal, log, SEED, station=station_on(b))
        on_stages = loop.run()
        yield on_stages, ClosedLoopRun(nominal, None, SEED).run(), loop, b
    finally:
        b.close()


def _pose_error(out: ClosedLoopOutcome) -> tuple[float, float]:
    assert out.trace is not None
    target = task_target(SCENE)
    x, y, th = out.trace.obj_pose[-1]
    return math.hypot(x - target.x, y - target.y), abs(math.degrees(th - target.theta))


def test_closed_loop_on_the_emulator_ends_at_the_target(both) -> None:  # type: ignore[no-untyped-def]
    on_stages, _, loop, _ = both
    assert on_stages.status == "ok", on_stages.reason
    assert on_stages.trace is not None and on_stages.trace.outcome.success
    dxy, dth = _pose_error(on_stages)
    assert dxy < 2e-6 and dth < 0.5, (dxy, dth)
    records = [json.loads(ln) for ln in loop.runlog.path.read_text().splitlines()]
    assert records[1]["station"] == "mcs2-emulator"
    assert records[-1]["type"] == "final" and records[-1]["status"] == "ok"


def test_the_stages_went_where_the_supervisor_commanded(both) -> None:  # type: ignore[no-untyped-def]
    _, _, loop, b = both
    plant = loop.plant
    assert isinstance(plant, StationPlant)
    last = plant.position()  # W = actuator frame (no calibration on this station)
    at = np.array([[b.controller.position(2 * f + d) for d in (0, 1)] for f in range(3)])
    assert np.max(np.abs(at - last)) < 1e-6
    t, base = plant.measured()
    tc, bc = plant.commanded()
    # the stages' readings every control period (10 ms) or camera frame (33 ms) throughout
    assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 0.1
    assert t[0] == pytest.approx(tc[0]) and t[-1] == pytest.approx(tc[-1])
    for f in range(3):  # the readings follow the commanded bases within the following error
        for d in (0, 1):
            assert np.max(np.abs(np.interp(t, tc, bc[:, f, d]) - base[:, f, d])) < 20e-6


def test_the_same_decisions_as_on_the_simulated_station(both) -> None:  # type: ignore[no-untyped-def]
    on_stages, in_sim, _, _ = both
    assert in_sim.status == "ok"
    kinds = Counter(r["kind"] for r in on_stages.run.log)
    sim_kinds = Counter(r["kind"] for r in in_sim.run.log)
    assert set(kinds) == set(sim_kinds)
    for kind, n in sim_kinds.items():  # a squeeze step or a frame more or less: noise
        assert abs(kinds[kind] - n) <= max(2, 0.1 * n), (kind, kinds[kind], n)
    assert on_stages.corrections == in_sim.corrections
    assert abs(on_stages.duration - in_sim.duration) < 0.05 * in_sim.duration
    for a, b in zip(_pose_error(on_stages), _pose_error(in_sim), strict=True):
        assert abs(a - b) < max(1e-6, 0.5 * b) or a < 1e-6


def test_a_controller_fault_mid_run_stops_every_axis(nominal: Plan, emulator: Backend,
                                                     tmp_path: Path) -> None:
    ctrl = emulator.controller
    assert ctrl is not None
    fault_at = emulator.clock.now() + 4.0  # the run lasts 11 s of plan time
    ctrl.inject(Fault("stall", at=fault_at, channel=2))
    log = tmp_path / "run.jsonl"
    loop = ClosedLoopRun(nominal, log, SEED, station=station_on(emulator))
    out = loop.run()  # the supervisor stops on the station's fault
    assert out.run.stopped is not None and "\n" not in out.run.stopped
    assert "finger 2 x" in out.run.stopped and out.status == "fault"
    ctrl.clock.sleep(0.5)
    assert all(ctrl.physical_velocity(ch) == 0.0 for ch in range(6))
    assert not any(ctrl.state(ch).moving for ch in range(6))
    records = [json.loads(ln) for ln in log.read_text().splitlines()]
    final = records[-1]
    assert final["type"] == "final" and final["status"] == "fault"
    assert "finger 2 x" in final["error"]
    assert fault_at - 1.0 < final["t"] < fault_at + 1.0 and final["frames"] > 0
    assert records[-2]["kind"] == "stop"


def test_an_operator_stop_before_the_first_move_moves_nothing(nominal: Plan,
                                                              emulator: Backend) -> None:
    ctrl = emulator.controller
    assert ctrl is not None
    before = [ctrl.position(ch) for ch in range(6)]
    loop = ClosedLoopRun(nominal, None, SEED, station=station_on(emulator))
    loop.stop()
    out = loop.run()
    assert out.run.stopped == "stopped by operator" and out.trace is None
    assert out.status == "fault" and out.frames == 0
    assert [ctrl.position(ch) for ch in range(6)] == before


def _plan_file(tmp_path: Path) -> Path:
    plan_file = tmp_path / "p.json"
    r = CliRunner().invoke(app, ["plan", str(EXAMPLES / "paper_220um.toml"), "-o",
                                 str(plan_file)])
    assert r.exit_code == 0
    return plan_file


def test_cli_refuses_stages_without_a_camera(tmp_path: Path) -> None:
    plan_file = _plan_file(tmp_path)
    runner = CliRunner()
    for extra, needle in (([], "not given"), (["--camera", "opencv:0"], "opencv:0")):
        r = runner.invoke(app, ["run", str(plan_file), "--closed-loop", "--station",
                                "mcs2://127.0.0.1:1", *extra])
        assert r.exit_code == 2, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: --camera") and needle in lines[0]
    r = runner.invoke(app, ["run", str(plan_file), "--closed-loop", "--camera", "twin"])
    assert r.exit_code == 2 and "simulated station has its own camera" in r.stderr
    r = runner.invoke(app, ["run", str(plan_file), "--camera", "twin"])
    assert r.exit_code == 2 and "needs --closed-loop" in r.stderr


def test_cli_unreachable_stages_end_in_one_line_and_a_final_record(tmp_path: Path) -> None:
    plan_file = _plan_file(tmp_path)
    log = tmp_path / "run.jsonl"
    r = CliRunner().invoke(app, ["run", str(plan_file), "--closed-loop", "--station",
                                 "mcs2://127.0.0.1:1", "--camera", "twin", "--log", str(log)])
    assert r.exit_code != 0
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error:")
    records = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"


def test_an_operator_stop_mid_move_stops_the_stages_at_once(nominal: Plan,
                                                            emulator: Backend) -> None:
    """A stop asked while a move plays (here from the twin's tick past STOP_AT s of plan
    time, inside a move of 1.5 s) stops that move by its executor's emergency stop: the run
    ends within a tick of the request, not at the move's end, every axis still."""
    ctrl = emulator.controller
    assert ctrl is not None
    loop = ClosedLoopRun(nominal, None, SEED, station=station_on(emulator))
    plant = loop.plant
    assert isinstance(plant, StationPlant)
    record = plant.twin.record
    asked: list[float] = []

    def record_then_stop(t: float, q: np.ndarray) -> None:
        record(t, q)
        if t > STOP_AT and not asked:
            asked.append(t)
            loop.stop()

    plant.twin.record = record_then_stop  # type: ignore[method-assign]
    out = loop.run()
    assert asked and out.run.stopped == "stopped by operator" and out.status == "fault"
    t_played, _ = plant.measured()
    assert t_played[-1] < asked[0] + 0.05  # a move of seconds cut within its ticks
    ctrl.clock.sleep(0.5)
    assert not any(ctrl.state(ch).moving for ch in range(6))
    assert all(ctrl.physical_velocity(ch) == 0.0 for ch in range(6))


def test_a_signal_between_two_moves_stops_every_axis(nominal: Plan, emulator: Backend,
                                                     tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A SIGTERM while the supervisor looks or plans (its run log's record of a frame's
    measurement), after moves were played: the stages held where the last move left them,
    never told to stop, as the plant stops only on a failure of its own moves and frames."""
    import signal

    from microdex.station.signals import StopSignal, StopSignals

    ctrl = emulator.controller
    assert ctrl is not None
    log = tmp_path / "run.jsonl"
    loop = ClosedLoopRun(nominal, log, SEED, station=station_on(emulator))
    signalled: list[float] = []

    class SignallingLog(RunLog):  # the run opens its log: a real one, signalling once
        def write(self, record_type: str, /, *, sync: bool = False, **fields: Any) -> None:
            super().write(record_type, sync=sync, **fields)
            if fields.get("kind") == "measure" and loop.plant.frames >= 2 and not signalled:
                signalled.append(ctrl.clock.now())
                signal.raise_signal(signal.SIGTERM)

    monkeypatch.setattr("microdex.station.closed_loop.RunLog", SignallingLog)
    with StopSignals(), pytest.raises(StopSignal, match="SIGTERM"):
        loop.run()
    assert signalled
    told = [ch for ch in range(6)
            if any(why == "stop" and when >= signalled[0] for when, why in ctrl.history(ch))]
    assert told == list(range(6)), "the stages were left holding, not stopped"
    final = read_log(log)[-1]
    assert final["type"] == "final" and final["status"] == "fault"
