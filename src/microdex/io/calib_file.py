"""The calibration file: versioned JSON, written atomically, read with checks.

Layout (version 1)::

    {"format": "microdex.calibration", "version": 1, "date": "2026-12-12T08:00:00+00:00",
     "camera": {"width_px": 1024, "height_px": 768, "magnification": 5.0,
                "pixel_pitch_m": 4.65e-06, "origin_px": [511.5, 640.0], "roll_rad": 0.0},
     "fingers": [{"finger": 1, "homography": [[...], [...], [...]],
                  "rms_px": 0.41, "residuals_px": [...], "inliers": [...],
                  "actuator_m": [[X, Y], ...], "image_px": [[x, y], ...]}, ...]}

`homography` maps actuator metres to image pixels, eq. (18). Fingers are numbered from 1.
"""

from __future__ import annotations

import json
import math
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from microdex.atomic import write_text_atomic
from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.calibration.homography import is_singular
from microdex.errors import InputError
from microdex.io.text_input import MAX_SMALL_JSON_BYTES, read_json
from microdex.model import FINGER_COUNT
from microdex.vision.camera_model import CameraModel

FORMAT = "microdex.calibration"
VERSION = 1


def calibration_to_dict(cal: Calibration) -> dict[str, Any]:
    """The JSON-ready content of a calibration file (an undated one is dated now, UTC)."""
    fingers = []
    for i, f in enumerate(cal.fingers):
        fingers.append({
            "finger": i + 1,
            "homography": [[float(x) for x in row] for row in f.homography],
            "rms_px": float(f.rms_px),
            "residuals_px": [float(r) for r in f.residuals_px],
            "inliers": [bool(k) for k in f.inliers],
            "actuator_m": [[float(x), float(y)] for x, y in f.actuator],
            "image_px": [[float(x), float(y)] for x, y in f.image],
        })
    date = cal.date or datetime.now(UTC).replace(microsecond=0).isoformat()
    return {"format": FORMAT, "version": VERSION, "date": date,
            "camera": cal.camera.to_dict(), "fingers": fingers}


def save_calibration(cal: Calibration, path: Path | str) -> Path:
    """Write `cal` to `path` atomically (temporary file in the same folder, then os.replace)."""
    target = Path(path)
    text = _compact(json.dumps(calibration_to_dict(cal), indent=1))
    write_text_atomic(target, text + "\n")
    return target


_FLAT_LIST = re.compile(r"\[[^\[\]{}\"]*\]")


def _compact(text: str) -> str:
    """Put each innermost list of numbers or booleans on one line."""
    return _FLAT_LIST.sub(lambda m: " ".join(m.group(0).split()), text)


def load_calibration(path: Path | str) -> Calibration:
    """Read a calibration file; a malformed one raises InputError naming the field."""
    p = Path(path)
    try:
        data = read_json(p, MAX_SMALL_JSON_BYTES)  # undecodable, binary, nested ones named
    except json.JSONDecodeError as exc:
        raise InputError("calibration file", str(p),
                         f"is not valid JSON (line {exc.lineno}: {exc.msg})") from None
    return calibration_from_dict(data)


def _get(d: Any, key: str, where: str) -> Any:
    if not isinstance(d, dict):
        raise InputError(where, type(d).__name__, "must be an object")
    if key not in d:
        raise InputError(f"{where}.{key}" if where else key, "missing", "is required")
    return d[key]


