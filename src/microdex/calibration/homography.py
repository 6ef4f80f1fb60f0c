"""Homographies between a finger's actuator frame and the image, eqs. (18)–(19).

Estimation is the normalised direct linear transform (Hartley): both point sets are
translated to their centroid and scaled to a mean distance of √2, the DLT is solved by SVD
there and the result de-normalised. Outliers are rejected by OpenCV's RANSAC or LMedS on the
normalised points; the inliers are then refit by DLT and polished by Levenberg–Marquardt on
the reprojection error in pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from microdex.errors import InputError
from microdex.vision.camera_model import homogeneous_apply

Method = Literal["ransac", "lmeds", "none"]
_COLLINEAR = 1e-6  # relative smallest singular value of the centred points


@dataclass(frozen=True, eq=False)
class HomographyFit:
    """A fitted H (actuator → image, eq. (18)) with its per-point reprojection residuals (px).

    `residuals_px[k]` is |H X_k − x_k| for every input point, outliers included; `inliers`
    marks the points used in the fit and `rms_px` is the RMS residual over them.
    """

    matrix: NDArray[np.float64]
    residuals_px: NDArray[np.float64]
    inliers: NDArray[np.bool_]
    rms_px: float

    @property
    def inlier_count(self) -> int:
        """Number of points kept in the fit."""
        return int(self.inliers.sum())


def apply_homography(h: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Map actuator points (..., 2) to the image: (x, y, 1)ᵀ ~ H (X, Y, 1)ᵀ, eq. (18)."""
    return homogeneous_apply(_as_matrix(h), points)


def invert_homography(h: ArrayLike) -> NDArray[np.float64]:
    """H⁻¹, scaled so that its [2, 2] entry is 1 when possible, eq. (19)."""
    m = _as_matrix(h)
    inv = np.asarray(np.linalg.inv(m), dtype=float)
    return inv / inv[2, 2] if abs(inv[2, 2]) > 1e-12 else inv


