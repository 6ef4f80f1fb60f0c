"""How much faster a stage axis moves than the work-frame axes, through a calibration.

A plan is timed in the work frame with each axis at most at the stages' speed v; finger i's
stages follow a = G_i(p), G_i = H_i⁻¹ C (eq. (19)), so axis k moves at
|Σ_j J_kj ṗ_j| ≤ v Σ_j |J_kj|, J = ∂a/∂p. A turned or scaled stage needs up to that gain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from microdex.calibration.frames import Calibration
from microdex.calibration.homography import invert_homography


def axis_speed_gain(cal: Calibration, finger: int, points: ArrayLike) -> float:
    """The largest Σ_j |∂a_k/∂p_j| over stage axes k and work points `points` (N, 2, m).

    For the homography G = H⁻¹ C of eq. (19), a = (G₁·p̃, G₂·p̃)/(G₃·p̃) with p̃ = (x, y, 1),
    so ∂a_k/∂p_j = (G_kj − a_k G_3j)/(G₃·p̃); inf if a point is on G's line at infinity.
    """
    g = invert_homography(cal.fingers[finger].homography) @ cal.camera.work_to_image_matrix
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    ph = np.column_stack([p, np.ones(len(p))])
    w = ph @ g[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (ph @ g[:2].T) / w[:, None]
        jac = (g[None, :2, :2] - a[:, :, None] * g[None, 2, :2]) / w[:, None, None]
    gain = np.abs(jac).sum(axis=2).max(axis=1)
    return float(np.where(np.isfinite(gain), gain, np.inf).max())