def _number(v: Any, field: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(field, v, "must be a finite number")
    if positive and not v > 0:
        raise InputError(field, v, "must be positive")
    return float(v)


def _matrix(v: Any, field: str, cols: int, rows: int | None = None) -> np.ndarray:
    ok = isinstance(v, list) and all(isinstance(r, list) and len(r) == cols for r in v)
    if not ok or (rows is not None and len(v) != rows):
        shape = f"{rows}×{cols}" if rows else f"N×{cols}"
        raise InputError(field, _short(v), f"must be a {shape} nested list of numbers")
    for i, r in enumerate(v):
        for j, x in enumerate(r):
            _number(x, f"{field}[{i}][{j}]")
    return np.asarray(v, dtype=float).reshape(-1, cols)


def _short(v: Any) -> str:
    s = json.dumps(v) if not isinstance(v, str) else v
    return s if len(s) <= 40 else s[:37] + "..."


def camera_from_dict(d: Any) -> CameraModel:
    """The camera model from its JSON description (the `camera` field of a file), checked."""
    w = _get(d, "width_px", "camera")
    h = _get(d, "height_px", "camera")
    for name, v in (("camera.width_px", w), ("camera.height_px", h)):
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise InputError(name, v, "must be a positive integer")
    origin = _get(d, "origin_px", "camera")
    if not (isinstance(origin, list) and len(origin) == 2):
        raise InputError("camera.origin_px", _short(origin), "must be [u, v]")
    return CameraModel(
        width=w, height=h,
        magnification=_number(_get(d, "magnification", "camera"), "camera.magnification", True),
        pixel_pitch=_number(_get(d, "pixel_pitch_m", "camera"), "camera.pixel_pitch_m", True),
        origin_px=(_number(origin[0], "camera.origin_px[0]"),
                   _number(origin[1], "camera.origin_px[1]")),
        roll=_number(d.get("roll_rad", 0.0), "camera.roll_rad"),
    )


def _finger(d: Any, k: int) -> FingerCalibration:
    where = f"fingers[{k}]"
    num = _get(d, "finger", where)
    if isinstance(num, bool) or not isinstance(num, int) or num != k + 1:
        raise InputError(f"{where}.finger", num, f"must be {k + 1} (fingers in order from 1)")
    h = _matrix(_get(d, "homography", where), f"{where}.homography", 3, 3)
    if is_singular(h):
        raise InputError(f"{where}.homography", "matrix", "is singular, eq. (19) needs H⁻¹")
    rms = _number(_get(d, "rms_px", where), f"{where}.rms_px")
    if rms < 0:
        raise InputError(f"{where}.rms_px", rms, "must be zero or positive")
    res = d.get("residuals_px", [])
    if not isinstance(res, list):
        raise InputError(f"{where}.residuals_px", _short(res), "must be a list of numbers")
    residuals = np.array([_number(r, f"{where}.residuals_px[{i}]") for i, r in enumerate(res)])
    inl = d.get("inliers", [True] * len(res))
    if not (isinstance(inl, list) and len(inl) == len(res)
            and all(isinstance(b, bool) for b in inl)):
        raise InputError(f"{where}.inliers", _short(inl),
                         f"must be {len(res)} booleans, one per residual")
    act = _matrix(d.get("actuator_m", []), f"{where}.actuator_m", 2)
    img = _matrix(d.get("image_px", []), f"{where}.image_px", 2)
    if len(act) != len(img) or (len(act) and len(act) != len(res)):
        raise InputError(f"{where}.image_px", f"{len(img)} points",
                         f"must match actuator_m ({len(act)}) and residuals_px ({len(res)})")
    return FingerCalibration(h, rms, residuals, np.array(inl, dtype=bool).reshape(-1), act, img)


def calibration_from_dict(data: Any) -> Calibration:
    """Build a Calibration from parsed JSON, checking every field."""
    if not isinstance(data, dict):
        raise InputError("calibration file", type(data).__name__, "must hold a JSON object")
    fmt = _get(data, "format", "")
    if fmt != FORMAT:
        raise InputError("format", fmt, f"must be {FORMAT!r}")
    ver = _get(data, "version", "")
    if isinstance(ver, bool) or ver != VERSION:
        raise InputError("version", ver, f"is not supported (this microdex reads {VERSION})")
    date = _get(data, "date", "")
    try:
        datetime.fromisoformat(date)
    except (TypeError, ValueError):
        raise InputError("date", date, "must be an ISO-8601 date-time") from None
    camera = camera_from_dict(_get(data, "camera", ""))
    fingers = _get(data, "fingers", "")
    if not isinstance(fingers, list) or not fingers:
        raise InputError("fingers", _short(fingers), "must be a non-empty list")
    checked = tuple(_finger(f, k) for k, f in enumerate(fingers))
    if len(checked) != FINGER_COUNT:
        raise InputError("fingers", f"{len(checked)} fingers",
                         f"must calibrate the station's {FINGER_COUNT} fingers")
    return Calibration(camera, checked, date)
