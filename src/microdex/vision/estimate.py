"""The vision estimator: object pose, fibre tips and contact forces from one frame.

Each finger's base B_i is its stage position seen through its calibration (C⁻¹ H_i,
eq. (18)); its tip F_i is tracked in the image (`track`) and mapped to the work frame by the
camera model; the fibre's force on the object is f(B_i − F_i) by the fibre law in use
(eq. (1), F = k |d| for the linear law). The force's covariance is J (Σ_tip + Σ_base) Jᵀ with
J = ∂f/∂d, Σ_tip from the tip fit (pixel noise) and Σ_base from the calibration's
reprojection RMS. The object is segmented in the flat-fielded frame, its edges located in
the frame itself, and its measured sides checked against the body: a wrong camera model is
an error, not a scaled pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.mechanics.fibre import FibreLaw, scene_fibre_law
from microdex.model import Pose, Scene
from microdex.vision.camera_model import CameraModel
from microdex.vision.flatfield import flat_field
from microdex.vision.objects import ObjectDetection, detect_object_pose
from microdex.vision.track import TipTrack, max_bending, tip_radius_px, track_tips

SIDE_TOLERANCE = 0.05  # relative mismatch of a measured side against the body's


class FingerFit(Protocol):
    """One finger's homography fit: its reprojection RMS (px)."""

    @property
    def rms_px(self) -> float: ...


class StageCameraMap(Protocol):
    """What the estimator needs of a calibration (microdex.calibration.Calibration): the
    camera model and each finger's stage → image and stage → work maps, eq. (18)."""

    @property
    def camera(self) -> CameraModel: ...

    @property
    def fingers(self) -> Sequence[FingerFit]: ...

    def actuator_to_image(self, finger: int, points: ArrayLike) -> NDArray[np.float64]: ...

    def actuator_to_work(self, finger: int, points: ArrayLike) -> NDArray[np.float64]: ...


@dataclass(frozen=True, eq=False)
class FingerEstimate:
    """One finger: its base and tip in W (m), the force on the object (N) and covariances.

    `tip`, `force` and their covariances are NaN when the tip is lost (see `track.reason`).
    """

    finger: int
    base: NDArray[np.float64]
    tip: NDArray[np.float64]
    tip_cov: NDArray[np.float64]
    force: NDArray[np.float64]
    force_cov: NDArray[np.float64]
    track: TipTrack

    @property
    def force_sigma(self) -> NDArray[np.float64]:
        """Standard deviations (σx, σy) of `force` (N)."""
        return np.sqrt(np.diag(self.force_cov))


@dataclass(frozen=True, eq=False)
class VisionEstimate:
    """What one frame shows: the object (None if not found, then `object_reason`) and the
    fingers."""

    detection: ObjectDetection | None
    fingers: tuple[FingerEstimate, ...]
    object_reason: str = ""

    @property
    def pose(self) -> Pose | None:
        """The object's pose in W, or None."""
        return None if self.detection is None else self.detection.pose

    @property
    def forces(self) -> NDArray[np.float64]:
        """Forces (F, 2) of the fingers on the object (N), NaN rows for lost tips."""
        return np.array([f.force for f in self.fingers]).reshape(-1, 2)