def apply_inverse_homography(h: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Map image points (..., 2) to the actuator frame: (X, Y, 1)ᵀ ~ H⁻¹ (x, y, 1)ᵀ, eq. (19)."""
    return homogeneous_apply(invert_homography(h), points)


def _as_matrix(h: ArrayLike) -> NDArray[np.float64]:
    m = np.asarray(h, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputError("homography", m.shape, "must be a 3×3 matrix of finite numbers")
    if is_singular(m):
        raise InputError("homography", "matrix", "is singular and cannot be inverted, eq. (19)")
    return m


def is_singular(m: NDArray[np.float64]) -> bool:
    """A 3×3 matrix too close to singular to invert: |det| below 1e-300 or condition number
    above 1e15. A homography is defined up to scale, so a determinant that overflows is no
    reason; a NaN from overflowing entries is."""
    with np.errstate(all="ignore"):
        return not abs(np.linalg.det(m)) >= 1e-300 or not np.linalg.cond(m) <= 1e15


def normalisation(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hartley's similarity T: centroid to the origin, mean distance to √2."""
    c = points.mean(axis=0)
    d = float(np.mean(np.hypot(points[:, 0] - c[0], points[:, 1] - c[1])))
    s = math.sqrt(2.0) / d
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def check_points(actuator: ArrayLike, image: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Validate two matching (N, 2) point sets for eq. (18); InputError names what is wrong."""
    a = np.asarray(actuator, dtype=float)
    b = np.asarray(image, dtype=float)
    for name, p in (("actuator points", a), ("image points", b)):
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(name, p.shape, "must be an (N, 2) array")
        if not np.all(np.isfinite(p)):
            bad = int((~np.isfinite(p)).any(axis=1).sum())
            raise InputError(name, f"{bad} non-finite", "must all be finite numbers (no NaN)")
    if len(a) != len(b):
        raise InputError("image points", len(b), f"must match the {len(a)} actuator points")
    if len(a) < 4:
        raise InputError("points", len(a), "are too few: a homography needs at least 4, eq. (18)")
    for name, p in (("actuator points", a), ("image points", b)):
        sv = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
        if sv[0] == 0 or sv[1] / sv[0] < _COLLINEAR:
            raise InputError(name, f"{len(p)} points", "are collinear (degenerate grid)")
    return a, b


def dlt(actuator: NDArray[np.float64], image: NDArray[np.float64]) -> NDArray[np.float64]:
    """Normalised DLT estimate of H in eq. (18) from ≥ 4 correspondences, H[2, 2] = 1."""
    ta, tb = normalisation(actuator), normalisation(image)
    pa = homogeneous_apply(ta, actuator)
    pb = homogeneous_apply(tb, image)
    n = len(pa)
    rows = np.zeros((2 * n, 9))
    x, y = pa[:, 0], pa[:, 1]
    u, v = pb[:, 0], pb[:, 1]
    one, zero = np.ones(n), np.zeros(n)
    rows[0::2] = np.stack([-x, -y, -one, zero, zero, zero, u * x, u * y, u], axis=1)
    rows[1::2] = np.stack([zero, zero, zero, -x, -y, -one, v * x, v * y, v], axis=1)
    # the null vector is the last of 9 right singular vectors: four points give 8 rows only
    _, _, vt = np.linalg.svd(rows, full_matrices=2 * n < 9)
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(tb) @ hn @ ta
    return np.asarray(h / h[2, 2])


def reprojection_residuals(
    h: ArrayLike, actuator: ArrayLike, image: ArrayLike
) -> NDArray[np.float64]:
    """|H X_k − x_k| in pixels for each correspondence, eq. (18)."""
    d = apply_homography(h, actuator) - np.asarray(image, dtype=float)
    return np.asarray(np.hypot(d[:, 0], d[:, 1]))


def _polish(h: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
            ) -> NDArray[np.float64]:
    """Levenberg–Marquardt on the pixel reprojection error, parameterised in normalised frames.
    Four points determine H: their DLT is exact, and has nothing to polish (8 residuals
    for 9 parameters, which LM refuses)."""
    if len(a) <= 4:
        return h / h[2, 2]
    ta, tb = normalisation(a), normalisation(b)
    pa = homogeneous_apply(ta, a)
    hn = tb @ h @ np.linalg.inv(ta)
    hn = hn / np.linalg.norm(hn)
    tb_inv = np.asarray(np.linalg.inv(tb), dtype=float)

    def res(p: NDArray[np.float64]) -> NDArray[np.float64]:
        m = p.reshape(3, 3)
        q = homogeneous_apply(m, pa)
        return np.asarray((homogeneous_apply(tb_inv, q) - b).ravel())

    sol = least_squares(res, hn.ravel(), method="lm", xtol=1e-14, ftol=1e-14)
    out = np.linalg.inv(tb) @ sol.x.reshape(3, 3) @ ta
    return np.asarray(out / out[2, 2])


def fit_homography(
    actuator: ArrayLike,
    image: ArrayLike,
    method: Method = "ransac",
    threshold_px: float = 2.0,
) -> HomographyFit:
    """Estimate H of eq. (18) from stage positions (m) and image points (px).

    `method` picks outlier rejection ("ransac" with `threshold_px`, "lmeds", or "none").
    Raises InputError on degenerate input: fewer than 4 points, NaNs, mismatched shapes,
    collinear points, or too few inliers left.
    """
    if method not in ("ransac", "lmeds", "none"):
        raise InputError("method", method, "must be 'ransac', 'lmeds' or 'none'")
    a, b = check_points(actuator, image)
    if not (math.isfinite(threshold_px) and threshold_px > 0):
        raise InputError("threshold_px", threshold_px, "must be a positive number of pixels")
    inliers = np.ones(len(a), dtype=bool)
    if method != "none" and len(a) > 4:
        ta, tb = normalisation(a), normalisation(b)
        na = homogeneous_apply(ta, a).astype(np.float64)
        nb = homogeneous_apply(tb, b).astype(np.float64)
        flag = cv2.RANSAC if method == "ransac" else cv2.LMEDS
        hn, mask = cv2.findHomography(
            na, nb, flag, ransacReprojThreshold=threshold_px * tb[0, 0], maxIters=5000,
            confidence=0.999,
        )
        if hn is None or mask is None:
            raise InputError("points", len(a), "admit no consistent homography, eq. (18)")
        h0 = np.asarray(np.linalg.inv(tb) @ hn @ ta, dtype=float)
        # Inliers judged in pixels against the robust estimate, with the same threshold.
        r0 = reprojection_residuals(h0 / h0[2, 2], a, b)
        inliers = r0 < threshold_px if method == "ransac" else mask.ravel().astype(bool)
    if inliers.sum() < 4:
        raise InputError("inliers", int(inliers.sum()), "are too few (need 4) for eq. (18)")
    check_points(a[inliers], b[inliers])
    h = _polish(dlt(a[inliers], b[inliers]), a[inliers], b[inliers])
    res = reprojection_residuals(h, a, b)
    if method == "ransac":  # one more pass: inliers of the refined fit
        again = res < threshold_px
        if again.sum() >= 4 and not np.array_equal(again, inliers):
            inliers = again
            h = _polish(dlt(a[inliers], b[inliers]), a[inliers], b[inliers])
            res = reprojection_residuals(h, a, b)
    rms = float(np.sqrt(np.mean(res[inliers] ** 2)))
    return HomographyFit(h, res, inliers, rms)
