"""Progress of `run` and `calibrate` (microdex.cli.progress): plain lines with --progress,
nothing without a terminal, the one error line last; the control loop never waits for it."""

from __future__ import annotations

import io
import re
import threading
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from station_contract import smooth_plan
from test_station_command import inject_after_start, write_plan
from typer.testing import CliRunner

from microdex.cli.app import app
from microdex.cli.progress import RunProgress
from microdex.planning import Plan
from microdex.station import Fault, ManualClock, SimController, read_log, station_from_url
from microdex.station.emulators import McsEmulator
from microdex.station.executor import Executor

PHASE = re.compile(r"phase (\d+)/(\d+) (\w+): plan time ([\d.]+) s of ([\d.]+) s \((\d+)%\), "
                   r"elapsed [\d.]+ s")


def invoke(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.stdout, res.stderr


def test_run_progress_prints_each_phase_in_order(paper_220_plan: Plan, tmp_path: Path) -> None:
    path = tmp_path / "p220.json"
    paper_220_plan.save(path)  # type: ignore[attr-defined]
    code, out, err = invoke("run", str(path), "--seed", "1", "--progress")
    assert code == 0, err
    lines = err.splitlines()
    found = [PHASE.fullmatch(line) for line in lines]
    assert all(found), lines
    phases = paper_220_plan.phases
    assert [m[3] for m in found if m] == [p.name for p in phases]
    assert [int(m[1]) for m in found if m] == list(range(1, len(phases) + 1))
    assert {int(m[2]) for m in found if m} == {len(phases)}
    end = float(paper_220_plan.samples.t[-1])
    for m, p in zip(found, phases, strict=True):
        assert m is not None
        assert float(m[4]) == pytest.approx(p.t_start, abs=1e-3)
        assert float(m[5]) == pytest.approx(end, abs=1e-3)
        assert int(m[6]) == round(100 * p.t_start / end)
    assert "simulated object: success" in out


def test_run_without_a_terminal_shows_nothing(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "p.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    code, out, err = invoke("run", str(plan))
    assert code == 0 and err == "" and "completed" in out
    code, out, err = invoke("run", str(plan), "--progress")
    assert code == 0 and err.splitlines()[0].startswith("phase 1/1 trajectory: plan time 0.000")
    assert len(err.splitlines()) == 1
    code, _, err = invoke("run", str(tmp_path / "missing.json"), "--progress")
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1


def test_calibrate_progress_prints_each_finger(tmp_path: Path) -> None:
    code, out, err = invoke("calibrate", "--grid", "3x3", "-o", str(tmp_path / "c.json"),
                            "--progress")
    assert code == 0, err
    lines = err.splitlines()
    assert len(lines) == 3
    for i, line in enumerate(lines):
        assert re.fullmatch(rf"finger {i + 1}/3: 9/9 points in [\d.]+ s", line), line
    code, out, err = invoke("calibrate", "--grid", "3x3", "-o", str(tmp_path / "d.json"))
    assert code == 0 and err == "" and "wrote" in out


def test_fault_mid_run_with_progress_ends_with_the_one_error_line(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "long.json", *smooth_plan(1.0, 101, amplitude=20e-6))
    ctrl = SimController(6, referenced=True, seed=4)  # real clock, like the CLI
    log = tmp_path / "run.jsonl"
    with McsEmulator(ctrl) as emu:
        injector = threading.Thread(target=inject_after_start, args=(
            ctrl, log, Fault("stall", at=0.3, channel=3)))
        injector.start()
        code, out, err = invoke("run", str(plan), "--station",
                                f"mcs://127.0.0.1:{emu.port}?keepalive=1", "--log", str(log),
                                "--progress")
        injector.join()
    assert code == 1, (out, err)
    lines = err.splitlines()
    assert lines[0].startswith("phase 1/1 trajectory: ")
    assert lines[-1].startswith("error: ") and "finger 2 y" in lines[-1]
    assert sum(line.startswith("error") for line in lines) == 1
    assert all(line.startswith("phase ") for line in lines[:-1])
    assert read_log(log)[-1]["status"] == "fault"


class _GatedFile(io.StringIO):
    """A terminal whose writes wait while `gate` is closed, noting the writing thread."""

    def __init__(self) -> None:
        super().__init__()
        self.gate = threading.Event()
        self.gate.set()
        self.writers: set[str] = set()

    def write(self, s: str) -> int:
        self.writers.add(threading.current_thread().name)
        self.gate.wait()
        return super().write(s)


PHASES = [("approach", 0.0, 0.1), ("grasp", 0.1, 0.1), ("rotate", 0.1, 0.25),
          ("retract", 0.25, 0.3)]


def _run(progress: RunProgress | None, log: Path) -> tuple[int, list[float], int]:
    """A 0.3 s plan on the simulated station in simulated time, with `progress` (if any)
    counted: (ticks, the clock times of every measurement, calls of on_progress)."""
    calls = [0]

    def counted(tau: float) -> None:
        calls[0] += 1
        assert progress is not None
        progress.update(tau)

    st = station_from_url("sim", clock=ManualClock(), seed=3)
    ex = Executor(st, log_path=log, on_progress=None if progress is None else counted)
    result = ex.run(ex.prepare(*smooth_plan(0.3, 31, amplitude=20e-6)))
    times = [float(r["t"]) for r in read_log(log) if r["type"] == "measured"]
    return result.ticks, times, calls[0]


def test_progress_never_delays_the_control_loop(tmp_path: Path) -> None:
    ticks, base_times, _ = _run(None, tmp_path / "none.jsonl")
    plain_out = io.StringIO()
    plain = RunProgress(PHASES, 0.3, "plain", stream=plain_out)
    with plain:
        ran_ticks, times, calls = _run(plain, tmp_path / "plain.jsonl")
    # once a tick, a counter update; the plain lines once a phase, in order
    assert calls == ran_ticks == ticks == 31
    assert [line.split(":")[0] for line in plain_out.getvalue().splitlines()] == [
        f"phase {i + 1}/4 {p[0]}" for i, p in enumerate(PHASES)]
    assert times == base_times

    # the live display draws on its own thread: with its terminal blocked for the whole
    # run, the run still ends, exactly as without progress, and the loop wrote nothing
    term = _GatedFile()
    live = RunProgress(PHASES, 0.3, "live", console=Console(file=term, force_terminal=True))
    ran: list[tuple[int, list[float], int]] = []
    with live:
        term.gate.clear()
        worker = threading.Thread(target=lambda: ran.append(_run(live, tmp_path / "l.jsonl")),
                                  name="loop")
        worker.start()
        worker.join(timeout=120)
        ended_while_blocked = not worker.is_alive()
        term.gate.set()
        worker.join()
    assert ended_while_blocked and "loop" not in term.writers
    ran_ticks, times, calls = ran[0]
    assert calls == ran_ticks == ticks and times == base_times
    assert live.tau == pytest.approx(0.3)
    assert "phase 4/4 retract" in term.getvalue() and "100%" in term.getvalue()


def test_phase_at_follows_the_phase_starts() -> None:
    shown = RunProgress(PHASES, 0.3, "off")
    assert [shown.phase_at(t) for t in (0.0, 0.0999, 0.1, 0.2, 0.25, 0.3)] == [0, 0, 2, 2, 3, 3]
    assert np.isclose(shown._percent(0.15), 50.0)


def test_a_streamed_run_reports_the_frame_being_played(tmp_path: Path) -> None:
    from test_station_stream import RATE, Rig

    rig = Rig()
    taus: list[float] = []
    try:
        ex = rig.executor(log=tmp_path / "s.jsonl")
        ex.on_progress = taus.append
        result = ex.run(*smooth_plan(0.5, 51, amplitude=20e-6))
    finally:
        rig.close()
    assert result.status == "completed"
    played = [r["k"] for r in read_log(tmp_path / "s.jsonl")
              if r["type"] == "measured" and not r.get("final")]
    assert taus == pytest.approx([k / RATE for k in played])  # once a poll, its frame's time
    assert taus == sorted(taus) and taus[-1] == pytest.approx(0.5)  # frame 250 of 251


def test_calibration_live_display_counts_fingers_and_points() -> None:
    from microdex.calibration.procedure import calibrate_station
    from microdex.calibration.synthetic_rig import SyntheticRig
    from microdex.cli.progress import CalibrationProgress

    rig = SyntheticRig(seed=1)
    grids = rig.grids((2, 3))
    seen: list[tuple[int, int, int]] = []
    term = io.StringIO()
    shown = CalibrationProgress(len(grids), "live",
                                console=Console(file=term, force_terminal=True, width=100))

    def told(finger: int, done: int, total: int) -> None:
        seen.append((finger, done, total))
        shown.update(finger, done, total)

    with shown:
        calibrate_station(rig, rig.camera, grids, rig.camera_model, park=rig.park_actuator,
                          on_point=told)
    assert seen == [(f, k, 6) for f in range(3) for k in range(1, 7)]
    assert "finger 3/3" in term.getvalue() and "6/6" in term.getvalue()
