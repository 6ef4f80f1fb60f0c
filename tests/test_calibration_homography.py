"""Homographies (18)–(19) against known ground truth: round trips, noise, outliers, degeneracy."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microdex.calibration import (
    SyntheticRig,
    Workspace,
    apply_homography,
    apply_inverse_homography,
    fit_homography,
    invert_homography,
    mapping_error,
)
from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.errors import InputError

UM = 1e-6


def _truth(finger: int = 0) -> tuple[SyntheticRig, np.ndarray, np.ndarray, np.ndarray]:
    rig = SyntheticRig()
    h_true = rig.true_calibration().fingers[finger].homography
    grid = rig.grids((7, 7))[finger]
    return rig, h_true, grid, apply_homography(h_true, grid)


def _noisy(points: np.ndarray, rms_px: float, seed: int) -> np.ndarray:
    """Add isotropic Gaussian noise whose 2-D RMS is `rms_px`."""
    rng = np.random.default_rng(seed)
    return points + rng.normal(0.0, rms_px / math.sqrt(2), points.shape)


def test_round_trip_18_19() -> None:
    _, h, grid, img = _truth()
    back = apply_inverse_homography(h, img)  # (19)
    assert np.max(np.abs(back - grid)) < 1e-12
    assert np.allclose(invert_homography(h) @ h / (invert_homography(h) @ h)[2, 2], np.eye(3),
                       atol=1e-9)


def test_exact_points_recover_the_homography() -> None:
    _, h, grid, img = _truth(2)  # finger 3: mirrored stage axis
    fit = fit_homography(grid, img)
    assert fit.rms_px < 1e-6
    assert fit.inliers.all()
    assert np.allclose(fit.matrix / fit.matrix[2, 2], h / h[2, 2], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("method", ["ransac", "none"])
def test_four_points_determine_the_homography(method: str) -> None:
    """The least the fit accepts: four corners give H exactly (its polish raised a scipy
    ValueError, 8 residuals for 9 parameters: `calibrate --grid 2x2` was a traceback)."""
    _, h, grid, img = _truth(1)
    corners = [0, 6, 42, 48]  # of the 7x7 grid
    fit = fit_homography(grid[corners], img[corners], method=method)
    assert fit.rms_px < 1e-6 and fit.inliers.all()
    assert np.allclose(fit.matrix / fit.matrix[2, 2], h / h[2, 2], rtol=1e-7, atol=1e-9)
    assert np.max(np.abs(apply_homography(fit.matrix, grid) - img)) < 1e-5  # every point


@pytest.mark.parametrize("finger", [0, 1, 2])
def test_half_pixel_noise(finger: int) -> None:
    rig, _h, grid, img = _truth(finger)
    fit = fit_homography(grid, _noisy(img, 0.5, seed=finger))
    # Residuals are honest: about the injected 0.5 px (less the 8 fitted parameters' share).
    expected = 0.5 * math.sqrt(1 - 8 / (2 * len(grid)))
    assert fit.rms_px == pytest.approx(expected, rel=0.2)
    # The fitted H reprojects the *true* points to well below 0.5 px.
    err = np.hypot(*(apply_homography(fit.matrix, grid) - img).T)
    assert float(np.sqrt(np.mean(err**2))) < 0.5
    # And the work ↔ actuator mapping holds within 1 µm over the whole workspace.
    true = rig.true_calibration()
    fingers = list(true.fingers)
    fingers[finger] = FingerCalibration(fit.matrix)
    est = Calibration(rig.camera_model, tuple(fingers))
    worst = float(mapping_error(true, est, finger, Workspace().sample(41)).max())
    assert worst < 1 * UM


@pytest.mark.parametrize("method", ["ransac", "lmeds"])
def test_ten_percent_outliers(method: str) -> None:
    rig, _h, grid, img = _truth(1)
    rng = np.random.default_rng(7)
    obs = _noisy(img, 0.5, seed=11)
    bad = rng.choice(len(grid), size=5, replace=False)  # 5 of 49 ≈ 10 %
    angle = rng.uniform(0, 2 * math.pi, len(bad))
    obs[bad] += rng.uniform(5, 80, len(bad))[:, None] * np.column_stack(
        [np.cos(angle), np.sin(angle)])
    fit = fit_homography(grid, obs, method=method)  # type: ignore[arg-type]
    assert not fit.inliers[bad].any()
    assert fit.inlier_count >= len(grid) - len(bad) - 2
    assert fit.rms_px < 0.6
    assert np.all(fit.residuals_px[bad] > 4)
    # the bounds of the clean case still hold: true points reprojected within 0.5 px RMS
    err = np.hypot(*(apply_homography(fit.matrix, grid) - img).T)
    assert float(np.sqrt(np.mean(err**2))) < 0.5
    true = rig.true_calibration()
    est = Calibration(rig.camera_model, (true.fingers[0], FingerCalibration(fit.matrix),
                                         true.fingers[2]))
    assert float(mapping_error(true, est, 1, Workspace().sample(41)).max()) < 1 * UM
    # Without rejection the same data breaks the 1 µm bound: the test has teeth.
    naive = fit_homography(grid, obs, method="none")
    est_naive = Calibration(rig.camera_model, (true.fingers[0], FingerCalibration(naive.matrix),
                                               true.fingers[2]))
    assert float(mapping_error(true, est_naive, 1, Workspace().sample(41)).max()) > 1 * UM


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-math.pi, math.pi), st.floats(0.5, 2.0), st.floats(-0.3, 0.3),
    st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3),
)
def test_any_projective_map_is_recovered(rot: float, scale: float, skew: float, p1: float,
                                         p2: float) -> None:
    c, s = math.cos(rot), math.sin(rot)
    h = np.array([[scale * c, -s + skew, 300.0], [s, scale * c, 200.0], [p1, p2, 1.0]])
    xx, yy = np.meshgrid(np.linspace(-100, 100, 5), np.linspace(-80, 80, 4))
    a = np.column_stack([xx.ravel(), yy.ravel()])
    b = apply_homography(h, a)
    fit = fit_homography(a, b, method="none")
    assert np.max(np.abs(apply_homography(fit.matrix, a) - b)) < 1e-6
    assert np.max(np.abs(apply_inverse_homography(fit.matrix, b) - a)) < 1e-6


@pytest.mark.parametrize(
    ("actuator", "image", "words"),
    [
        ([[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]], "at least 4"),
        ([[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]], [[0, 0], [1, 0], [0, 1], [1, 1], [2, 3]],
         "collinear"),
        ([[0, 0], [1, 0], [0, 1], [1, 1]], [[0, 0], [1, 0], [0, 1], [np.nan, 1]], "NaN"),
        ([[0, 0], [1, 0], [0, 1], [1, 1]], [[0, 0], [1, 0], [0, 1]], "match"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 0], [1, 0], [0, 1], [1, 1]],
         "(N, 2)"),
        ([[1, 1]] * 6, [[0, 0], [1, 0], [0, 1], [1, 1], [2, 0], [0, 2]], "collinear"),
    ],
)
def test_degenerate_input(actuator: list, image: list, words: str) -> None:
    with pytest.raises(InputError) as err:
        fit_homography(actuator, image)
    msg = str(err.value)
    assert words in msg
    assert "\n" not in msg


def test_singular_homography_cannot_be_inverted() -> None:
    with pytest.raises(InputError, match="singular"):
        invert_homography(np.zeros((3, 3)))
    with pytest.raises(InputError, match="3×3"):
        apply_homography(np.eye(2), [[0.0, 0.0]])
