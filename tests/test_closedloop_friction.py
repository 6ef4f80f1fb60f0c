"""The friction cones of the closed loop's friction probe (microdex.closedloop.friction),
against closed forms of eq. (2) with the pull-off, |T| = μ (N + A_fo) at the slip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from microdex.closedloop.friction import (
    Cone,
    Slip,
    combined_slope,
    drift_sigma,
    friction_slope,
)
from microdex.closedloop.replan import measured_friction


def _slip(mu: float, pull_off: float, normal: float, slid: bool = True) -> Slip:
    return Slip(normal, mu * (normal + pull_off), slid, 2e-6, 1e-6)


def test_the_slope_of_two_slips_is_mu_whatever_the_pull_off() -> None:
    for pull_off in (0.0, 20e-6, 40e-6):
        got = friction_slope(_slip(0.33, pull_off, 200e-6), _slip(0.33, pull_off, 100e-6))
        assert got is not None
        assert got[0] == pytest.approx(0.33, rel=1e-12)
        assert got[1] == pytest.approx(math.sqrt(2) * 1e-6 / 100e-6, rel=1e-12)


def test_no_slope_without_two_slips_at_two_squeezes() -> None:
    high, low = _slip(0.3, 0.0, 200e-6), _slip(0.3, 0.0, 100e-6)
    assert friction_slope(high, _slip(0.3, 0.0, 100e-6, slid=False)) is None
    assert friction_slope(low, high) is None  # the first squeeze must be the larger


def test_combined_slope_weights_by_inverse_variance() -> None:
    mu, sigma = combined_slope([(0.30, 0.01), (0.40, 0.02)])  # type: ignore[misc]
    assert mu == pytest.approx((0.30 / 0.01**2 + 0.40 / 0.02**2) / (1 / 0.01**2 + 1 / 0.02**2))
    assert sigma == pytest.approx(1 / math.sqrt(1 / 0.01**2 + 1 / 0.02**2))
    assert combined_slope([]) is None


def test_the_cone_squeeze_above_and_below_the_probe() -> None:
    """Above the probe's squeeze the cone T_p + μ (N − N_p); below, T_p N/N_p (a cone
    μ (N + A_fo) with A_fo ≥ 0 shrinks at most in proportion)."""
    cone = Cone(100e-6, 40e-6, 0.3)
    assert cone.squeeze_for(70e-6) == pytest.approx(100e-6 + 30e-6 / 0.3)
    assert cone.squeeze_for(20e-6) == pytest.approx(50e-6)
    # a true cone μ (N + A_fo) through the probe's point holds the squeeze's pull
    for mu, pull_off in ((0.3, 100e-6 * 0.4 / 0.3 - 100e-6), (0.4, 0.0)):
        for pull in (10e-6, 40e-6, 90e-6):
            n = cone.squeeze_for(pull)
            assert mu * (n + pull_off) >= pull * (1 - 1e-12)


def test_drift_sigma_of_the_stage_error() -> None:
    """The Ornstein-Uhlenbeck error's change: σ sqrt(2 d/ℓ) for d ≪ ℓ, σ √2 for d ≫ ℓ."""
    got = drift_sigma(np.array([1e-9, 1.0]), 0.375e-6, 100e-6)
    assert got[0] == pytest.approx(0.375e-6 * math.sqrt(2e-9 / 100e-6), rel=1e-4)
    assert got[1] == pytest.approx(0.375e-6 * math.sqrt(2), rel=1e-12)


@pytest.mark.parametrize("mu, expected", [(0.337, 0.30), (0.35, 0.35), (0.2, 0.25),
                                          (0.4999, 0.45)])
def test_measured_friction_rounds_down_and_keeps_the_worst_case(mu: float,
                                                                expected: float) -> None:
    assert measured_friction(mu, 0.25) == pytest.approx(expected)
