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


def exr(width: int, height: int) -> bytes:
    """A valid uncompressed OpenEXR image of one HALF channel Y, all zeros (the format's
    scanline layout: magic, version, header attributes, offset table, one block a row)."""
    def attr(name: str, kind: str, value: bytes) -> bytes:
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) \
            + value

    box = struct.pack("<4i", 0, 0, width - 1, height - 1)
    channels = b"Y\0" + struct.pack("<iB3xii", 1, 0, 1, 1) + b"\0"
    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
              + attr("channels", "chlist", channels)
              + attr("compression", "compression", b"\0")
              + attr("dataWindow", "box2i", box) + attr("displayWindow", "box2i", box)
              + attr("lineOrder", "lineOrder", b"\0")
              + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<2f", 0.0, 0.0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    row = bytes(2 * width)
    start = len(header) + 8 * height
    offsets = b"".join(struct.pack("<Q", start + y * (8 + len(row))) for y in range(height))
    blocks = b"".join(struct.pack("<ii", y, len(row)) + row for y in range(height))
    return header + offsets + blocks


GREY = (np.arange(48 * 64) * 7 % 251).astype(np.uint8).reshape(48, 64)

READ = ["png", "tif", "bmp", "jpg", "jp2", "webp", "avif", "pgm", "ppm", "pfm", "gif"]
"""Extensions of the formats the replay reads (both Pillow's header reader and OpenCV's
decoder support them); lossless ones must give back the very pixels."""


