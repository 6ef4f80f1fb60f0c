"""Tracking against detection: time per 1024 × 768 frame (medians, one run, their ratio).

A grasp as the camera sees it (the paper's 220 µm square held by two fibres at 450 µN, the
third fibre free, tip holders in view, 2 grey levels of noise). Detection is `detect_tips`
over the whole frame; tracking is `track_tips` in each finger's window around its base
(search radius: the largest bending, eq. (13a)) and, in the closed loop's steady state,
around its last position. The full estimator (pose + tips + forces) is timed too.

Run: .venv/bin/python benchmarks/bench_vision.py
"""

from __future__ import annotations

import numpy as np
from medians import median_time

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.examples_data import shipped_path
from microdex.io.scene_file import load_scene
from microdex.mechanics.beam import stiffness
from microdex.vision import CameraModel, Optics, detect_tips, render, view_of_scene
from microdex.vision.estimate import estimate_state
from microdex.vision.track import max_bending, tip_radius_px, track_tips


def main() -> None:
    scene = load_scene(shipped_path("paper_220um.toml"))
    cam = CameraModel()
    pose = scene.initial_pose
    half = float(scene.body.edge_lengths[0]) / 2 + scene.finger.radius
    bend = 450e-6 / stiffness(scene.finger)
    tips = np.array([[0.0, 400e-6], [-half, 110e-6], [half, 110e-6]])
    bases = tips + np.array([[0.0, 0.0], [bend, 0.0], [-bend, 0.0]])
    view = view_of_scene(scene, pose, tips, bases, supports=True)
    img = render(view, cam, Optics(), np.random.default_rng(0))
    r_px = tip_radius_px(scene.finger, cam)
    base_px = cam.work_to_image(bases)
    search = max_bending(scene.finger) / cam.metres_per_pixel + 2 * r_px
    cal = Calibration(cam, tuple(FingerCalibration(cam.work_to_image_matrix)
                                 for _ in range(3)))
    last = np.array([t.uv for t in track_tips(img, base_px, r_px, search)])
    repeat = 15
    t_detect = median_time(lambda: detect_tips(img, r_px), repeat)
    t_stage = median_time(lambda: track_tips(img, base_px, r_px, search), repeat)
    t_last = median_time(lambda: track_tips(img, last, r_px, 3 * r_px + 10), repeat)
    t_est = median_time(lambda: estimate_state(img, cal, bases, scene, last_tips_px=last),
                        repeat)
    print(f"detect_tips (whole frame)            {t_detect * 1e3:8.1f} ms")
    print(f"track_tips from the stage (±{search:.0f} px)  {t_stage * 1e3:8.1f} ms  "
          f"ratio {t_detect / t_stage:5.1f}×")
    print(f"track_tips from the last frame       {t_last * 1e3:8.1f} ms  "
          f"ratio {t_detect / t_last:5.1f}×")
    print(f"estimate_state (pose, tips, forces)  {t_est * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
