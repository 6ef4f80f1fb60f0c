"""A station calibration: per-finger H_i (actuator → image, eq. (18)) and image → work.

Composition: work → actuator is H_i⁻¹ C (eq. (19) after the camera model C), actuator → work
is C⁻¹ H_i. A plan's base positions (work frame) thus become per-finger stage set-points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.calibration.homography import HomographyFit, invert_homography
from microdex.errors import InputError
from microdex.vision.camera_model import CameraModel, homogeneous_apply


@dataclass(frozen=True, eq=False)
class FingerCalibration:
    """H_i of one finger (actuator metres → image pixels, eq. (18)) and how well it fits.

    `actuator` (N, 2, m) and `image` (N, 2, px) are the grid correspondences it came from,
    `residuals_px` their reprojection errors, `inliers` those used; both may be empty.
    """

    homography: NDArray[np.float64]
    rms_px: float = 0.0
    residuals_px: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    inliers: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    actuator: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    image: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def from_fit(
        cls, fit: HomographyFit, actuator: ArrayLike, image: ArrayLike
    ) -> FingerCalibration:
        """Wrap a `HomographyFit` with the points it was fitted on."""
        return cls(fit.matrix, fit.rms_px, fit.residuals_px, fit.inliers,
                   np.asarray(actuator, dtype=float), np.asarray(image, dtype=float))


@dataclass(frozen=True, eq=False)
class Calibration:
    """The camera model plus one `FingerCalibration` per finger (index 0, 1, 2).

    `date` is an ISO-8601 timestamp (UTC) of when the calibration was made.
    """

    camera: CameraModel
    fingers: tuple[FingerCalibration, ...]
    date: str = ""

    def _h(self, finger: int) -> NDArray[np.float64]:
        if not (isinstance(finger, int | np.integer) and 0 <= finger < len(self.fingers)):
            raise InputError("finger", finger, f"must be an index 0..{len(self.fingers) - 1}")
        return self.fingers[finger].homography

    def actuator_to_image(self, finger: int, points: ArrayLike) -> NDArray[np.float64]:
        """Stage positions (..., 2, m) of `finger` to image pixels, eq. (18)."""
        return homogeneous_apply(self._h(finger), points)

    def work_to_actuator(self, finger: int, points: ArrayLike) -> NDArray[np.float64]:
        """Work-frame positions (..., 2, m) to stage set-points of `finger`: H_i⁻¹ C, eq. (19)."""
        m = invert_homography(self._h(finger)) @ self.camera.work_to_image_matrix
        return homogeneous_apply(m, points)

    def actuator_to_work(self, finger: int, points: ArrayLike) -> NDArray[np.float64]:
        """Stage positions of `finger` (..., 2, m) to the work frame: C⁻¹ H_i, eq. (18)."""
        m = self.camera.image_to_work_matrix @ self._h(finger)
        return homogeneous_apply(m, points)

    def plan_to_actuator(self, base: ArrayLike) -> NDArray[np.float64]:
        """Base trajectories (N, F, 2) in the work frame to per-finger stage set-points."""
        b = _check_base(base, len(self.fingers))
        out = np.empty_like(b)
        for i in range(b.shape[1]):
            out[:, i] = self.work_to_actuator(i, b[:, i])
        return out

    def actuator_to_plan(self, actuator: ArrayLike) -> NDArray[np.float64]:
        """Per-finger stage positions (N, F, 2) back to base positions in the work frame."""
        a = _check_base(actuator, len(self.fingers))
        out = np.empty_like(a)
        for i in range(a.shape[1]):
            out[:, i] = self.actuator_to_work(i, a[:, i])
        return out

    @property
    def rms_px(self) -> tuple[float, ...]:
        """Reprojection RMS of each finger (px)."""
        return tuple(f.rms_px for f in self.fingers)


def _check_base(base: ArrayLike, fingers: int) -> NDArray[np.float64]:
    b = np.asarray(base, dtype=float)
    if b.ndim != 3 or b.shape[1] != fingers or b.shape[2] != 2:
        raise InputError("base", b.shape, f"must be an (N, {fingers}, 2) array")
    return b


def reached_positions(
    true: Calibration, estimated: Calibration, base: ArrayLike
) -> NDArray[np.float64]:
    """Where bases commanded at work positions `base` (N, F, 2) really go.

    The stage set-points come from the estimated calibration (eq. (19)), the motion they
    produce is seen through the true one: true.actuator_to_work(est.work_to_actuator(p)).
    """
    return true.actuator_to_plan(estimated.plan_to_actuator(base))


def base_offsets(
    true: Calibration, estimated: Calibration, base: ArrayLike
) -> NDArray[np.float64]:
    """Calibration error as a base-offset perturbation (N, F, 2): reached − commanded (m)."""
    b = np.asarray(base, dtype=float)
    return reached_positions(true, estimated, b) - b


def mapping_error(
    true: Calibration, estimated: Calibration, finger: int, points: ArrayLike
) -> NDArray[np.float64]:
    """|reached − commanded| (m) at work positions `points` (..., 2) for one finger."""
    p = np.asarray(points, dtype=float)
    d = true.actuator_to_work(finger, estimated.work_to_actuator(finger, p)) - p
    return np.asarray(np.hypot(d[..., 0], d[..., 1]))
