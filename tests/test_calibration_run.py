"""calibrate → plan → run --calibration on the simulated station, end to end (the tutorial's
commands): the file's actuator frame is the station's, a plan too fast for the calibrated
axes is refused with advice that works, and then the object ends at the target."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from microdex.calibration import (
    Calibration,
    FingerCalibration,
    SyntheticRig,
    Workspace,
    stage_mapping,
)
from microdex.calibration.axis_gain import axis_speed_gain
from microdex.cli import app
from microdex.io.runlog import read_log
from microdex.station import ManualClock, TrajectoryError, station_from_url
from microdex.station.executor import Executor
from microdex.vision.camera_model import homogeneous_apply

runner = CliRunner()


def _cli(*args: str, code: int = 0) -> tuple[str, str]:
    r = runner.invoke(app, list(args))
    assert r.exit_code == code, (args, r.stdout, r.stderr)
    return r.stdout, r.stderr


def test_calibrated_run_ends_at_the_target(tmp_path: Path, examples_dir: Path) -> None:
    cal, plan, log = tmp_path / "calib.json", tmp_path / "plan.json", tmp_path / "run.jsonl"
    out, _ = _cli("calibrate", "--camera", "synthetic", "--grid", "5x5", "-o", str(cal))
    g = re.search(r"stage axes move up to ([\d.]+) x .* plan with stages\.velocity = "
                  r"\"([\d.]+) mm/s\" or less", out)
    assert g is not None, out
    example = examples_dir / "paper_220um.toml"
    _cli("plan", str(example), "-o", str(plan))
    run = ("run", str(plan), "--station", "sim", "--calibration", str(cal))
    # timed at 1 mm/s per work-frame axis, the plan needs more on a turned and scaled stage
    # axis: refused before any motion, one line saying which axis, how much, what to change
    _, err = _cli(*run, code=2)
    assert len(err.strip().splitlines()) == 1, err
    m = re.search(r"velocity [\d.]+ mm/s exceeds 1 mm/s \(worst finger (\d) ([xy]), "
                  r"([\d.]+) % over: .* plan with stages\.velocity = \"([\d.]+) mm/s\"\)$",
                  err.strip())
    assert m is not None, err
    assert 0.1 < float(m[3]) <= (float(g[1]) - 1) * 100  # within calibrate's bound
    # both pieces of advice work: planned for calibrate's speed (any plan), the run is
    # accepted; planned for the refusal's (this plan), it runs
    scene = tmp_path / "scene.toml"
    for velocity in (g[2], m[4]):
        scene.write_text(example.read_text() + f'\n[stages]\nvelocity = "{velocity} mm/s"\n')
        _cli("plan", str(scene), "-o", str(plan))
        _cli(*run, "--dry-run")
    out, _ = _cli(*run, "--seed", "1", "--log", str(log))
    # the tolerance of docs/simulator.md: centre within 5 um, angle within 0.5 degrees
    assert "simulated object: success" in out, out
    e = re.search(r"pose error ([-\d.]+) µm, ([-\d.]+)°", out)
    assert e is not None, out
    assert float(e[1]) < 5.0 and abs(float(e[2])) < 0.5, out

    # independently of the file: the rig's true stage maps M_i take the stages' final
    # measured positions to the plan's final bases (its stages are the station's, their
    # positions counted from the reference mark in the middle of the +-9 mm travel)
    final = next(r for r in read_log(log) if r["type"] == "measured" and r.get("final"))
    q = np.asarray(final["q"]).reshape(3, 2)
    assert np.all(np.abs(q) < 1e-3), q  # a few hundred um from the reference mark
    base = np.asarray(json.loads(plan.read_text())["samples"]["base"][-1])
    rig = SyntheticRig()
    reached = np.array([homogeneous_apply(h, q[f]) for f, h in enumerate(rig.mappings)])
    # stage repeatability sigma 0.375 um, tracking at the end < 3 um; calibration < 0.1 um
    assert np.all(np.linalg.norm(reached - base, axis=1) < 3e-6), (reached - base) * 1e6


def test_a_calibration_of_another_actuator_frame_is_named() -> None:
    # stages counted from one end of the 18 mm travel (the rig before the fix): the plan's
    # work origin lands 9 mm away, past the station's +-9 mm about the reference mark
    mappings = [stage_mapping((9e-3, 9e-3), (0.0, 250e-6)) for _ in range(3)]
    cal = SyntheticRig(mappings=mappings).true_calibration()
    t = np.linspace(0.0, 1.0, 11)
    base = np.zeros((11, 3, 2))
    base[:, :, 0] = 100e-6  # work x = 100 um, y = 0: actuator x = 9.1 mm, y = 8.75 mm
    msg = _refusal(cal, t, base)
    assert msg.startswith("finger 1 x at t = 0.0000 s: position 9.100000 mm beyond travel "
                          "9.000000 mm (by 0.100000 mm; "), msg
    assert "reference mark" in msg and "\n" not in msg


@pytest.mark.parametrize("rotation, scale, mirror", [(2.0, 1.004, False), (181.0, 0.996, True),
                                                     (45.0, 1.0, False)])
def test_axis_speed_gain_of_a_turned_scaled_stage(rotation: float, scale: float,
                                                  mirror: bool) -> None:
    # work = s R (X - X0) + p0: X = R^T (work - p0) / s, each stage axis a row of R^T / s
    th = math.radians(rotation)
    m = stage_mapping((0.0, 0.0), (0.0, 250e-6), th, (scale, scale), mirror_x=mirror)
    cal = SyntheticRig(mappings=[m] * 3).true_calibration()
    gain = axis_speed_gain(cal, 1, Workspace().sample(5))
    assert gain == pytest.approx((abs(math.cos(th)) + abs(math.sin(th))) / scale, rel=1e-9)


def test_axis_speed_gain_with_perspective_matches_finite_differences() -> None:
    cal = SyntheticRig().true_calibration()  # perspective terms of 15-25 /m
    pts = Workspace().sample(9)
    h = 1e-9
    for f in range(3):
        jac = np.stack([(cal.work_to_actuator(f, pts + d) - cal.work_to_actuator(f, pts - d))
                        / (2 * h) for d in (np.array([h, 0.0]), np.array([0.0, h]))], axis=2)
        expected = float(np.abs(jac).sum(axis=2).max())
        assert axis_speed_gain(cal, f, pts) == pytest.approx(expected, rel=1e-6)



def test_axis_speed_gain_is_unbounded_on_the_line_at_infinity() -> None:
    # G = H^-1 C sends (x, y) to (y/x, 1/x): its line at infinity is x = 0
    rig_cal = SyntheticRig().true_calibration()
    g = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    h = rig_cal.camera.work_to_image_matrix @ np.linalg.inv(g)
    cal = Calibration(rig_cal.camera, (FingerCalibration(h),) + rig_cal.fingers[1:])
    assert math.isinf(axis_speed_gain(cal, 0, [[0.0, 100e-6], [1e-4, 1e-4]]))
    # elsewhere, J = [[-y/x^2, 1/x], [-1/x^2, 0]]: at (1e-4, 1e-4) m, rows 2e4 and 1e8
    assert axis_speed_gain(cal, 0, [[1e-4, 1e-4]]) == pytest.approx(1e8, rel=1e-9)


def test_an_acceleration_refusal_names_the_acceleration_that_fits() -> None:
    # stages at half scale: each stage axis moves twice the work frame's; x = A sin(w t)
    m = stage_mapping((0.0, 0.0), (0.0, 250e-6), 0.0, (0.5, 0.5))
    cal = SyntheticRig(mappings=[m] * 3).true_calibration()
    amp, w = 10e-6, 40.0  # work frame: 0.4 mm/s, 16 mm/s^2; stages: 0.8 mm/s, 32 mm/s^2
    t = np.arange(0.0, 0.5, math.pi / 20 / w)  # samples on every peak
    base = np.zeros((t.size, 3, 2))
    base[:, :, 0] = amp * np.sin(w * t)[:, None]
    base[:, :, 1] = 250e-6
    msg = _refusal(cal, t, base)
    m_fit = re.search(r"acceleration .* \(worst finger 1 x, ([\d.]+) % over: .* plan with "
                      r"stages\.acceleration = \"([\d.]+) mm/s\^2\"\)$", msg)
    assert m_fit is not None, msg
    dt = t[1] - t[0]
    peak = 2 * amp * (2 - 2 * math.cos(w * dt)) / dt**2  # the stages' sampled peak
    assert float(m_fit[1]) == pytest.approx((peak / 11e-3 - 1) * 100, rel=0.01)
    # half-scale stages (gain 2): a plan timed at L / 2 = 5 mm/s^2 in the work frame asks
    # the stages for at most L = 10 mm/s^2, whatever this plan's own peak
    assert float(m_fit[2]) == pytest.approx(10.0 / 2, abs=1e-3)


def test_a_speed_refusal_names_the_speed_that_fits_a_plan_below_the_limit() -> None:
    # stages at a third of the work frame's scale (gain 3); the plan's work-frame peak
    # 0.6 mm/s is below the 1 mm/s limit, the stages' 1.8 mm/s above it: fit 1/3 mm/s
    m = stage_mapping((0.0, 0.0), (0.0, 250e-6), 0.0, (1 / 3, 1 / 3))
    cal = SyntheticRig(mappings=[m] * 3).true_calibration()
    t = np.linspace(0.0, 0.1, 11)
    base = np.zeros((t.size, 3, 2))
    base[:, :, 0] = 0.6e-3 * t[:, None]  # 0.6 mm/s along work x, constant
    base[:, :, 1] = 250e-6
    msg = _refusal(cal, t, base)
    m_fit = re.search(r"velocity .* \(worst finger \d x, ([\d.]+) % over: .* plan with "
                      r"stages\.velocity = \"([\d.]+) mm/s\"\)$", msg)
    assert m_fit is not None, msg
    assert float(m_fit[1]) == pytest.approx(80.0, rel=1e-6)
    assert float(m_fit[2]) == pytest.approx(1.0 / 3, abs=1e-3)


def _refusal(cal: Calibration, t: np.ndarray, base: np.ndarray) -> str:
    """The one-line refusal of the simulated station calibrated by `cal` for these bases."""
    station = station_from_url("sim", calibration=cal, clock=ManualClock())
    try:
        with pytest.raises(TrajectoryError) as info:
            Executor(station).prepare(t, base)
    finally:
        station.close()
    return str(info.value)


@pytest.mark.parametrize("fingers", [1, 2, 4])
def test_a_calibration_of_another_finger_count_is_refused(tmp_path: Path, examples_dir: Path,
                                                          fingers: int) -> None:
    cal, plan = tmp_path / "calib.json", tmp_path / "plan.json"
    _cli("calibrate", "--camera", "synthetic", "--grid", "3x3", "-o", str(cal))
    doc = json.loads(cal.read_text())
    doc["fingers"] = [dict(doc["fingers"][k % 3], finger=k + 1) for k in range(fingers)]
    cal.write_text(json.dumps(doc))
    _cli("plan", str(examples_dir / "paper_220um.toml"), "-o", str(plan))
    _, err = _cli("run", str(plan), "--dry-run", "--calibration", str(cal), code=2)
    assert err.count("\n") == 1 and err.startswith("error: fingers: "), err  # on reading
    assert f"{fingers} fingers" in err and "3 fingers" in err, err
