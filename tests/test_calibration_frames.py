"""Work ↔ actuator frames through a calibration, and calibration error as base offsets."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microdex.calibration import (
    Calibration,
    FingerCalibration,
    SyntheticRig,
    Workspace,
    base_offsets,
    estimated_calibration,
    mapping_error_stats,
    reached_positions,
    stage_mapping,
)
from microdex.errors import InputError
from microdex.vision import CameraModel

UM = 1e-6


def test_camera_model_scale_and_axes() -> None:
    cam = CameraModel()
    assert cam.metres_per_pixel == pytest.approx(4.65e-6 / 5)  # 0.93 µm per pixel
    assert np.allclose(cam.work_to_image([0.0, 0.0]), [511.5, 640.0])
    # +x goes right, +y (up, away from the substrate) goes up the image (v decreases).
    assert np.allclose(cam.work_to_image([0.93e-6, 0.0]), [512.5, 640.0])
    assert np.allclose(cam.work_to_image([0.0, 9.3e-6]), [511.5, 630.0])
    rolled = CameraModel(roll=math.radians(3))
    p = np.array([[1e-4, 2e-4], [-3e-4, 5e-5]])
    assert np.allclose(rolled.image_to_work(rolled.work_to_image(p)), p, atol=1e-15)
    with pytest.raises(InputError, match=r"camera\.magnification"):
        CameraModel(magnification=0.0)


def test_true_calibration_matches_the_rig_motion() -> None:
    rig = SyntheticRig()
    true = rig.true_calibration()
    rng = np.random.default_rng(0)
    for i in range(3):
        for _ in range(5):
            target = np.array([rng.uniform(-300, 300), rng.uniform(60, 480)]) * UM
            rig.move_finger_to(i, true.work_to_actuator(i, target))
            assert np.allclose(rig.tips()[i], target, atol=1e-12)
            assert np.allclose(true.actuator_to_work(i, true.work_to_actuator(i, target)),
                               target, atol=1e-15)


def test_plan_to_actuator_shapes_and_inverse() -> None:
    true = SyntheticRig().true_calibration()
    base = np.random.default_rng(1).uniform(0, 4e-4, (10, 3, 2))
    act = true.plan_to_actuator(base)
    assert act.shape == base.shape
    assert np.all(np.abs(act) < 1e-3)  # near the reference mark, mid-travel of +-9 mm
    assert np.allclose(true.actuator_to_plan(act), base, atol=1e-15)
    with pytest.raises(InputError, match="base"):
        true.plan_to_actuator(np.zeros((10, 2, 2)))
    with pytest.raises(InputError, match="finger"):
        true.work_to_actuator(3, [0.0, 0.0])


def _shift_image(cal: Calibration, finger: int, du: float, dv: float) -> Calibration:
    """The same calibration with finger `finger`'s image points shifted by (du, dv) px."""
    t = np.array([[1, 0, du], [0, 1, dv], [0, 0, 1.0]])
    fingers = list(cal.fingers)
    fingers[finger] = FingerCalibration(t @ fingers[finger].homography)
    return Calibration(cal.camera, tuple(fingers))


def test_perfect_calibration_gives_no_offset() -> None:
    true = SyntheticRig().true_calibration()
    base = Workspace().sample(5).reshape(-1, 1, 2).repeat(3, axis=1)
    assert np.max(np.abs(base_offsets(true, true, base))) < 1e-15


def test_image_shift_gives_the_closed_form_offset() -> None:
    # An estimate that sees the tip 2 px right and 3 px down of where it is sends the
    # finger 2 px left and 3 px up of the target: offset = (−2, +3) × 0.93 µm.
    true = SyntheticRig().true_calibration()
    est = _shift_image(true, 1, 2.0, 3.0)
    base = Workspace().sample(7).reshape(-1, 1, 2).repeat(3, axis=1)
    off = base_offsets(true, est, base)
    k = 0.93 * UM
    assert np.allclose(off[:, 1], [-2 * k, 3 * k], atol=1e-12)
    assert np.max(np.abs(off[:, [0, 2]])) < 1e-15
    assert np.allclose(reached_positions(true, est, base), base + off, atol=1e-18)


def test_estimated_calibration_error_grows_with_noise() -> None:
    rig = SyntheticRig()
    true = rig.true_calibration()
    grids = rig.grids((7, 7))
    ws = Workspace().sample(21)
    worst = []
    for noise in (0.0, 0.5, 2.0):
        est = estimated_calibration(true, grids, noise, np.random.default_rng(3),
                                    outlier_fraction=0.1)
        assert all(f.inliers.sum() >= 49 - 5 for f in est.fingers)
        worst.append(max(mapping_error_stats(true, est, ws).max))
    assert worst[0] < 1e-9
    assert worst[1] < 1 * UM
    # Errors scale with the point noise: 4× the noise, roughly 4× the error.
    assert 2.0 < worst[2] / worst[1] < 8.0
    base = ws.reshape(-1, 1, 2).repeat(3, axis=1)
    off = base_offsets(true, est, base)
    assert np.max(np.hypot(off[..., 0], off[..., 1])) == pytest.approx(worst[2], rel=1e-9)
    with pytest.raises(InputError, match="outlier_fraction"):
        estimated_calibration(true, grids, 0.5, np.random.default_rng(0), outlier_fraction=0.6)


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(0.9, 1.1), st.floats(-0.05, 0.05),
       st.booleans(), st.floats(-50.0, 50.0), st.floats(-50.0, 50.0),
       st.floats(-3e-4, 3e-4), st.floats(50e-6, 500e-6))
def test_round_trip_any_stage_mapping(rot: float, scale: float, skew: float, mirror: bool,
                                      p1: float, p2: float, x: float, y: float) -> None:
    m = stage_mapping((9e-3, 9e-3), (0.0, 250e-6), rot, (scale, 2.0 - scale), skew, mirror,
                      (p1, p2))
    rig = SyntheticRig(mappings=[m, m, m])
    cal = rig.true_calibration()
    target = np.array([x, y])
    act = cal.work_to_actuator(1, target)  # (19) after the camera model
    rig.move_finger_to(1, act)
    assert np.allclose(rig.tips()[1], target, atol=1e-13)
    assert np.allclose(cal.actuator_to_work(1, act), target, atol=1e-13)
