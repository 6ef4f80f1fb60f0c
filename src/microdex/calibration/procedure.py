"""The grid procedure of section IV.C: move each finger through a grid, detect its tip, fit H_i.

It needs only a camera (`snap`) and a stage that can put a finger at a position of its own
actuator frame (`move_finger_to`); any backend that offers these two calls will do.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.calibration.homography import Method, fit_homography
from microdex.errors import InputError
from microdex.vision.camera_model import CameraModel
from microdex.vision.frame import Camera
from microdex.vision.tips import detect_tips

STATIC_TOLERANCE_PX = 2.0
MAX_GRID_SIDE = 50
"""Most grid points along a side: 2,500 moves and images per finger (~5 min on the
synthetic rig at the measured 0.04 s a point, longer on a station; 1000x1000 would take
~35 h)."""
SEEN_SHARE = 0.75
"""Share of a finger's grid points at which its tip must be found: fewer means the grid
leaves the camera's view (at 20× the synthetic rig's tips were found at 4 of 49 points, and
a homography through 4 points fits them exactly, rms 0, whatever they are)."""


@runtime_checkable
class FingerStage(Protocol):
    """The one stage call calibration needs: move finger `finger` (index 0..2) and settle."""

    def move_finger_to(self, finger: int, xy_actuator: ArrayLike) -> None:
        """Put the finger's base at (X, Y) of its actuator frame (m) and wait until settled."""
        ...


@dataclass(frozen=True)
class Grid:
    """A rectangular grid of stage positions in a finger's actuator frame (m)."""

    centre: tuple[float, float]
    span: tuple[float, float]
    shape: tuple[int, int] = (7, 7)

    def __post_init__(self) -> None:
        if any(not (isinstance(n, int) and 2 <= n <= MAX_GRID_SIDE) for n in self.shape):
            raise InputError("grid.shape", self.shape,
                             f"must be two integers from 2 to {MAX_GRID_SIDE}")
        if any(not (math.isfinite(s) and s > 0) for s in self.span):
            raise InputError("grid.span", self.span, "must be two positive lengths")
        if any(not math.isfinite(c) for c in self.centre):
            raise InputError("grid.centre", self.centre, "must be finite")

    def points(self) -> NDArray[np.float64]:
        """The (nx·ny, 2) positions, row by row in serpentine order (short moves)."""
        nx, ny = self.shape
        xs = self.centre[0] + np.linspace(-0.5, 0.5, nx) * self.span[0]
        ys = self.centre[1] + np.linspace(-0.5, 0.5, ny) * self.span[1]
        rows = [np.column_stack([xs if j % 2 == 0 else xs[::-1], np.full(nx, y)])
                for j, y in enumerate(ys)]
        return np.vstack(rows)


@dataclass(frozen=True, eq=False)
class TipObservations:
    """Stage positions of one finger and where its tip was seen (NaN: not found)."""

    finger: int
    actuator: NDArray[np.float64]
    image: NDArray[np.float64]

    @property
    def found(self) -> NDArray[np.bool_]:
        """Rows with a detected tip."""
        return np.asarray(np.all(np.isfinite(self.image), axis=1))


def select_moving_tip(candidates: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """From per-frame tip candidates, the one tip that moves (others stay put): (N, 2), NaN.

    A candidate is static when most other frames show a candidate within 2 px of it — the
    parked fingers. Of the rest, the deepest (first) is kept.
    """
    n = len(candidates)
    out = np.full((n, 2), np.nan)
    for k, ck in enumerate(candidates):
        for c in ck:
            if n > 2:
                hits = sum(
                    1 for j, cj in enumerate(candidates)
                    if j != k and len(cj) and np.min(np.hypot(*(cj - c).T)) < STATIC_TOLERANCE_PX
                )
                if hits >= 0.5 * (n - 1):
                    continue
            out[k] = c
            break
    return out


def observe_grid(
    stage: FingerStage,
    camera: Camera,
    finger: int,
    points: ArrayLike,
    tip_radius_px: float,
    min_depth: float = 40.0,
    on_point: Callable[[int, int], None] | None = None,
) -> TipObservations:
    """Move `finger` through `points` (actuator frame), snap and detect its tip at each;
    `on_point(done, total)` after each point."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    candidates = []
    for k, p in enumerate(pts):
        stage.move_finger_to(finger, p)
        frame = camera.snap()
        candidates.append(detect_tips(frame.image, tip_radius_px, min_depth=min_depth))
        if on_point is not None:
            on_point(k + 1, len(pts))
    return TipObservations(finger, pts, select_moving_tip(candidates))


def fit_finger(
    obs: TipObservations, method: Method = "ransac", threshold_px: float = 2.0
) -> FingerCalibration:
    """H_i of eq. (18) from one finger's observations (points without a tip are dropped)."""
    ok = obs.found
    needed = math.ceil(SEEN_SHARE * ok.size)
    if ok.sum() < needed:
        raise InputError(f"finger {obs.finger + 1} tips found", int(ok.sum()),
                         f"of {ok.size} grid points, fewer than the {needed} needed (is the grid "
                         "in the camera's view?)")
    a, b = obs.actuator[ok], obs.image[ok]
    try:
        fit = fit_homography(a, b, method=method, threshold_px=threshold_px)
    except InputError as exc:
        raise InputError(f"finger {obs.finger + 1} {exc.field}", exc.value, exc.rule) from None
    return FingerCalibration.from_fit(fit, a, b)


def now_iso() -> str:
    """The current UTC time as ISO-8601, to the second."""
    return datetime.now(UTC).replace(microsecond=0).isoformat()


def calibrate_station(
    stage: FingerStage,
    camera: Camera,
    grids: Sequence[ArrayLike],
    camera_model: CameraModel,
    tip_radius: float = 3.5e-6,
    park: ArrayLike | None = None,
    method: Method = "ransac",
    threshold_px: float = 2.0,
    on_point: Callable[[int, int, int], None] | None = None,
) -> Calibration:
    """Run the grid procedure for every finger (one grid of actuator points each), eq. (18).

    `park`, if given, holds one actuator position per finger where it waits while the
    others are calibrated. `camera_model` maps the image to the work frame.
    `on_point(finger, done, total)` is told of each grid point observed (finger from 0).
    """
    parked = None if park is None else np.asarray(park, dtype=float).reshape(-1, 2)
    if parked is not None and len(parked) != len(grids):
        raise InputError("park", len(parked),
                         f"must give one position per finger ({len(grids)})")
    r_px = tip_radius / camera_model.metres_per_pixel
    fingers = []
    for i, grid in enumerate(grids):
        if parked is not None:
            for j, p in enumerate(parked):
                if j != i:
                    stage.move_finger_to(j, p)
        told = None if on_point is None else _for_finger(on_point, i)
        fingers.append(fit_finger(observe_grid(stage, camera, i, grid, r_px, on_point=told),
                                  method, threshold_px))
    return Calibration(camera_model, tuple(fingers), now_iso())


def _for_finger(on_point: Callable[[int, int, int], None],
                finger: int) -> Callable[[int, int], None]:
    """`on_point` with its finger fixed."""
    return lambda done, total: on_point(finger, done, total)
