"""Least-squares fit of a blurred dark disc, alone or beside a straight dark edge.

Model over a window (pixel offsets u, v from its centre), shapes disjoint so that their
darkenings add:

    I(u, v) = b0 + bu u + bv v − A · ½ erfc((ρ − R) / √2 s) − B · ½ erfc((e − a) / √2 s)

with ρ = |(u, v) − c| and a = u cos φ + v sin φ (the edge a = e, dark beyond it). Fitted by
Levenberg–Marquardt with the analytic Jacobian (R fixed by the camera model), then again
without the pixels the first fit cannot explain (dust). The centre's covariance is
σ² (JᵀJ)⁻¹ with σ² the larger of the measured pixel noise and the residual variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import erfc

_SQRT2 = math.sqrt(2.0)
_SQRTPI = math.sqrt(math.pi)
_ITERATIONS = 40
_OUTLIER = 4.0  # residuals beyond this many σ (plus the model's mismatch) are dropped
_MISMATCH = 0.1  # share of the depth by which the erfc disc may miss a blurred disc


@dataclass(frozen=True)
class DiscFit:
    """One fit: centre (window offsets, px), its 2×2 covariance, and what it explains.

    `params` are (cu, cv, A, s, b0, bu, bv[, φ, e, B]), R being the camera model's; `rms`
    the RMS residual of the kept pixels, `outliers` the share of the disc's pixels dropped,
    `sigma2` the pixel variance used in the covariance.
    """

    centre: NDArray[np.float64]
    cov: NDArray[np.float64]
    params: NDArray[np.float64]
    rms: float
    outliers: float
    sigma2: float
    with_edge: bool

    @property
    def depth(self) -> float:
        """A, the disc's darkening below the background plane (grey levels)."""
        return float(self.params[2])

    @property
    def blur(self) -> float:
        """s, the fitted blur (px)."""
        return float(self.params[3])


def _model(p: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64],
           r: float, edge: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Model values (n,) and the transposed Jacobian (len(p), n)."""
    cu, cv, a, s, b0, bu, bv = p[:7].tolist()
    du, dv = u - cu, v - cv
    rho = np.maximum(np.hypot(du, dv), 1e-9)
    z = (rho - r) * (1.0 / (_SQRT2 * s))
    disc = 0.5 * erfc(z)
    g = np.exp(-z * z) * (-1.0 / _SQRTPI)  # d(½ erfc z)/dz
    jt = np.empty((len(p), len(u)))
    k = g * (-a / (_SQRT2 * s))
    np.multiply(k, -du / rho, out=jt[0])
    np.multiply(k, -dv / rho, out=jt[1])
    np.negative(disc, out=jt[2])
    np.multiply(g, z * (a / s), out=jt[3])
    jt[4] = 1.0
    jt[5] = u
    jt[6] = v
    m = b0 + bu * u + bv * v - a * disc
    if edge:
        phi, e, b = p[7:10].tolist()
        c, sn = math.cos(phi), math.sin(phi)
        w = (e - (u * c + v * sn)) * (1.0 / (_SQRT2 * s))
        ed = 0.5 * erfc(w)
        h = np.exp(-w * w) * (-1.0 / _SQRTPI)
        kb = h * (-b / (_SQRT2 * s))
        jt[3] += h * w * (b / s)
        np.multiply(kb, u * sn - v * c, out=jt[7])
        jt[8] = kb
        np.negative(ed, out=jt[9])
        m -= b * ed
    return m, jt


def _levenberg_marquardt(p: NDArray[np.float64], u: NDArray[np.float64],
                         v: NDArray[np.float64], y: NDArray[np.float64], r: float,
                         edge: bool) -> NDArray[np.float64] | None:
    """Minimise |model − y|² from p (Marquardt's scaled damping); None if it diverges."""
    m, jt = _model(p, u, v, r, edge)
    res = m - y
    cost = float(res @ res)
    lam = 1e-3
    for _ in range(_ITERATIONS):
        jtj = jt @ jt.T
        grad = jt @ res
        diag = np.maximum(np.diag(jtj), 1e-12)
        try:
            step = np.linalg.solve(jtj + lam * np.diag(diag), -grad)
        except np.linalg.LinAlgError:
            return None
        q = p + step
        m2, jt2 = _model(q, u, v, r, edge)
        res2 = m2 - y
        cost2 = float(res2 @ res2)
        if np.isfinite(cost2) and cost2 < cost:
            small = cost - cost2 < 1e-7 * cost or float(np.max(np.abs(step[:2]))) < 1e-3
            p, jt, res, cost, lam = q, jt2, res2, cost2, max(lam / 3, 1e-7)
            if small:
                break
        else:
            lam *= 4
            if lam > 1e8:
                break
    return p if np.all(np.isfinite(p)) else None


def fit_disc_window(win: NDArray[np.float64], guess: tuple[float, float], radius: float,
                    noise: float, edge_dir: float | None = None) -> DiscFit | None:
    """Fit the model to `win` (grey levels) from a centre guess (px in the window).

    `edge_dir` (rad, image frame) adds the edge term, started towards that direction. Returns
    None when the fit fails numerically.
    """
    h, w = win.shape
    vv, uu = np.mgrid[0:h, 0:w]
    u, v, y = uu.ravel().astype(float), vv.ravel().astype(float), win.ravel()
    lo, bg = (float(q) for q in np.percentile(y, [2, 90]))
    a0 = max(bg - lo, 1.0)
    p0 = [guess[0], guess[1], a0, 1.0, bg, 0.0, 0.0]
    edge = edge_dir is not None
    if edge_dir is not None:
        cu, cv = guess
        p0 += [edge_dir, cu * math.cos(edge_dir) + cv * math.sin(edge_dir) + radius + 1.0,
               0.5 * a0]
    p = np.array(p0, dtype=float)
    keep = np.ones(len(y), dtype=bool)
    for _ in range(2):
        uk, vk, yk = u[keep], v[keep], y[keep]
        if len(yk) <= len(p) + 5:
            return None
        got = _levenberg_marquardt(p, uk, vk, yk, radius, edge)
        if got is None or not got[3] > 0.05:
            return None
        p = got
        res = _model(p, u, v, radius, edge)[0] - y
        sigma = max(noise, 1.4826 * float(np.median(np.abs(res[keep]))))
        new = np.abs(res) < _OUTLIER * sigma + _MISMATCH * abs(float(p[2]))
        if np.array_equal(new, keep):
            break
        keep = new
    m, jt = _model(p, u[keep], v[keep], radius, edge)
    res = m - y[keep]
    dof = max(int(keep.sum()) - len(p), 1)
    sigma2 = max(noise * noise, float(res @ res) / dof)
    try:
        cov = np.asarray(sigma2 * np.linalg.inv(jt @ jt.T), dtype=float)
    except np.linalg.LinAlgError:
        return None
    in_disc = np.hypot(u - p[0], v - p[1]) < radius + 1.0
    dropped = float((~keep & in_disc).sum()) / max(int(in_disc.sum()), 1)
    return DiscFit(np.array(p[:2], dtype=float), cov[:2, :2], p,
                   float(np.sqrt(np.mean(res**2))), dropped, sigma2, edge)
