"""The camera model: work frame W (metres, y up) to image pixels (y down)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.model.camera import PIXEL_PITCH, check_magnification

MAX_SIDE_PX = 8192
"""Widest and tallest frame accepted (px): 67 megapixels, more than this field's sensors;
a frame is rendered and searched whole, so a larger one only exhausts memory."""


def _finite_positive(field: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(field, value, "must be a finite positive number")


def homogeneous_apply(h: NDArray[np.float64], points: ArrayLike) -> NDArray[np.float64]:
    """Apply a 3×3 projective map to points (..., 2): p' ~ H p in homogeneous coordinates."""
    p = np.asarray(points, dtype=float)
    x, y = p[..., 0], p[..., 1]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    out = np.empty_like(p)
    out[..., 0] = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w
    out[..., 1] = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w
    return out


@dataclass(frozen=True)
class CameraModel:
    """A front camera looking along -z at the plane of manipulation.

    The object-plane pixel size is `pixel_pitch / magnification` (4.65 µm / 5 = 0.93 µm).
    `origin_px` is the image position of the work origin (on the substrate line), `roll` the
    camera's rotation about its axis (rad, CCW in W). Pixel centres are at integer
    coordinates (OpenCV convention); image u goes right, v goes down.
    """

    width: int = 1024
    height: int = 768
    magnification: float = 5.0
    pixel_pitch: float = PIXEL_PITCH
    origin_px: tuple[float, float] = (511.5, 640.0)
    roll: float = 0.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v > 0):
                raise InputError(f"camera.{name}", v, "must be a positive integer")
            if v > MAX_SIDE_PX:
                raise InputError(f"camera.{name}", v, f"must be at most {MAX_SIDE_PX} px")
        _finite_positive("camera.magnification", self.magnification)
        _finite_positive("camera.pixel_pitch", self.pixel_pitch)
        check_magnification(self.magnification, self.pixel_pitch)
        if len(self.origin_px) != 2 or not all(math.isfinite(c) for c in self.origin_px):
            raise InputError("camera.origin_px", self.origin_px, "must be two finite numbers")
        if not math.isfinite(self.roll):
            raise InputError("camera.roll", self.roll, "must be a finite number")

    @property
    def metres_per_pixel(self) -> float:
        """Size of one pixel in the object plane (m)."""
        return self.pixel_pitch / self.magnification

    @cached_property
    def work_to_image_matrix(self) -> NDArray[np.float64]:
        """3×3 matrix C with [u, v, 1] ~ C [x, y, 1] (a similarity with a y flip)."""
        k = 1.0 / self.metres_per_pixel
        c, s = math.cos(self.roll), math.sin(self.roll)
        u0, v0 = self.origin_px
        return np.array([[k * c, -k * s, u0], [-k * s, -k * c, v0], [0.0, 0.0, 1.0]])

    @cached_property
    def image_to_work_matrix(self) -> NDArray[np.float64]:
        """Inverse of `work_to_image_matrix`."""
        return np.asarray(np.linalg.inv(self.work_to_image_matrix), dtype=float)

    def work_to_image(self, points: ArrayLike) -> NDArray[np.float64]:
        """Work-frame points (..., 2) in metres to image pixels (..., 2)."""
        return homogeneous_apply(self.work_to_image_matrix, points)

    def image_to_work(self, points: ArrayLike) -> NDArray[np.float64]:
        """Image pixels (..., 2) to work-frame points (..., 2) in metres."""
        return homogeneous_apply(self.image_to_work_matrix, points)

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready description (units in the key names)."""
        return {
            "width_px": self.width,
            "height_px": self.height,
            "magnification": self.magnification,
            "pixel_pitch_m": self.pixel_pitch,
            "origin_px": [float(self.origin_px[0]), float(self.origin_px[1])],
            "roll_rad": self.roll,
        }
