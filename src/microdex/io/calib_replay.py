"""Calibration from a folder of recorded grid images (camera `replay:DIR`).

Folder layout:

- ``positions.json``: ``{"format": "microdex.grid-positions", "version": 1,
  "fingers": [[[X, Y], ...], [[X, Y], ...], [[X, Y], ...]]}`` — for each finger (finger 1
  first) the stage positions of its grid, actuator frame, metres;
- ``finger{N}_{K:03d}.png``: the image taken with finger N (from 1) at its K-th position
  (K from 0), e.g. ``finger2_013.png``, a regular file of the camera's size; one per
  position, no more (an image positions.json does not list is refused, not ignored);
- ``camera.json`` (optional): the camera model, as the ``camera`` field of a calibration
  file; the default 1024×768, ×5, 4.65 µm model otherwise.

Each of these files may be a link, to a file in the folder: one that leaves it is refused.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike

from microdex.atomic import write_bytes_atomic, write_json_atomic
from microdex.calibration.frames import Calibration
from microdex.calibration.homography import Method
from microdex.calibration.procedure import (
    FingerStage,
    TipObservations,
    fit_finger,
    now_iso,
    select_moving_tip,
)
from microdex.errors import InputError
from microdex.io.calib_file import camera_from_dict
from microdex.io.text_input import MAX_SMALL_JSON_BYTES, read_json
from microdex.model import FINGER_COUNT, StageLimits
from microdex.vision.camera_model import CameraModel
from microdex.vision.frame import Camera
from microdex.vision.replay import inside_folder, read_image
from microdex.vision.tips import detect_tips

POSITIONS_FORMAT = "microdex.grid-positions"
MAX_POSITION = StageLimits().travel
"""Largest |X| or |Y| of a recorded position (m): a stage's whole travel, wherever its zero
lies (positions written in µm instead of m are a million times beyond it)."""
_IMAGE_NAME = re.compile(r"finger(\d+)_(\d{3,})\.png")


def image_name(finger: int, index: int) -> str:
    """File name of the image of finger index `finger` (0-based) at grid point `index`."""
    return f"finger{finger + 1}_{index:03d}.png"


def _recorded_images(root: Path) -> list[tuple[int, int, str]]:
    """(finger index from 0, grid index, file name) of every image file named as the
    recording names them in `root`."""
    found = []
    for p in root.iterdir():
        m = _IMAGE_NAME.fullmatch(p.name)
        if m and image_name(int(m[1]) - 1, int(m[2])) == p.name:
            found.append((int(m[1]) - 1, int(m[2]), p.name))
    return sorted(found)


def _check_images(root: Path, grids: Sequence[np.ndarray]) -> None:
    """Every grid position's image present and no other image of a finger: a folder
    whose positions.json lists fewer positions than it holds images is not the recording
    it says it is (checked before any image is read)."""
    for i, pts in enumerate(grids):
        for k in range(len(pts)):
            if not inside_folder(root, root / image_name(i, k)).exists():
                raise InputError("replay image", image_name(i, k), f"is missing from {root}")
    for i, k, name in _recorded_images(root):
        if i < len(grids) and k >= len(grids[i]):
            raise InputError(f"positions.json fingers[{i}]", f"{len(grids[i])} positions",
                             f"must list one per image of finger {i + 1}: {name} is there too")


def _load_json(path: Path) -> Any:
    inside_folder(path.parent, path)
    if not path.is_file():
        raise InputError("replay folder", str(path.parent), f"has no readable {path.name}")
    try:
        return read_json(path, MAX_SMALL_JSON_BYTES)  # binary, undecodable, nested: named
    except json.JSONDecodeError as exc:
        raise InputError(path.name, str(path), f"is not valid JSON (line {exc.lineno})"
                         ) from None


def read_positions(folder: Path) -> list[np.ndarray]:
    """The per-finger actuator grids of `positions.json`, checked."""
    data = _load_json(folder / "positions.json")
    if not isinstance(data, dict) or data.get("format") != POSITIONS_FORMAT:
        raise InputError("positions.json format", _get_or(data, "format"),
                         f"must be {POSITIONS_FORMAT!r}")
    if isinstance(data.get("version"), bool) or data.get("version") != 1:
        raise InputError("positions.json version", _get_or(data, "version"), "must be 1")
    fingers = data.get("fingers")
    if not isinstance(fingers, list) or not fingers:
        raise InputError("positions.json fingers", fingers, "must be a non-empty list")
    if len(fingers) != FINGER_COUNT:
        raise InputError("positions.json fingers", f"{len(fingers)} grids",
                         f"must list the {FINGER_COUNT} fingers' grids, finger 1 first")
    out = []
    for i, pts in enumerate(fingers):
        try:
            a = np.asarray(pts, dtype=float)
        except (TypeError, ValueError):
            a = np.zeros((0, 0))
        if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
            raise InputError(f"positions.json fingers[{i}]", "points",
                             "must be a list of finite [X, Y] pairs (m)")
        if np.abs(a).max() > MAX_POSITION:
            raise InputError(f"positions.json fingers[{i}]", float(np.abs(a).max()),
                             f"is beyond a stage's travel ({MAX_POSITION * 1e3:g} mm): "
                             "positions are in metres")
        out.append(a)
    return out


def _get_or(data: Any, key: str) -> Any:
    return data.get(key, "missing") if isinstance(data, dict) else type(data).__name__


def calibrate_from_folder(
    folder: Path | str,
    tip_radius: float = 3.5e-6,
    method: Method = "ransac",
    threshold_px: float = 2.0,
    min_depth: float = 40.0,
) -> Calibration:
    """Detect the tip in every recorded image of `folder` and fit each H_i, eq. (18)."""
    root = Path(folder)
    if not root.is_dir():
        raise InputError("camera", f"replay:{folder}", "is not a folder")
    grids = read_positions(root)
    _check_images(root, grids)
    cam_file = root / "camera.json"
    there = cam_file.exists() or cam_file.is_symlink()  # a dangling link: named, not skipped
    camera = camera_from_dict(_load_json(cam_file)) if there else CameraModel()
    r_px = tip_radius / camera.metres_per_pixel
    fingers = []
    for i, pts in enumerate(grids):
        candidates = []
        for k in range(len(pts)):
            path = root / image_name(i, k)
            image = read_image(path).image
            if image.shape != (camera.height, camera.width):
                raise InputError("replay image", path.name,
                                 f"is {image.shape[1]}×{image.shape[0]} px, not the "
                                 f"{camera.width}×{camera.height} px of the folder's camera")
            candidates.append(detect_tips(image, r_px, min_depth=min_depth))
        obs = TipObservations(i, pts, select_moving_tip(candidates))
        fingers.append(fit_finger(obs, method, threshold_px))
    return Calibration(camera, tuple(fingers), now_iso())


def record_folder(
    folder: Path | str,
    stage: FingerStage,
    camera: Camera,
    grids: Sequence[ArrayLike],
    camera_model: CameraModel | None = None,
) -> Path:
    """Run the grid moves and write a replay folder (images, camera.json, positions.json),
    every file atomically. positions.json comes last: a folder without it is incomplete
    (the earlier recording's is removed first, its camera.json and its images)."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    for name in ("positions.json", "camera.json"):
        (root / name).unlink(missing_ok=True)
    for _, _, name in _recorded_images(root):
        (root / name).unlink()
    listed = []
    for i, grid in enumerate(grids):
        pts = np.asarray(grid, dtype=float).reshape(-1, 2)
        for k, p in enumerate(pts):
            stage.move_finger_to(i, p)
            ok, png = cv2.imencode(".png", camera.snap().image)
            if not ok:
                raise InputError("replay folder", str(root), "cannot be written (an image "
                                                             "OpenCV cannot encode as PNG)")
            write_bytes_atomic(root / image_name(i, k), png.tobytes())
        listed.append(pts.tolist())
    if camera_model is not None:
        write_json_atomic(root / "camera.json", camera_model.to_dict())
    doc = {"format": POSITIONS_FORMAT, "version": 1, "fingers": listed}
    write_json_atomic(root / "positions.json", doc)
    return root
