"""A synthetic rig: three stages with known actuator → work maps, seen by a synthetic camera.

Ground truth for the calibration chain: finger i's tip is at M_i(X) in the work frame when
its stages are at X, where M_i is a homography (rotation, scale, axis skew, mirror, mild
perspective, offset); the camera renders it at C M_i(X). The true H_i of eq. (18) is C M_i.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.calibration.procedure import Grid
from microdex.errors import InputError, checked_seed
from microdex.mechanics.supports import support_triangles
from microdex.model import Body, Pose, StationLayout
from microdex.vision.camera_model import CameraModel, homogeneous_apply
from microdex.vision.render import Optics, StationView
from microdex.vision.synthetic import SyntheticCamera


@dataclass(frozen=True)
class Workspace:
    """The rectangle of the work frame (m) the fingers must reach precisely."""

    x: tuple[float, float] = (-350e-6, 350e-6)
    y: tuple[float, float] = (50e-6, 500e-6)

    def sample(self, n: int = 41) -> NDArray[np.float64]:
        """An n×n grid of points covering the rectangle, (n², 2)."""
        xx, yy = np.meshgrid(np.linspace(*self.x, n), np.linspace(*self.y, n))
        return np.column_stack([xx.ravel(), yy.ravel()])

    def corners(self) -> NDArray[np.float64]:
        """The four corners (4, 2)."""
        (x0, x1), (y0, y1) = self.x, self.y
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def stage_mapping(
    actuator_origin: tuple[float, float],
    work_origin: tuple[float, float],
    rotation: float = 0.0,
    scale: tuple[float, float] = (1.0, 1.0),
    skew: float = 0.0,
    mirror_x: bool = False,
    perspective: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float64]:
    """Homography M (actuator m → work m): X at `actuator_origin` lands on `work_origin`.

    Stage axes are scaled, skewed by `skew` (rad), optionally mirrored in X, rotated by
    `rotation` (rad), and the result gets a mild perspective term (1/m) about `work_origin`.
    """
    t_a = np.array([[1, 0, -actuator_origin[0]], [0, 1, -actuator_origin[1]], [0, 0, 1.0]])
    m = -1.0 if mirror_x else 1.0
    a = np.array([[m * scale[0], scale[1] * math.sin(skew), 0],
                  [0, scale[1] * math.cos(skew), 0], [0, 0, 1.0]])
    c, s = math.cos(rotation), math.sin(rotation)
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    p = np.array([[1, 0, 0], [0, 1, 0], [perspective[0], perspective[1], 1.0]])
    t_w = np.array([[1, 0, work_origin[0]], [0, 1, work_origin[1]], [0, 0, 1.0]])
    return np.asarray(t_w @ p @ r @ a @ t_a)


def default_mappings() -> tuple[NDArray[np.float64], ...]:
    """Three plausible stage mappings: a few degrees, a few 0.1 % of scale, one mirrored.

    The work origin's neighbourhood is reached with the stages near their reference mark:
    the station's actuator frame counts positions from the mark, in the middle of the
    ±travel/2 range (docs/station.md), so a calibration of this rig drives `--station sim`.
    """
    mid = (0.0, 0.0)  # the reference mark, the middle of the ±9 mm travel
    return (
        stage_mapping(mid, (-15e-6, 260e-6), math.radians(2.0), (1.004, 0.997),
                      math.radians(0.3), False, (25.0, -15.0)),
        stage_mapping(mid, (10e-6, 240e-6), math.radians(-1.5), (0.996, 1.003),
                      math.radians(-0.2), False, (-20.0, 20.0)),
        stage_mapping(mid, (5e-6, 255e-6), math.radians(181.0), (1.002, 1.001),
                      math.radians(0.4), True, (15.0, 25.0)),
    )


class SyntheticRig:
    """Stages and a synthetic camera sharing one ground truth; implements `FingerStage`.

    `stage_noise` (m, RMS) perturbs each reached position like a stage repeatability;
    `layout`, if given, draws each finger's tip holder (defocused) behind its fibre. The
    object can be put in view by setting `body` and `pose` before snapping.
    """

    def __init__(
        self,
        mappings: Sequence[ArrayLike] | None = None,
        camera_model: CameraModel | None = None,
        optics: Optics | None = None,
        tip_radius: float = 3.5e-6,
        park_work: ArrayLike = ((-430e-6, 570e-6), (430e-6, 570e-6), (0.0, 570e-6)),
        stage_noise: float = 0.0,
        seed: int | None = 0,
        layout: StationLayout | None = None,
    ) -> None:
        self.mappings = tuple(np.asarray(m, dtype=float) for m in (mappings or default_mappings()))
        for k, m in enumerate(self.mappings):
            if m.shape != (3, 3) or not np.all(np.isfinite(m)):
                raise InputError(f"mappings[{k}]", m.shape, "must be a finite 3×3 matrix")
        self.camera_model = camera_model or CameraModel()
        self.tip_radius = tip_radius
        self.stage_noise = stage_noise
        self.body: Body | None = None
        self.pose = Pose()
        self.layout = layout
        self._rng = np.random.default_rng(checked_seed(seed))
        park = np.asarray(park_work, dtype=float).reshape(-1, 2)
        if len(park) != len(self.mappings):
            raise InputError("park_work", len(park), "must give one position per finger")
        self.park_actuator = np.array(
            [homogeneous_apply(np.linalg.inv(m), p) for m, p in zip(self.mappings, park,
                                                                     strict=True)])
        self._tips = park.copy()
        self.camera = SyntheticCamera(self.view, self.camera_model, optics,
                                      None if seed is None else seed + 1)
        self.moves = 0

    @property
    def finger_count(self) -> int:
        """Number of fingers."""
        return len(self.mappings)

    def move_finger_to(self, finger: int, xy_actuator: ArrayLike) -> None:
        """Move `finger` (index) to actuator position (X, Y) m; its tip goes to M_i(X)."""
        if not (isinstance(finger, int | np.integer) and 0 <= finger < self.finger_count):
            raise InputError("finger", finger, f"must be an index 0..{self.finger_count - 1}")
        p = np.asarray(xy_actuator, dtype=float).reshape(2)
        if not np.all(np.isfinite(p)):
            raise InputError("stage position", tuple(p), "must be finite")
        tip = homogeneous_apply(self.mappings[finger], p)
        if self.stage_noise > 0:
            tip = tip + self._rng.normal(0.0, self.stage_noise, 2)
        self._tips[finger] = tip
        self.moves += 1

    def tips(self) -> NDArray[np.float64]:
        """True tip positions (F, 2) in the work frame (m)."""
        return self._tips.copy()

    def view(self) -> StationView:
        """The current station view for the synthetic camera."""
        supports = support_triangles(self.layout, self._tips) if self.layout else ()
        return StationView.of(self._tips, self.tip_radius, self.body, self.pose, supports)

    def true_calibration(self) -> Calibration:
        """The exact calibration: H_i = C M_i (eq. (18)) and the true camera model."""
        c = self.camera_model.work_to_image_matrix
        fingers = []
        for m in self.mappings:
            h = c @ m
            fingers.append(FingerCalibration(h / h[2, 2]))
        return Calibration(self.camera_model, tuple(fingers), "")

    def grids(self, shape: tuple[int, int] = (7, 7),
              workspace: Workspace | None = None) -> list[NDArray[np.float64]]:
        """Per-finger actuator grids whose image covers `workspace` (serpentine order)."""
        ws = workspace or Workspace()
        out = []
        for m in self.mappings:
            a = homogeneous_apply(np.linalg.inv(m), ws.corners())
            lo, hi = a.min(axis=0), a.max(axis=0)
            g = Grid(((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2), (hi[0] - lo[0], hi[1] - lo[1]),
                     shape)
            out.append(g.points())
        return out
