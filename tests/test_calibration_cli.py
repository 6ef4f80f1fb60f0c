"""`microdex calibrate`: synthetic and replay runs, one-line errors with exit code 2."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from microdex.calibration import SyntheticRig
from microdex.cli import app
from microdex.io import load_calibration, record_folder

runner = CliRunner()


def _invoke(*args: str) -> tuple[int, str, str]:
    r = runner.invoke(app, ["calibrate", *args])
    return r.exit_code, r.stdout, r.stderr


def _one_line_error(code: int, err: str) -> None:
    assert code == 2
    assert err.startswith("error: ")
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_synthetic_run(tmp_path: Path) -> None:
    out = tmp_path / "calib.json"
    code, stdout, err = _invoke("--camera", "synthetic", "--grid", "5x5", "-o", str(out))
    assert code == 0, err
    assert stdout.count("rms") == 3 and "finger 3" in stdout
    cal = load_calibration(out)
    assert len(cal.fingers) == 3 and all(r < 0.5 for r in cal.rms_px)
    code, stdout, _ = _invoke("--check", str(out))
    assert code == 0 and "valid calibration" in stdout


def test_the_synthetic_rig_is_calibrated_at_the_magnification_asked(tmp_path: Path) -> None:
    # the option was ignored by the synthetic rig: the file said 5× whatever was asked
    out = tmp_path / "calib.json"
    code, _, err = _invoke("--grid", "4x4", "--magnification", "2.5", "-o", str(out))
    assert code == 0, err
    cal = load_calibration(out)
    assert cal.camera.magnification == 2.5
    # a tip 100 µm right of another lies 100 µm / (4.65 µm / 2.5) = 53.8 px from it
    h = cal.fingers[0].homography
    a = np.array([[0.0, 0.0], [100e-6, 0.0]])
    image = np.array([h @ [x, y, 1.0] for x, y in a])
    image = image[:, :2] / image[:, 2:]
    assert np.linalg.norm(image[1] - image[0]) == pytest.approx(100e-6 / (4.65e-6 / 2.5),
                                                                 rel=0.02)


def test_a_grid_out_of_the_cameras_view_is_refused(tmp_path: Path) -> None:
    # at 20× the field is 238 µm wide and the parked fingers 860 µm apart: a tip was found
    # at 4 of 49 points, and a homography through 4 points fits them exactly (rms 0)
    code, _, err = _invoke("--magnification", "20", "-o", str(tmp_path / "c.json"))
    _one_line_error(code, err)
    assert "finger 1 tips found: 4 of 49 grid points, fewer than the 37 needed" in err
    assert not (tmp_path / "c.json").exists()


@pytest.fixture
def replay_dir(tmp_path: Path) -> Path:
    rig = SyntheticRig(seed=5)
    for i, p in enumerate(rig.park_actuator):
        rig.move_finger_to(i, p)
    return record_folder(tmp_path / "rec", rig, rig.camera, rig.grids((4, 4)), rig.camera_model)


def test_replay_run(tmp_path: Path, replay_dir: Path) -> None:
    assert (replay_dir / "finger2_015.png").exists()
    out = tmp_path / "c.json"
    code, _stdout, err = _invoke("--camera", f"replay:{replay_dir}", "-o", str(out))
    assert code == 0, err
    true = SyntheticRig().true_calibration()
    cal = load_calibration(out)
    for i in range(3):
        assert np.allclose(cal.fingers[i].image,
                           true.actuator_to_image(i, cal.fingers[i].actuator), atol=0.2)


def test_replay_degenerate_grid(tmp_path: Path, replay_dir: Path) -> None:
    doc = json.loads((replay_dir / "positions.json").read_text())
    doc["fingers"][0] = [[9e-3 + 1e-5 * k, 9e-3 + 1e-5 * k] for k in range(16)]  # a line
    (replay_dir / "positions.json").write_text(json.dumps(doc))
    code, _, err = _invoke("--camera", f"replay:{replay_dir}", "-o", str(tmp_path / "c.json"))
    _one_line_error(code, err)
    assert "finger 1" in err and "collinear" in err
    (replay_dir / "finger3_004.png").unlink()
    doc["fingers"][0] = doc["fingers"][1]
    (replay_dir / "positions.json").write_text(json.dumps(doc))
    code, _, err = _invoke("--camera", f"replay:{replay_dir}")
    _one_line_error(code, err)
    assert "finger3_004.png" in err


@pytest.mark.parametrize(("name", "data", "words"), [
    ("positions.json", bytes(range(256)), "is binary"),
    ("positions.json", b"[" * 100_000 + b"]" * 100_000, "budget depth"),
    ("camera.json", b'{"width_px": ' + b"7" * 5000 + b"}", "5000 digits"),
    ("camera.json", "{\"width_px\": 1024, \"é\": 1}".encode("latin-1"), "not UTF-8")])
def test_replay_files_that_are_no_json_text(tmp_path: Path, replay_dir: Path, name: str,
                                            data: bytes, words: str) -> None:
    """Read like every input file (a UnicodeDecodeError, RecursionError or ValueError
    traceback before)."""
    (replay_dir / name).write_bytes(data)
    code, _, err = _invoke("--camera", f"replay:{replay_dir}", "-o", str(tmp_path / "c.json"))
    _one_line_error(code, err)
    assert words in err and name in err, err
    assert not (tmp_path / "c.json").exists()


def test_a_camera_of_absurd_size_or_magnification_in_a_file_is_refused(tmp_path: Path) -> None:
    code, _, err = _invoke("--grid", "3x3", "-o", str(tmp_path / "c.json"))
    assert code == 0, err
    doc = json.loads((tmp_path / "c.json").read_text())
    for key, value, words in (("width_px", 10**6, "camera.width: 1000000 must be at most 8192"),
                              ("magnification", 1e-9, "camera.magnification: 1e-09 must make"),
                              # a 1 m pixel blamed the magnification
                              ("pixel_pitch_m", 1.0, "camera.pixel_pitch: 1 must be 0.5 to 50")):
        bad = json.loads(json.dumps(doc))
        bad["camera"][key] = value
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        code, _, err = _invoke("--check", str(tmp_path / "bad.json"))
        _one_line_error(code, err)
        assert words in err


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{oops", "not valid JSON"),
        ('{"format": "microdex.calibration", "version": 2}', "version"),
        ('{"format": "microdex.calibration", "version": 1, "date": "2026-12-12T08:00:00",'
         ' "camera": {"width_px": 1024, "height_px": 768, "magnification": 5,'
         ' "pixel_pitch_m": 4.65e-6, "origin_px": [511.5, 640]},'
         ' "fingers": [{"finger": 1, "homography": [[1, 0], [0, 1]], "rms_px": 0.1}]}',
         "fingers[0].homography"),
    ],
)
def test_malformed_file_exit_2(tmp_path: Path, content: str, words: str) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    code, _, err = _invoke("--check", str(bad))
    _one_line_error(code, err)
    assert words in err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--camera", "opencv:0"], "needs --station"),
        (["--camera", "opencv:rtsp://127.0.0.1:9/x", "--station", "sim"], "cannot be opened"),
        (["--camera", "webcam"], "synthetic, opencv:INDEX, opencv:URL or replay:DIR"),
        (["--grid", "7x1"], "grid.shape"),
        # 1000x1000 moved each finger a million times (0.04 s a point on the synthetic rig)
        (["--grid", "1000x1000"], "grid.shape: (1000, 1000) must be two integers from 2 to 50"),
        (["--grid", "99999999999999999999x2"], "grid.shape"),
        (["--grid", "seven"], "NXxNY"),
        (["--camera", "replay:/nonexistent/folder"], "not a folder"),
        (["--magnification", "1e-9"], "object-plane pixel (pixel pitch / magnification = "
                                      "4.65e+03 m) 10 nm to 100 µm"),
        # the flag is named, not the camera file's key (it said camera.magnification)
        (["--magnification", "1e9"], "error: --magnification: 1000000000 must make"),
        (["--magnification", "0"], "error: --magnification: 0 must be a finite positive"),
        (["--camera", "replay:/tmp", "--magnification", "3"], "a replay folder's camera.json"),
        # an unknown camera is the --camera's fault (it blamed --magnification)
        (["--camera", "webcam", "--magnification", "3"], "error: --camera: 'webcam' must be"),
        # --check reads the file's camera: the flag did nothing there, silently
        (["--check", "c.json", "--magnification", "3"], "is not used by --check"),
        # --span moves only opencv's grids: the synthetic rig and a replay ignored it
        (["--span", "1 m"], "error: --span: '1 m' is for --camera opencv"),
        (["--camera", "replay:/tmp", "--span", "100 um"], "error: --span: '100 um' is for"),
        # a span of no size reached the station as grid.span, after the camera was opened
        (["--camera", "opencv:7", "--station", "sim", "--span", "0 um"],
         "error: --span: '0 um' must be a positive length"),
        (["--camera", "opencv:7", "--station", "sim", "--span", "-5 um"],
         "error: --span: '-5 um' must be a positive length"),
        (["--camera", "opencv:7", "--station", "sim", "--span", "nan um"], "error: --span: "),
    ],
)
def test_bad_options_exit_2(tmp_path: Path, args: list[str], words: str) -> None:
    code, _, err = _invoke(*args, "-o", str(tmp_path / "c.json"))
    _one_line_error(code, err)
    assert words in err
    assert not (tmp_path / "c.json").exists()


def test_installed_command(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "microdex.calibration", "version": 1, "date": "x"}')
    r = subprocess.run(
        [sys.executable, "-c", "from microdex.cli import app; app()", "calibrate", "--check",
         str(bad)], capture_output=True, text=True, timeout=120)
    _one_line_error(r.returncode, r.stderr)
    assert "date" in r.stderr


def test_unreachable_stream_is_one_line_from_the_process(tmp_path: Path) -> None:
    # FFmpeg writes its own errors to the process's stderr unless silenced
    r = subprocess.run(
        [sys.executable, "-c", "from microdex.cli import app; app()", "calibrate", "--camera",
         "opencv:rtsp://127.0.0.1:9/x", "--station", "sim", "-o", str(tmp_path / "c.json")],
        capture_output=True, text=True, timeout=120,
        env={k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"})
    _one_line_error(r.returncode, r.stderr)
    assert "cannot be opened" in r.stderr


@pytest.mark.parametrize("kind", ["fifo", "folder", "device", "read-only folder",
                                  "file as folder"])
def test_an_output_that_cannot_be_written_is_refused_before_the_grid_runs(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    """`-o PIPE` ran the whole calibration grid, then refused its output."""
    import microdex.calibration.procedure as procedure

    def grid_ran(*args: object, **kwargs: object) -> None:
        raise AssertionError("the calibration grid ran")

    monkeypatch.setattr(procedure, "calibrate_station", grid_ran)
    target = tmp_path / "out"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "folder":
        target.mkdir()
    elif kind == "device":
        target = Path("/dev/null")
    elif kind == "read-only folder":
        if os.geteuid() == 0:
            pytest.skip("root writes a read-only folder")
        target.mkdir(mode=0o555)
        target = target / "calib.json"
    else:
        target.write_text("a file", encoding="utf-8")
        target = target / "calib.json"
    code, stdout, err = _invoke("--camera", "synthetic", "--grid", "3x3", "-o", str(target))
    _one_line_error(code, err)
    assert err.startswith(f"error: --output: {str(target)!r} cannot be written"), err
    assert stdout == ""
    if kind == "fifo":
        assert target.exists() and not target.is_file()  # left as it was
