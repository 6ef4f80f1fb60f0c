"""`microdex run`: exit 0 on success, 1 on a run fault, 2 on bad input; one-line errors."""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import typer
from station_contract import smooth_plan
from typer.testing import CliRunner

from microdex.cli.run import run
from microdex.station import Fault, SimController, read_log
from microdex.station.emulators import McsEmulator

app = typer.Typer()
app.command()(run)
app.command("noop")(lambda: None)  # keeps `run` a named sub-command, as in the real CLI


def write_plan(path: Path, t: np.ndarray, base: np.ndarray, fmt: str = "microdex.plan") -> Path:
    path.write_text(json.dumps({"format": fmt, "samples": {"t": t.tolist(),
                                                           "base": base.tolist()}}))
    return path


def invoke(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(app, ["run", *args])
    return res.exit_code, res.stdout, res.stderr


@pytest.fixture
def plan(tmp_path: Path) -> Path:
    return write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))


def test_run_on_sim_prints_tracking(plan: Path, tmp_path: Path) -> None:
    code, out, err = invoke(str(plan), "--log", str(tmp_path / "run.jsonl"))
    assert code == 0, err
    assert out.count("tracking RMS") == 6
    assert read_log(tmp_path / "run.jsonl")[-1]["status"] == "completed"


def test_dry_run_moves_nothing(tmp_path: Path) -> None:
    """Against an emulated controller (it only asserted the printout on the simulated
    station, which it could not look at): no channel is given a target or moves, though
    the plan starts 40 µm away, where a run would pre-position every axis."""
    t, base = smooth_plan(0.3, 31, amplitude=20e-6)
    plan = write_plan(tmp_path / "plan.json", t, base + 40e-6)
    ctrl = SimController(6, referenced=True, seed=2)
    server = McsEmulator(ctrl).start()
    try:
        before = [ctrl.state(ch) for ch in range(6)]
        code, out, err = invoke(str(plan), "--dry-run", "--station",
                                f"mcs://127.0.0.1:{server.port}", "--period", "0.05")
        after = [ctrl.state(ch) for ch in range(6)]
    finally:
        server.stop()
    assert code == 0 and "plan valid" in out, err
    assert [s.target for s in after] == [s.target for s in before]
    assert not any(s.moving for s in after)
    assert [s.position for s in after] == pytest.approx([s.position for s in before],
                                                        abs=1e-9)


def test_bad_input_exits_2(tmp_path: Path) -> None:
    t, base = smooth_plan(0.3, 31, amplitude=20e-6)
    code, _, err = invoke(str(write_plan(tmp_path / "a.json", t, base, fmt="other")))
    assert code == 2 and "plan.format" in err and err.count("\n") == 1
    far = base.copy()
    far[:, 1, 0] += 10e-3
    code, _, err = invoke(str(write_plan(tmp_path / "b.json", t, far)), "--dry-run")
    assert code == 2 and "finger 2 x at t = 0.0000 s" in err and err.count("\n") == 1
    code, _, err = invoke(str(tmp_path / "missing.json"))
    assert code == 2 and "cannot read" in err
    (tmp_path / "c.json").write_text("{not json")
    assert invoke(str(tmp_path / "c.json"))[0] == 2


def test_unreachable_station_exits_1(plan: Path) -> None:
    code, _, err = invoke(str(plan), "--station", "mcs2://127.0.0.1:1")
    assert code == 1 and "cannot connect" in err and err.count("\n") == 1


def inject_after_start(ctrl: SimController, log: Path, fault: Fault) -> None:
    """Inject `fault` `fault.at` s after the run log records the start of streaming."""
    deadline = time.perf_counter() + 30.0
    while time.perf_counter() < deadline:
        if log.exists() and '"kind": "start"' in log.read_text(encoding="utf-8"):
            ctrl.inject(dataclasses.replace(fault, at=time.perf_counter() + fault.at))
            return
        time.sleep(0.005)
    raise AssertionError("the run never started streaming")


@pytest.mark.parametrize("kind,words", [("fail_move", "command not processable"),
                                        ("stall", "finger 2 y"),
                                        ("disconnect", "lost connection")])
def test_fault_during_run_exits_1_after_stopping(tmp_path: Path, kind: str, words: str) -> None:
    plan = write_plan(tmp_path / "long.json", *smooth_plan(1.0, 101, amplitude=20e-6))
    ctrl = SimController(6, referenced=True, seed=4)  # real clock, like the CLI
    log = tmp_path / "run.jsonl"
    with McsEmulator(ctrl) as emu:
        # the fault lands 0.3 s into the 1 s stream, however long start-up took
        injector = threading.Thread(target=inject_after_start, args=(
            ctrl, log, Fault(kind, at=0.3, channel=None if kind == "disconnect" else 3)))
        injector.start()
        code, out, err = invoke(str(plan), "--station", f"mcs://127.0.0.1:{emu.port}?keepalive=1",
                                "--log", str(log))
        injector.join()
        time.sleep(0.2)  # a lost link leaves the stop to the controller's keep-alive (0.1 s)
    assert code == 1, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1
    assert words in err
    records = read_log(tmp_path / "run.jsonl")
    assert sum(r["type"] == "command" for r in records) > 10
    assert not any(ctrl.state(ch).moving for ch in range(6))
    assert records[-1]["status"] == "fault"


