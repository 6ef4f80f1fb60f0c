"""The friction cones that the supervisor's friction probe measures (eq. (2) with the
finger's pull-off: a contact slips when |T| = μ (N + A_fo)).

All forces here are the camera's, k (B − F) with the nominal k. A fibre whose true E
differs scales every one of them by the same k/k_true, the adhesion and the pull-off that
the lift meets included, so a cone measured in those units is the cone the supervisor's
own squeezes meet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Slip:
    """One probe of one contact: at the squeeze `normal` N (N) it held `tangential` T (N),
    as measured; `slid` if the tip was seen to slide (T is then its limit μ (N + A_fo)),
    `sigma` the σ of T − μ N (N) against the tare (the stages' drift since the tare
    included: T and N are read against it), `step_sigma` its σ over the probe's own travel
    to this slip (the drift both slips of a contact share cancels in their difference)."""

    normal: float
    tangential: float
    slid: bool
    sigma: float
    step_sigma: float


@dataclass(frozen=True)
class Cone:
    """A contact's friction cone as the probe bounds it: at least `tangential` (N) at the
    squeeze `normal` (N), growing by at least `slope` per newton of squeeze above it
    (the measured μ less its bound, at least the scene's worst case)."""

    normal: float
    tangential: float
    slope: float

    def squeeze_for(self, pull: float) -> float:
        """The least squeeze N whose cone holds the tangential load `pull` (N): above the
        probe's squeeze the cone grows by `slope` per newton; below it, it shrinks at most
        in proportion (μ (N + A_fo)/N falls with N when A_fo ≥ 0)."""
        if pull >= self.tangential:
            return self.normal + (pull - self.tangential) / self.slope
        return pull * self.normal / max(self.tangential, self.slope * self.normal)


def friction_slope(high: Slip, low: Slip) -> tuple[float, float] | None:
    """μ from two slips of one contact at two squeezes, T = μ (N + A_fo) at both:
    μ = ΔT/ΔN and its σ; None unless both slid at different squeezes."""
    if not (high.slid and low.slid) or high.normal <= low.normal:
        return None
    dn = high.normal - low.normal
    return (high.tangential - low.tangential) / dn, math.hypot(high.step_sigma, low.step_sigma) / dn


def combined_slope(slopes: list[tuple[float, float]]) -> tuple[float, float] | None:
    """The fingers' μ (one μ for every finger/object contact of the scene), weighted by
    1/σ², and its σ; None without any."""
    if not slopes:
        return None
    w = np.array([1.0 / s**2 for _, s in slopes])
    mu = float(np.sum(w * np.array([m for m, _ in slopes])) / w.sum())
    return mu, float(1.0 / math.sqrt(w.sum()))


def drift_sigma(path: Array, sigma: float, length: float) -> Array:
    """σ of the change of a stage's error over a travel `path` (m, per axis), for the
    stages' error model of `Perturbation` (Ornstein-Uhlenbeck along the travel, σ `sigma`,
    correlation length `length`): σ sqrt(2 (1 − exp(−d/ℓ)))."""
    return sigma * np.sqrt(2 * (1 - np.exp(-np.asarray(path) / length)))