@pytest.mark.parametrize("ext", READ)
def test_every_format_the_replay_names_is_read(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"frame.{ext}"
    if ext == "gif":  # OpenCV writes no GIF: Pillow does
        from PIL import Image

        Image.fromarray(GREY).save(path)
    else:
        image = {"ppm": cv2.merge([GREY] * 3), "pfm": GREY.astype(np.float32)}.get(ext, GREY)
        lossless = [cv2.IMWRITE_JPEG2000_COMPRESSION_X1000, 1000] if ext == "jp2" else []
        assert cv2.imwrite(str(path), image, lossless)
    got = read_image(path).image
    assert got.shape == GREY.shape and got.dtype == np.uint8
    lossy = ext in ("jpg", "webp", "avif")
    assert np.abs(got.astype(int) - GREY).max() <= (40 if lossy else 0)


def test_a_16_bit_tiff_is_read_as_its_high_byte(tmp_path: Path) -> None:
    path = tmp_path / "frame.tif"
    assert cv2.imwrite(str(path), GREY.astype(np.uint16) * 256 + 17)
    assert np.array_equal(read_image(path).image, GREY)


@pytest.mark.parametrize("kind", ["exr", "hdr", "pam", "psd", "ras"])
def test_a_format_the_replay_does_not_read_names_those_it_reads(tmp_path: Path,
                                                               kind: str) -> None:
    """An OpenEXR frame (no reader here: OpenCV is built without it), a Radiance HDR or a
    PAM (OpenCV decodes them, but no header reader bounds their pixels first), a PSD
    (Pillow reads its header, OpenCV cannot decode it): each was "cannot be read as an
    image", which told a user with a real image nothing. A Sun raster was read as a black
    frame (OpenCV decodes its own 8-bit rasters to zeros), without a word."""
    path = tmp_path / f"frame.{kind}"
    if kind == "exr":
        path.write_bytes(exr(64, 48))
    elif kind == "psd":  # a minimal PSD header: Pillow names it, OpenCV has no decoder
        path.write_bytes(b"8BPS" + struct.pack(">H6xHIIHH", 1, 1, 48, 64, 8, 1)
                         + struct.pack(">III", 0, 0, 0) + struct.pack(">H", 0) + bytes(64 * 48))
    else:
        image = cv2.merge([GREY.astype(np.float32)] * 3) if kind == "hdr" else GREY
        assert cv2.imwrite(str(path), image)
        assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is not None  # OpenCV decodes it
    with pytest.raises(InputError) as e:
        read_image(path)
    text = str(e.value)
    assert "\n" not in text and f"frame.{kind}" in text, text
    assert "the replay reads PNG, TIFF, BMP, JPEG" in text, text


class _StopsAfter:
    """The rig's camera, interrupted (Ctrl-C) at its `n`-th snap."""

    def __init__(self, camera: object, n: int) -> None:
        self.camera, self.left = camera, n

    def snap(self) -> object:
        self.left -= 1
        if self.left < 0:
            raise KeyboardInterrupt
        return self.camera.snap()  # type: ignore[attr-defined]


@pytest.mark.parametrize("camera_model", ["same", "none"])
def test_a_recording_cut_short_leaves_no_folder_that_calibrates(
        tmp_path: Path, camera_model: str) -> None:
    """Recording again into a folder and interrupted: the earlier positions.json (and
    camera.json) were kept beside the new images, a folder that calibrated from images of
    two recordings; positions.json is now written last, once every image is in place."""
    from microdex.vision.camera_model import CameraModel

    rig = SyntheticRig(seed=0)
    root = record_folder(tmp_path / "rec", rig, rig.camera, rig.grids((3, 3)),
                         CameraModel(magnification=2.5))
    calibrate_from_folder(root)  # complete: it calibrates
    again = rig.camera_model if camera_model == "same" else None
    with pytest.raises(KeyboardInterrupt):
        record_folder(root, rig, _StopsAfter(rig.camera, 5), rig.grids((3, 3)), again)
    assert not (root / "camera.json").exists()
    with pytest.raises(InputError, match=r"has no readable positions\.json"):
        calibrate_from_folder(root)
    assert not [p for p in root.iterdir() if p.name.startswith(".")]  # no temporary file


@pytest.mark.parametrize("name", ["finger2_004.png", "positions.json", "camera.json"])
def test_a_link_out_of_the_replay_folder_is_refused(folder: Path, tmp_path: Path,
                                                    name: str) -> None:
    """A file of the folder that is a link to a file outside it was followed: the folder
    calibrated from an image (or positions) it does not hold. The linked-to file is the
    recording's own, so only the link's leaving the folder can refuse it."""
    rep = copy_of(folder, tmp_path / "rep")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (rep / name).rename(elsewhere / name)
    (rep / name).symlink_to(Path("..") / "elsewhere" / name)  # relative: resolved, compared
    with pytest.raises(InputError, match=rf"^replay file: '{name}' is a link to "
                                         rf".*elsewhere/{name}, outside the replay folder"):
        calibrate_from_folder(rep)


def test_a_loop_of_links_in_the_replay_folder_is_named(folder: Path, tmp_path: Path) -> None:
    rep = copy_of(folder, tmp_path / "rep")
    (rep / "finger3_002.png").unlink()
    (rep / "finger3_002.png").symlink_to(rep / "loop.png")
    (rep / "loop.png").symlink_to(rep / "finger3_002.png")
    with pytest.raises(InputError, match=r"^replay file: 'finger3_002.png' is a link that "
                                         r"leads nowhere \(a loop of links\)$"):
        calibrate_from_folder(rep)


def test_a_dangling_link_out_of_the_replay_folder_is_refused(folder: Path,
                                                             tmp_path: Path) -> None:
    """A link to nothing is judged by where it leads (the strict resolve that names a loop
    on every Python version fails on it first)."""
    rep = copy_of(folder, tmp_path / "rep")
    (rep / "finger3_002.png").unlink()
    (rep / "finger3_002.png").symlink_to(tmp_path / "gone" / "finger3_002.png")
    with pytest.raises(InputError, match=r"^replay file: 'finger3_002.png' is a link to "
                                         r".*gone/finger3_002.png, outside the replay folder"):
        calibrate_from_folder(rep)


@pytest.mark.parametrize("through, rule", [
    ("a-file/finger3_002.png", r"to .*a-file/finger3_002.png, outside the replay folder"),
    ("gone/../loop/x.png", r"that leads nowhere \(a loop of links\)$")])
def test_a_link_through_a_file_or_to_nothing_is_judged_by_where_it_leads(
        folder: Path, tmp_path: Path, through: str, rule: str) -> None:
    """Not named a loop of links (a strict resolve fails on both), nor a traceback when
    only the lenient resolve meets the loop."""
    rep = copy_of(folder, tmp_path / "rep")
    (tmp_path / "a-file").write_text("a file, no folder")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    (rep / "finger3_002.png").unlink()
    (rep / "finger3_002.png").symlink_to(tmp_path / through)
    with pytest.raises(InputError, match=rf"^replay file: 'finger3_002.png' is a link {rule}"):
        calibrate_from_folder(rep)


def test_a_link_inside_the_replay_folder_is_read(folder: Path, tmp_path: Path) -> None:
    rep = copy_of(folder, tmp_path / "rep")
    (rep / "originals").mkdir()
    (rep / "finger2_004.png").rename(rep / "originals" / "finger2_004.png")
    (rep / "finger2_004.png").symlink_to(rep / "originals" / "finger2_004.png")
    cal = calibrate_from_folder(rep)
    assert all(int(f.inliers.sum()) == 9 for f in cal.fingers)


def test_a_replay_camera_refuses_a_frame_linked_out_of_its_folder(folder: Path,
                                                                  tmp_path: Path) -> None:
    from microdex.vision import ReplayCamera

    rep = copy_of(folder, tmp_path / "rep")
    (rep / "finger1_000.png").unlink()
    (rep / "finger1_000.png").symlink_to(folder / "finger1_001.png")
    with pytest.raises(InputError, match=r"^replay file: 'finger1_000.png' is a link to .*"
                                         r"finger1_001.png, outside the replay folder"):
        ReplayCamera(rep)
    assert len(ReplayCamera(folder)) == 9 * 3
