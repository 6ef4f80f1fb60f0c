"""Sub-pixel edges: a blurred step fitted to each intensity profile across an edge.

Across a straight edge under a Gaussian blur σ (px) the image is the step convolved with the
Gaussian, I(s) = a + b Φ((s − e)/σ) along the outward normal s, Φ the normal CDF and e the
edge. The fit finds e whatever the window's centring and the levels' plateaus (a 50 %
crossing between the window's ends is pulled towards the window's centre when the blur is
wide against the window: 0.3 px per px of offset at σ = 3 px). Where the substrate's line
crosses the profile outside the object, its own blurred step c Φ(d/σ) is part of the model
(d the signed distance into the substrate), so that a nearby substrate does not pull the edge.
a, b, c are linear; e (and σ when it is not known) by damped Gauss–Newton, all profiles at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

_ITERATIONS = 5
_DAMPING = 1e-3  # Levenberg's, relative to the normal matrix's diagonal
_MAX_STEP_PX = 1.0  # of e per iteration
_SIGMA_RANGE = (0.3, 12.0)  # px


@dataclass(frozen=True, eq=False)
class StepFit:
    """Per profile: edge position `e` (px along s), blur `sigma` (px), step height `height`
    (grey levels, outside minus inside) and the RMS residual `rms` (grey levels)."""

    e: NDArray[np.float64]
    sigma: NDArray[np.float64]
    height: NDArray[np.float64]
    rms: NDArray[np.float64]


def fit_steps(prof: NDArray[np.float64], s: NDArray[np.float64], e0: NDArray[np.float64],
              sigma0: float, fit_sigma: bool,
              sub: NDArray[np.float64] | None = None) -> StepFit:
    """Fit I(s) = a + b Φ((s − e)/σ) + c Φ(d/σ) to each row of `prof` (n, m) sampled at `s`.

    `e0` (n,) starts the edges; σ starts at `sigma0` and is fitted per profile if `fit_sigma`,
    else held. `sub` (n, m) is each sample's signed distance into the substrate (px), or None
    (no substrate term, as for rows that are all −inf).
    """
    n, m = prof.shape
    k = max(m // 8, 2)
    a = np.median(prof[:, :k], axis=1)
    b = np.median(prof[:, -k:], axis=1) - a
    c = np.zeros(n)
    e = np.asarray(e0, dtype=float).copy()
    sig = np.full(n, float(sigma0))
    with_sub = sub is not None and bool(np.isfinite(sub).any())
    d = np.where(np.isfinite(sub), sub, -1e3) if with_sub and sub is not None else None
    root = 1.0 / math.sqrt(2.0 * math.pi)
    subst = dsub = np.zeros((n, m))
    r = prof
    for it in range(_ITERATIONS + 1):
        z = (s[None, :] - e[:, None]) / sig[:, None]
        step = ndtr(z)
        model = a[:, None] + b[:, None] * step
        if d is not None:
            zs = d / sig[:, None]
            subst = ndtr(zs)
            dsub = c[:, None] * root * np.exp(-0.5 * zs * zs) * zs
            model += c[:, None] * subst
        r = prof - model
        if it == _ITERATIONS:
            break
        dens = (b[:, None] * root / sig[:, None]) * np.exp(-0.5 * z * z)
        cols = [np.ones_like(step), step, -dens]
        if d is not None:
            cols.append(subst)
        if fit_sigma:
            cols.append(-dens * z - dsub / sig[:, None])
        jac = np.stack(cols, axis=1)  # (n, p, m): batched matmul, not einsum (6× faster)
        jtj = jac @ jac.transpose(0, 2, 1)
        jtr = jac @ r[..., None]
        diag = np.diagonal(jtj, axis1=1, axis2=2)
        jtj += np.eye(jac.shape[1]) * (_DAMPING * diag + 1e-9)[:, None, :]
        delta = np.linalg.solve(jtj, jtr)[..., 0]
        a += delta[:, 0]
        b += delta[:, 1]
        e += np.clip(delta[:, 2], -_MAX_STEP_PX, _MAX_STEP_PX)
        if d is not None:
            c += delta[:, 3]
        if fit_sigma:
            sig = np.clip(sig + np.clip(delta[:, -1], -0.5 * sig, 0.5 * sig), *_SIGMA_RANGE)
    return StepFit(e, sig, b, np.sqrt(np.mean(r * r, axis=1)))
