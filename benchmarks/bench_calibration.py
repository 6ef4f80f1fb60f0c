"""Calibration and vision timings (medians) and accuracies against the synthetic ground truth.

Run: .venv/bin/python benchmarks/bench_calibration.py
"""

from __future__ import annotations

import math

import numpy as np
from medians import median_time

from microdex.calibration import (
    Calibration,
    SyntheticRig,
    Workspace,
    calibrate_station,
    fit_homography,
    mapping_error,
)
from microdex.model import Body, Pose
from microdex.vision import (
    CameraModel,
    Optics,
    StationView,
    detect_object_pose,
    detect_tips,
    refine_tip,
    render,
)

UM = 1e-6


def main() -> None:
    cam = CameraModel()
    r_px = 3.5 * UM / cam.metres_per_pixel
    rng = np.random.default_rng(0)

    def full() -> tuple[SyntheticRig, Calibration]:
        rig = SyntheticRig(seed=int(rng.integers(1 << 30)))
        return rig, calibrate_station(rig, rig.camera, rig.grids((7, 7)), rig.camera_model,
                                      park=rig.park_actuator)

    t_full = median_time(full, 3)
    rig, cal = full()
    true = rig.true_calibration()
    ws = Workspace().sample(41)
    det = [f.image - true.actuator_to_image(i, f.actuator) for i, f in enumerate(cal.fingers)]
    det_rms = math.sqrt(float(np.mean([np.sum(d**2, axis=1).mean() for d in det])))
    worst = max(float(mapping_error(true, cal, i, ws).max()) for i in range(3))

    tips = np.array([[-200 * UM, 300 * UM], [10 * UM, 250 * UM], [230 * UM, 320 * UM]])
    img = render(StationView.of(tips), cam, Optics(), rng)
    t_detect = median_time(lambda: detect_tips(img, r_px), 50)
    guess = cam.work_to_image(tips[1]) + 0.7
    t_refine = median_time(lambda: refine_tip(img, guess, r_px), 200)
    t_render = median_time(lambda: render(StationView.of(tips), cam, Optics(), rng), 20)

    body = Body.square(220 * UM, 100 * UM)
    pose = Pose(20 * UM, 250 * UM, math.radians(27))
    obj = render(StationView.of(body=body, pose=pose), cam, Optics(), rng)
    t_pose = median_time(lambda: detect_object_pose(obj, cam, body), 20)
    est = detect_object_pose(obj, cam, body).pose

    grid = rig.grids((7, 7))[0]
    pts = true.actuator_to_image(0, grid) + rng.normal(0, 0.5 / math.sqrt(2), grid.shape)
    t_fit = median_time(lambda: fit_homography(grid, pts), 50)

    print("calibration and vision benchmark (synthetic, 1024x768, x5, 4.65 um pixels)")
    print(f"  full 3-finger 7x7 grid calibration  median {t_full:8.3f} s   (147 frames)")
    print(f"  one tip detection (whole image)     median {t_detect * 1e3:8.2f} ms")
    print(f"  one tip refinement (sub-pixel)      median {t_refine * 1e3:8.3f} ms")
    print(f"  render one synthetic frame          median {t_render * 1e3:8.2f} ms")
    print(f"  object pose detection               median {t_pose * 1e3:8.2f} ms")
    print(f"  homography fit, 49 pts, RANSAC      median {t_fit * 1e3:8.2f} ms")
    print(f"  tip detection error vs truth        {det_rms:.3f} px RMS")
    print("  reprojection RMS per finger         "
          + ", ".join(f"{r:.3f}" for r in cal.rms_px) + " px")
    print(f"  largest work-frame mapping error    {worst / UM:.4f} um over the workspace")
    print(f"  object pose error (27 deg)          centre "
          f"{math.hypot(est.x - pose.x, est.y - pose.y) / UM:.4f} um, angle "
          f"{math.degrees(abs(est.theta - pose.theta)):.4f} deg")


if __name__ == "__main__":
    main()
