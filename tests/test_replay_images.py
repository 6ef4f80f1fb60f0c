"""Hostile image files in a replay folder (`--camera replay:DIR`): a pipe, a PNG whose
header promises more pixels than any frame, an image of another size than the folder's
camera. Each is one line naming the file, before any decoding."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hostile_inputs import HANG_S, assert_bad_input, invoke

from microdex.calibration.synthetic_rig import SyntheticRig
from microdex.errors import InputError
from microdex.io.calib_replay import calibrate_from_folder, record_folder
from microdex.vision import read_image
from microdex.vision.camera_model import MAX_SIDE_PX


def png(width: int, height: int) -> bytes:
    """A valid all-black grey PNG of `width` × `height` (zlib makes it small)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    rows = zlib.compress(bytes(height * (width + 1)), 9)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height,
                                                               8, 0, 0, 0, 0))
            + chunk(b"IDAT", rows) + chunk(b"IEND", b""))


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3×3 replay folder of the synthetic rig (calibrates: checked below)."""
    rig = SyntheticRig(seed=0)
    root = tmp_path_factory.mktemp("replay") / "rep"
    return record_folder(root, rig, rig.camera, rig.grids((3, 3)), rig.camera_model)


def copy_of(folder: Path, to: Path) -> Path:
    to.mkdir()
    for p in folder.iterdir():
        (to / p.name).write_bytes(p.read_bytes())
    return to


def test_the_folder_calibrates(folder: Path) -> None:
    cal = calibrate_from_folder(folder)
    assert all(int(f.inliers.sum()) == 9 for f in cal.fingers)


def test_a_pipe_as_an_image_is_refused_not_waited_on(folder: Path, tmp_path: Path) -> None:
    """cv2.imread opened the pipe and waited for a writer forever."""
    rep = copy_of(folder, tmp_path / "rep")
    (rep / "finger1_000.png").unlink()
    os.mkfifo(rep / "finger1_000.png")
    res = subprocess.run([sys.executable, "-m", "microdex", "calibrate", "--camera",
                          f"replay:{rep}", "-o", str(tmp_path / "c.json")],
                         capture_output=True, text=True, timeout=HANG_S,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert res.returncode == 2, res.stderr
    assert res.stderr.splitlines() == [res.stderr.strip()]
    assert "finger1_000.png" in res.stderr and "regular file" in res.stderr
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize(("width", "height"), [(MAX_SIDE_PX + 1, 8), (8, MAX_SIDE_PX + 1),
                                               (30000, 30000)])
def test_a_png_larger_than_any_frame_is_refused_before_decoding(
        tmp_path: Path, width: int, height: int) -> None:
    """A 875 KB PNG of 30000 × 30000 px decoded to 22 GB resident in 44 s, and the
    calibration was written (the point counted as a miss)."""
    path = tmp_path / "big.png"
    path.write_bytes(png(width, height))
    size = "more than .* pixels" if width * height > 2**28 else f"{width}×{height} px"
    with pytest.raises(InputError, match=f"{size}: a frame is at most {MAX_SIDE_PX} px a side"):
        read_image(path)


def test_an_image_of_another_size_than_the_camera_is_named(folder: Path,
                                                            tmp_path: Path) -> None:
    """A 1 × 1 (or any foreign) frame in the folder was taken as a missed tip and the
    calibration written without a word."""
    rep = copy_of(folder, tmp_path / "rep")
    cv2.imwrite(str(rep / "finger2_004.png"), np.zeros((1, 1), np.uint8))
    res, seconds = invoke("calibrate", "--camera", f"replay:{rep}",
                          "-o", str(tmp_path / "c.json"))
    assert_bad_input(res, seconds, "finger2_004.png", "1×1", "1024×768")
    assert not (tmp_path / "c.json").exists()


def test_colour_and_16_bit_frames_of_the_cameras_size_still_calibrate(
        folder: Path, tmp_path: Path) -> None:
    rep = copy_of(folder, tmp_path / "rep")
    grey = cv2.imread(str(rep / "finger1_000.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(rep / "finger1_000.png"), grey.astype(np.uint16) * 257)
    cv2.imwrite(str(rep / "finger1_001.png"), cv2.cvtColor(
        cv2.imread(str(rep / "finger1_001.png"), cv2.IMREAD_UNCHANGED), cv2.COLOR_GRAY2BGR))
    cal = calibrate_from_folder(rep)
    assert int(cal.fingers[0].inliers.sum()) == 9


@pytest.mark.parametrize("count", [1, 2, 4])
def test_a_replay_folder_of_another_finger_count_is_refused(folder: Path, tmp_path: Path,
                                                            count: int) -> None:
    """positions.json listing one finger wrote a one-finger calibration, which every run
    then refused (`calibrate --check` called it valid)."""
    import json

    rep = copy_of(folder, tmp_path / "rep")
    doc = json.loads((rep / "positions.json").read_text())
    doc["fingers"] = [doc["fingers"][k % 3] for k in range(count)]
    (rep / "positions.json").write_text(json.dumps(doc))
    res, seconds = invoke("calibrate", "--camera", f"replay:{rep}",
                          "-o", str(tmp_path / "c.json"))
    assert_bad_input(res, seconds, "positions.json fingers", f"{count} grids",
                     "the 3 fingers")
    assert not (tmp_path / "c.json").exists()