def _pixel_jacobian(camera: CameraModel, uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """∂(work)/∂(u, v) at a pixel (2×2, m/px), by central differences of the camera map."""
    e = np.eye(2) * 0.5
    return np.column_stack([camera.image_to_work(uv + e[k]) - camera.image_to_work(uv - e[k])
                            for k in range(2)])


def contact_force(law: FibreLaw, base: NDArray[np.float64], tip: NDArray[np.float64],
                  cov_d: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                       NDArray[np.float64]]:
    """Force f(d) of the fibre with d = base − tip (eq. (1), or the elastica) and its
    covariance J Σ_d Jᵀ, J = a I + c d dᵀ the law's tangent stiffness."""
    d = base - tip
    fx, fy, a, c = law.spring(float(d[0]), float(d[1]))
    jac = a * np.eye(2) + c * np.outer(d, d)
    return np.array([fx, fy]), jac @ cov_d @ jac.T


def check_sides(detection: ObjectDetection, scene: Scene) -> None:
    """InputError when the measured sides are not the body's (within `SIDE_TOLERANCE`)."""
    body = np.sort(np.asarray(scene.body.edge_lengths, dtype=float))
    seen = np.sort(np.asarray(detection.side_lengths, dtype=float))
    if len(body) != len(seen):
        return
    worst = int(np.argmax(np.abs(seen / body - 1.0)))
    if abs(seen[worst] / body[worst] - 1.0) > SIDE_TOLERANCE:
        raise InputError("camera model", f"side {seen[worst] * 1e6:.1f} µm",
                         f"measured against the body's {body[worst] * 1e6:.1f} µm (more than "
                         f"{SIDE_TOLERANCE:.0%} off): the magnification or pixel pitch is wrong")


def estimate_state(
    image: NDArray[np.generic],
    calibration: StageCameraMap,
    stage: ArrayLike,
    scene: Scene,
    law: FibreLaw | None = None,
    last_tips_px: ArrayLike | None = None,
) -> VisionEstimate:
    """The object's pose, each tip and each contact force from one frame.

    `stage` (F, 2, m) are the fingers' stage positions; tips are searched around their
    bases (within the largest bending, eq. (13a)) or, if given, around `last_tips_px`
    (F, 2, px; NaN rows fall back to the base). `law` defaults to the scene's fibre law.
    """
    cam = calibration.camera
    st = np.asarray(stage, dtype=float)
    n = len(calibration.fingers)
    if st.shape != (n, 2) or not np.all(np.isfinite(st)):
        raise InputError("stage", st.shape, f"must be ({n}, 2) finite stage positions (m)")
    fibre = law or scene_fibre_law(scene)
    r_px = tip_radius_px(scene.finger, cam)
    base_px = np.array([calibration.actuator_to_image(i, st[i]) for i in range(n)])
    search = max_bending(scene.finger) / cam.metres_per_pixel + 2 * r_px
    if last_tips_px is None:
        tracks = track_tips(image, base_px, r_px, search)
    else:
        last = np.asarray(last_tips_px, dtype=float).reshape(n, 2)
        known = np.all(np.isfinite(last), axis=1)
        pred = np.where(known[:, None], last, base_px)
        near = track_tips(image, pred, r_px, 3 * r_px + 10)
        far = track_tips(image, base_px, r_px, search) if not known.all() else near
        tracks = tuple(near[i] if known[i] else far[i] for i in range(n))
    fingers = []
    for i, tr in enumerate(tracks):
        base = calibration.actuator_to_work(i, st[i])
        cal_px = calibration.fingers[i].rms_px
        m = _pixel_jacobian(cam, base_px[i])
        cov_base = m @ (np.eye(2) * cal_px**2) @ m.T
        if tr.tracked:
            m = _pixel_jacobian(cam, tr.uv)
            tip = cam.image_to_work(tr.uv)
            cov_tip = m @ tr.cov_px @ m.T
            force, cov_f = contact_force(fibre, base, tip, cov_tip + cov_base)
        else:
            tip = force = np.full(2, math.nan)
            cov_tip = cov_f = np.full((2, 2), math.nan)
        fingers.append(FingerEstimate(i, base, tip, cov_tip, force, cov_f, tr))
    try:
        det = detect_object_pose(image, cam, scene.body, scene.substrate.level,
                                 tip_radius_px=r_px,
                                 segment_image=flat_field(image))
    except InputError as e:
        if e.field == "camera model":
            raise
        return VisionEstimate(None, tuple(fingers), str(e))
    check_sides(det, scene)
    return VisionEstimate(det, tuple(fingers))
