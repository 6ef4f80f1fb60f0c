"""What the supervisor reads from one frame: the object's pose, the fibre tips and the
forces f(B + c − F) on the object, where c is each finger's tare (the tip offset of its free
fibre, which holds the calibration's error and the fibre's tilt)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.mechanics.fibre import FibreLaw
from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.vision.estimate import StageCameraMap, contact_force, estimate_state

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Observation:
    """One frame's measurement, exposed at `t`. `pose` is None when the object is not seen
    (`object_reason` says why); tips and forces (3, 2) are NaN rows for a lost tip
    (`lost[i]` the reason, "" when tracked); `force_sigma` (3,) the RMS σ of each force."""

    t: float
    pose: Pose | None
    object_reason: str
    base: Array
    tips: Array
    forces: Array
    force_sigma: Array
    lost: tuple[str, ...]

    def to_log(self) -> dict[str, Any]:
        """The JSON-ready record of the run log (µm, degrees, µN)."""
        def um(a: Array) -> list[list[float | None]]:
            return [[None if not math.isfinite(v) else round(v * 1e6, 4) for v in row]
                    for row in np.asarray(a).reshape(-1, 2)]

        pose = None if self.pose is None else {
            "x_um": round(self.pose.x * 1e6, 4), "y_um": round(self.pose.y * 1e6, 4),
            "theta_deg": round(math.degrees(self.pose.theta), 5)}
        return {"t": round(self.t, 6), "pose": pose, "object_reason": self.object_reason,
                "tips_um": um(self.tips), "forces_uN": um(self.forces),
                "force_sigma_uN": [None if not math.isfinite(s) else round(s * 1e6, 4)
                                   for s in self.force_sigma],
                "lost": list(self.lost)}


def unwrap(theta: float, reference: float, period: float) -> float:
    """The angle equal to `theta` modulo `period` nearest to `reference` (a square's pose is
    seen modulo 90°)."""
    return reference + (theta - reference + period / 2) % period - period / 2


def observe(image: NDArray[np.generic], stage: Array, t: float, calibration: StageCameraMap,
            scene: Scene, law: FibreLaw, tare: Array, expected_theta: float) -> Observation:
    """Estimate the state in `image` (the vision estimator, `estimate_state`) and the
    forces with the tare added to the bases (eq. (1) or the elastica, by `law`)."""
    est = estimate_state(image, calibration, stage, scene, law)
    n = FINGER_COUNT
    tips = np.full((n, 2), math.nan)
    forces = np.full((n, 2), math.nan)
    sigma = np.full(n, math.nan)
    base = np.array([f.base for f in est.fingers]) + tare
    lost = []
    for i, f in enumerate(est.fingers):
        lost.append(f.track.reason if not f.track.tracked else "")
        if f.track.tracked:
            tips[i] = f.tip
            forces[i], cov = contact_force(law, base[i], f.tip, f.tip_cov)
            sigma[i] = math.sqrt(max(float(np.trace(cov)), 0.0) / 2)
    pose = None
    if est.detection is not None:
        p = est.detection.pose
        pose = Pose(p.x, p.y, unwrap(p.theta, expected_theta, est.detection.period))
    return Observation(t, pose, est.object_reason, base, tips, forces, sigma, tuple(lost))
