"""The blurred-step fit against profiles written in closed form (math.erf), off-centre."""

from __future__ import annotations

import math

import numpy as np
import pytest

from microdex.vision.edgefit import fit_steps

S = np.linspace(-9.0, 9.0, 49)


def _step(x: np.ndarray, e: float, sigma: float) -> np.ndarray:
    """The Gaussian-blurred unit step at e: ½ (1 + erf((x − e) / (σ √2)))."""
    return np.array([0.5 * (1.0 + math.erf((xi - e) / (sigma * math.sqrt(2.0)))) for xi in x])


@pytest.mark.parametrize("sigma", [0.8, 3.0])
def test_edge_and_blur_found_off_the_window_centre(sigma: float) -> None:
    # edges up to 4 px from the window's centre, where the window's ends are not plateaus
    edges = np.array([-4.0, -1.3, 0.0, 0.7, 2.2, 4.0])
    prof = np.array([60.0 + 130.0 * _step(S, e, sigma) for e in edges])
    start = edges + np.array([0.9, -0.8, 0.5, -0.6, 0.9, -0.9])  # as a 50 % crossing might
    fit = fit_steps(prof, S, start, 1.5, fit_sigma=True)
    assert np.allclose(fit.e, edges, atol=1e-3)
    assert np.allclose(fit.sigma, sigma, rtol=1e-3)
    assert np.allclose(fit.height, 130.0, rtol=1e-3)
    assert np.all(fit.rms < 1e-2)


def test_substrate_step_beside_the_edge() -> None:
    # the substrate's line 3–6 px outside the edge, 60 grey levels darker than the gap
    sigma = 2.0
    edges = np.array([-0.5, 0.3, 1.0])
    gaps = np.array([3.0, 4.5, 6.0])
    dist = S[None, :] - (edges + gaps)[:, None]  # px into the substrate along the profile
    prof = np.array([70.0 + 130.0 * _step(S, e, sigma) - 60.0 * _step(S, e + g, sigma)
                     for e, g in zip(edges, gaps, strict=True)])
    fit = fit_steps(prof, S, np.zeros(3), sigma, fit_sigma=False, sub=dist)
    assert np.allclose(fit.e, edges, atol=1e-3)
    # without the substrate's term the same profiles give edges pulled inwards
    plain = fit_steps(prof, S, np.zeros(3), sigma, fit_sigma=False)
    assert np.all(plain.e < edges - 0.05)


def test_noise_gives_the_cramer_rao_spread() -> None:
    # Gaussian noise of 2 grey levels: the spread of e is the least-squares bound
    # σ_e² = σ_n² / Σ (∂I/∂e)², within sampling error of 400 profiles.
    rng = np.random.default_rng(0)
    sigma, height, noise = 1.5, 100.0, 2.0
    clean = 50.0 + height * _step(S, 0.4, sigma)
    prof = clean + noise * rng.standard_normal((400, len(S)))
    fit = fit_steps(prof, S, np.zeros(400), sigma, fit_sigma=False)
    slope = height * np.exp(-0.5 * ((S - 0.4) / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
    # the levels are fitted too: the bound from the full 3-parameter information matrix
    jac = np.stack([np.ones_like(S), _step(S, 0.4, sigma), -slope], axis=1)
    bound = noise * math.sqrt(np.linalg.inv(jac.T @ jac)[2, 2])
    assert abs(float(np.mean(fit.e)) - 0.4) < 3 * bound / math.sqrt(400)
    assert float(np.std(fit.e)) == pytest.approx(bound, rel=0.15)