def test_stall_before_streaming_names_the_axis(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "p.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    ctrl = SimController(6, referenced=True, seed=4)
    with McsEmulator(ctrl) as emu:
        ctrl.inject(Fault("stall", at=time.perf_counter(), channel=3))
        code, _, err = invoke(str(plan), "--station", f"mcs://127.0.0.1:{emu.port}")
    assert code == 1 and err.count("\n") == 1
    assert "finger 2 y (pre-positioning): " in err and "stopped before the target" in err
    assert not any(ctrl.state(ch).moving for ch in range(6))


def test_calibration_file_used_and_logged(plan: Path, tmp_path: Path) -> None:
    calibration = pytest.importorskip("microdex.calibration")
    from microdex.vision.camera_model import CameraModel

    cam = CameraModel()
    h = np.asarray(cam.work_to_image_matrix, dtype=float)  # actuator frame = work frame
    cal = calibration.Calibration(cam, tuple(calibration.FingerCalibration(h) for _ in range(3)),
                                  date="2026-01-01T00:00:00Z")
    from microdex.io import save_calibration

    path = save_calibration(cal, tmp_path / "cal.json")
    code, _, err = invoke(str(plan), "--calibration", str(path), "--log", str(tmp_path / "r.jsonl"))
    assert code == 0, err
    logged = next(r for r in read_log(tmp_path / "r.jsonl") if r["type"] == "calibration")
    assert logged["calibration"]["type"] == "Calibration"
    (tmp_path / "bad.json").write_text("{}")
    code, _, err = invoke(str(plan), "--calibration", str(tmp_path / "bad.json"))
    assert code == 2 and err.count("\n") == 1


def test_paper_220_on_the_simulated_station(paper_220_plan: object, tmp_path: Path) -> None:
    # simulated time by default: the run is exact and repeatable, whatever the host does
    path = tmp_path / "p220.json"
    paper_220_plan.save(path)  # type: ignore[attr-defined]
    runs = [invoke(str(path), "--seed", "1") for _ in range(2)]
    assert runs[0] == runs[1]
    code, out, err = runs[0]
    assert code == 0, err
    assert out.count("tracking RMS") == 6
    assert "simulated object: success" in out
    error_um = float(out.split("pose error ")[1].split(" µm")[0])
    assert error_um < 5.0


@pytest.mark.parametrize("given", ["plan", "calibration", "closed loop's plan", "hard link"])
def test_a_run_log_on_an_input_file_is_refused_before_it_overwrites_it(
        given: str, plan: Path, tmp_path: Path) -> None:
    """`--log plan.json` (or the calibration file, or a link to either) used to run and
    leave the run log where the plan or the calibration was."""
    calibration = pytest.importorskip("microdex.calibration")
    from microdex.io import save_calibration
    from microdex.vision.camera_model import CameraModel

    cam = CameraModel()
    h = np.asarray(cam.work_to_image_matrix, dtype=float)
    cal = save_calibration(calibration.Calibration(
        cam, tuple(calibration.FingerCalibration(h) for _ in range(3)),
        date="2026-01-01T00:00:00Z"), tmp_path / "cal.json")
    args = [str(plan)]
    target = plan
    if given == "calibration":
        args += ["--calibration", str(cal)]
        target = cal
    elif given == "closed loop's plan":
        args += ["--closed-loop"]
    elif given == "hard link":
        target = tmp_path / "also-plan.json"
        target.hardlink_to(plan)
    kept = target.read_bytes()
    code, out, err = invoke(*args, "--log", str(target))
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and err.startswith("error: --log") and "destroy" in err, err
    assert target.read_bytes() == kept


def _unwritable_log(kind: str, tmp_path: Path) -> str:
    import os

    if kind == "folder":
        (tmp_path / "logs").mkdir()
        return str(tmp_path / "logs")
    if kind == "pipe":
        os.mkfifo(tmp_path / "pipe")
        return str(tmp_path / "pipe")
    if kind == "link to a kernel file":
        (tmp_path / "mem.jsonl").symlink_to("/proc/self/mem")
        return str(tmp_path / "mem.jsonl")
    if kind == "link to a new kernel file":  # dangling: the log would be made there
        (tmp_path / "new.jsonl").symlink_to("/proc/new-run.jsonl")
        return str(tmp_path / "new.jsonl")
    if kind == "link into a file":  # dangling: its folder would be a file
        (tmp_path / "plain.txt").write_text("a file")
        (tmp_path / "run.jsonl").symlink_to(tmp_path / "plain.txt" / "run.jsonl")
        return str(tmp_path / "run.jsonl")
    return kind


@pytest.mark.parametrize("kind", ["/proc/self/mem", "/proc/version", "/proc/new-run.jsonl",
                                  "/sys/kernel/new-run.jsonl", "/dev/full", "folder", "pipe",
                                  "link to a kernel file", "link to a new kernel file",
                                  "link into a file"])
def test_a_run_log_that_cannot_be_a_file_is_refused_before_the_station_is_reached(
        kind: str, plan: Path, tmp_path: Path) -> None:
    """A kernel file (/proc/self/mem: a regular file to stat, whose first write fails with
    EIO) ran up to the log's first record and exited 1, a run fault; a folder, a device or
    a pipe was refused only once the station was connected. All are bad input: exit 2 in
    one line naming --log and the path, and the controller never reached."""
    if kind.startswith(("/proc", "/sys")) and not Path(kind).parent.is_dir():
        pytest.skip(f"no {Path(kind).parent} here")
    log = _unwritable_log(kind, tmp_path)
    ctrl = SimController(6, referenced=True, seed=4)
    with McsEmulator(ctrl) as emu:
        code, out, err = invoke(str(plan), "--station", f"mcs://127.0.0.1:{emu.port}",
                                "--log", log)
        served = emu.commands_served
    assert code == 2, (out, err)
    assert err.startswith("error: --log: ") and log in err, err
    assert err.count("\n") == 1 and "cannot be written" in err, err
    assert served == 0
