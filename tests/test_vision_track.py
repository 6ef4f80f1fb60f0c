"""Tracking and the vision estimator on the synthetic camera, against the simulator's truth.

The paper's Fig. 11 sequence is simulated once; frames of its states (object, fibre tips,
tip holders at the bases) are rendered by the synthetic camera, and the estimator's pose,
tips and forces f(B − F) are compared with the simulator's own pose, tips and contact
forces.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from test_sim_sequences import paper220, paper_sequence

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.errors import InputError
from microdex.model import Pose
from microdex.sim import Trace, simulate_bases
from microdex.vision import CameraModel, Optics, render, view_of_scene
from microdex.vision.estimate import estimate_state
from microdex.vision.flatfield import flat_field
from microdex.vision.tips import noise_level
from microdex.vision.track import tip_radius_px, track_tips

CAM = CameraModel()
SCENE = paper220()


def _identity_calibration(cam: CameraModel, rms_px: float = 0.0) -> Calibration:
    """Stages aligned with W: H_i = C, the camera model itself (eq. (18))."""
    return Calibration(cam, tuple(FingerCalibration(cam.work_to_image_matrix, rms_px)
                                  for _ in range(3)))


@pytest.fixture(scope="module")
def trace() -> Trace:
    run = paper_sequence(SCENE)
    return simulate_bases(run.t, run.base, SCENE, phases=run.phases, target_pose=run.target,
                          allowed_slip=run.allowed_slip)


def _samples(tr: Trace, n: int) -> np.ndarray:
    """n sample indices, spread over the run, where at least two fibres press the object."""
    pressing = (np.linalg.norm(tr.force, axis=2) > 1e-6).sum(axis=1) >= 2
    idx = np.nonzero(pressing)[0]
    return idx[np.linspace(0, len(idx) - 1, n).astype(int)]


def _frame(tr: Trace, j: int, optics: Optics, rng: np.random.Generator) -> np.ndarray:
    view = view_of_scene(SCENE, Pose(*tr.obj_pose[j]), tr.tip[j], tr.base[j], supports=True)
    return render(view, CAM, optics, rng)


@pytest.mark.parametrize("noise", [0.5, 2.0])
def test_estimator_against_the_simulated_state(trace: Trace, noise: float) -> None:
    rng = np.random.default_rng(3)
    cal = _identity_calibration(CAM)
    pos, ang, force_err, z = [], [], [], []
    for j in _samples(trace, 8):
        est = estimate_state(_frame(trace, j, Optics(noise_sigma=noise), rng), cal,
                             trace.base[j], SCENE)
        assert est.pose is not None, est.object_reason
        true = Pose(*trace.obj_pose[j])
        pos.append(math.hypot(est.pose.x - true.x, est.pose.y - true.y))
        ang.append(abs(math.degrees((est.pose.theta - true.theta + math.pi / 4) % (math.pi / 2)
                                    - math.pi / 4)))
        for f in est.fingers:
            assert f.track.tracked, f.track.reason  # every fibre, pressing or not
            e = f.force - trace.force[j, f.finger]
            force_err.append(float(e @ e))
            z.append(float(np.max(np.abs(e) / f.force_sigma)))
    assert max(pos) < 0.5e-6
    assert max(ang) < 0.1
    assert math.sqrt(np.mean(force_err)) < 10e-6
    assert max(z) <= 3.0  # each force within 3σ of its own stated σ


def test_force_sigma_includes_the_calibration(trace: Trace) -> None:
    # A calibration RMS of 0.5 px at 0.93 µm/px is 0.47 µm of base error: k × that in σ.
    j = int(_samples(trace, 3)[1])
    img = _frame(trace, j, Optics(noise_sigma=0.5), np.random.default_rng(4))
    k = 3 * SCENE.finger.young_modulus * math.pi * SCENE.finger.radius**4 / 4 \
        / SCENE.finger.length**3
    sharp = estimate_state(img, _identity_calibration(CAM), trace.base[j], SCENE)
    loose = estimate_state(img, _identity_calibration(CAM, 0.5), trace.base[j], SCENE)
    for a, b in zip(sharp.fingers, loose.fingers, strict=True):
        extra = np.sqrt(b.force_sigma**2 - a.force_sigma**2)
        assert extra == pytest.approx(k * 0.5 * CAM.metres_per_pixel, rel=0.02)


@pytest.mark.parametrize("magnification", [2.5, 10.0])
def test_wrong_camera_model_is_an_error(trace: Trace, magnification: float) -> None:
    # The frame is taken at 5×; the estimator is told otherwise: sides would measure 2× or
    # ½× the body's. That is an error, never a scaled pose.
    j = int(_samples(trace, 3)[1])
    view = view_of_scene(SCENE, Pose(*trace.obj_pose[j]), trace.tip[j], trace.base[j])
    img = render(view, CAM, Optics(), np.random.default_rng(5))
    wrong = CameraModel(magnification=magnification, origin_px=CAM.origin_px)
    with pytest.raises(InputError, match="camera model"):
        estimate_state(img, _identity_calibration(wrong), trace.base[j], SCENE)


def test_wrong_camera_model_with_holders_in_view_gives_no_pose(trace: Trace) -> None:
    # With the tip holders' shadows merged into the blob, the edges fail instead: no pose.
    j = int(_samples(trace, 3)[1])
    img = _frame(trace, j, Optics(), np.random.default_rng(5))
    wrong = CameraModel(magnification=10.0, origin_px=CAM.origin_px)
    try:
        est = estimate_state(img, _identity_calibration(wrong), trace.base[j], SCENE)
    except InputError as e:
        assert e.field == "camera model"
    else:
        assert est.pose is None and est.object_reason


def test_a_missing_fibre_is_lost_with_nan_and_a_reason(trace: Trace) -> None:
    j = int(_samples(trace, 3)[0])  # finger 0 far from the others
    tips = trace.tip[j].copy()
    tips[0] += np.array([0.0, 5e-3])  # finger 0's fibre out of view
    view = view_of_scene(SCENE, Pose(*trace.obj_pose[j]), tips, trace.base[j])
    img = render(view, CAM, Optics(), np.random.default_rng(6))
    est = estimate_state(img, _identity_calibration(CAM), trace.base[j], SCENE)
    lost = est.fingers[0]
    assert lost.track.status == "lost" and lost.track.reason
    assert np.all(np.isnan(lost.track.uv)) and np.all(np.isnan(lost.force))
    assert all(f.track.tracked for f in est.fingers[1:])


def test_a_missing_fibre_never_takes_a_neighbours_disc(trace: Trace) -> None:
    # Finger 0's base is nearer finger 2's (pressing) tip than finger 2's own base is: with
    # finger 0's fibre gone, that disc is not handed to finger 0 — both are reported lost.
    j = int(_samples(trace, 3)[1])
    tips = trace.tip[j].copy()
    tips[0] += np.array([0.0, 5e-3])
    view = view_of_scene(SCENE, Pose(*trace.obj_pose[j]), tips, trace.base[j])
    img = render(view, CAM, Optics(), np.random.default_rng(6))
    est = estimate_state(img, _identity_calibration(CAM), trace.base[j], SCENE)
    truth = CAM.work_to_image(tips)
    assert not est.fingers[0].track.tracked
    for f in est.fingers:
        if f.track.tracked:
            assert float(np.hypot(*(f.track.uv - truth[f.finger]))) < 0.5
        else:
            assert f.track.reason


def test_last_frame_tracking_keeps_each_identity(trace: Trace) -> None:
    # From the last positions, with a window of 3 radii + 10 px, each finger keeps its tip.
    rng = np.random.default_rng(7)
    r = tip_radius_px(SCENE.finger, CAM)
    for j in _samples(trace, 4):
        img = _frame(trace, j, Optics(), rng)
        truth = CAM.work_to_image(trace.tip[j])
        last = truth + rng.uniform(-4, 4, truth.shape)
        got = track_tips(img, last, r, 3 * r + 10)
        for t, p in zip(got, truth, strict=True):
            assert t.tracked, t.reason
            assert float(np.max(np.abs(t.uv - p) / t.sigma_px)) <= 3.0


@pytest.mark.parametrize("kind", ["clean", "jpeg"])
def test_noise_level_is_never_zero(kind: str) -> None:
    img = render(view_of_scene(SCENE, SCENE.initial_pose, np.array([[0.0, 3e-4]])), CAM,
                 Optics(noise_sigma=0.0 if kind == "clean" else 2.0),
                 np.random.default_rng(8))
    if kind == "jpeg":
        img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 70])[1],
                           cv2.IMREAD_GRAYSCALE)
    assert noise_level(img) >= 1 / math.sqrt(12)  # at least the rounding of grey levels


@pytest.mark.parametrize("sigma", [1.0, 4.0, 12.0])
def test_noise_level_measures_white_noise(sigma: float) -> None:
    rng = np.random.default_rng(9)
    img = np.clip(np.rint(128 + 0.05 * np.arange(400)[None, :]
                          + sigma * rng.standard_normal((300, 400))), 0, 255)
    expected = math.sqrt(sigma**2 + 1 / 12)  # the noise and the rounding
    assert noise_level(img) == pytest.approx(expected, rel=0.06)


def test_flat_field_removes_vignetting() -> None:
    # 40 % vignetting and a 30 % gradient: the background's spread drops below 1.5 %.
    optics = Optics(noise_sigma=0.0, vignetting=0.4, illumination_gradient=0.3)
    view = view_of_scene(SCENE, SCENE.initial_pose, np.zeros((0, 2)))
    img = render(view, CAM, optics, np.random.default_rng(10))
    flat = flat_field(img)
    bg = img[20:300, 20:250].astype(float)  # above the object, left: background only
    fl = flat[20:300, 20:250].astype(float)
    assert bg.std() / bg.mean() > 0.03
    assert fl.std() / fl.mean() < 0.015
