"""Fibre-tip detection: dark discs of known radius, located to a fraction of a pixel.

Candidates are the local maxima of a black top-hat (closing minus image), which keeps
only dark features smaller than a few tip radii. Each is refined by an intensity-weighted
centroid of the darkening below a plane fitted (robustly) to a ring of background around
it, iterated with the window recentred on the estimate. For a blurred, anti-aliased disc
this centroid is unbiased; its noise is a few hundredths of a pixel. When another dark
shape enters the ring (a fibre touching the object) a model of a blurred disc beside a
blurred edge is fitted instead.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.special import erfc, ndtri

from microdex.errors import InputError

_MAX_CANDIDATES = 64  # strongest local maxima refined, bounds the time on noisy images
_CROWDED = 0.15  # ring unevenness above which the disc model is fitted (see _refine)
_KEEP = 0.8  # share of the smallest pixel differences used by `noise_level`
_Z = float(ndtri((1 + _KEEP) / 2))
_TRUNCATION = 1.0 - 2.0 * _Z * math.exp(-_Z * _Z / 2) / math.sqrt(2 * math.pi) / _KEEP
_ROUNDING = 1.0 / math.sqrt(12.0)  # σ of rounding to integer grey levels


def _check_image(image: NDArray[np.generic]) -> NDArray[np.float64]:
    img = np.asarray(image)
    if img.ndim != 2 or img.size == 0:
        raise InputError("image", getattr(img, "shape", None), "must be a non-empty H×W array")
    return img.astype(float)


def _check_radius(radius_px: float) -> None:
    if not (math.isfinite(radius_px) and radius_px > 0.5):
        raise InputError("tip radius", radius_px, "must be a finite number of pixels above 0.5")


def refine_tip(
    image: NDArray[np.generic], guess: ArrayLike, radius_px: float, iterations: int = 3
) -> tuple[NDArray[np.float64], float]:
    """Sub-pixel centre (u, v) of a dark disc near `guess`, and its depth in grey levels.

    The depth is the mean darkening inside the disc, below the fitted background plane.
    Raises InputError when the window leaves the image.
    """
    c, depth, _, _ = _refine(_check_image(image), guess, radius_px, iterations)
    return c, depth


def _refine(
    img: NDArray[np.float64], guess: ArrayLike, radius_px: float, iterations: int = 3
) -> tuple[NDArray[np.float64], float, float, float]:
    """Centre, depth, and the contrast of the disc core against its brightest-dark side.

    The last is the smallest, over 8 sectors of the background ring, of (sector median −
    core mean): a fibre is darker than everything around it, a corner of a larger dark
    shape is not. The fourth value, (brightest − darkest sector) / (brightest − core), is
    near 0 for a fibre alone and large when another dark shape enters the ring.
    """
    _check_radius(radius_px)
    c = np.asarray(guess, dtype=float).reshape(2)
    r_in = radius_px + 3.0
    r_out = r_in + 3.0
    half = math.ceil(r_out) + 1
    h, w = img.shape
    depth = contrast = crowded = 0.0
    for _ in range(iterations):
        iu, iv = int(np.rint(c[0])), int(np.rint(c[1]))
        if iu - half < 0 or iv - half < 0 or iu + half >= w or iv + half >= h:
            raise InputError("tip", (round(float(c[0]), 1), round(float(c[1]), 1)),
                             "is too close to the image border to be located")
        win = img[iv - half: iv + half + 1, iu - half: iu + half + 1]
        uu, vv = np.meshgrid(np.arange(iu - half, iu + half + 1, dtype=float),
                             np.arange(iv - half, iv + half + 1, dtype=float))
        dist = np.hypot(uu - c[0], vv - c[1])
        ring = (dist >= r_in) & (dist <= r_out)
        a = np.stack([np.ones(ring.sum()), uu[ring] - c[0], vv[ring] - c[1]], axis=1)
        b = win[ring]
        keep = np.ones(len(b), dtype=bool)
        for _ in range(3):  # robust plane: drop ring pixels that are not background
            coef, *_ = np.linalg.lstsq(a[keep], b[keep], rcond=None)
            res = b - a @ coef
            mad = float(np.median(np.abs(res[keep]))) * 1.4826 + 1e-9
            new = np.abs(res) < 3.0 * mad
            if new.sum() < 6 or np.array_equal(new, keep):
                break
            keep = new
        inner = dist < r_in
        plane = coef[0] + coef[1] * (uu[inner] - c[0]) + coef[2] * (vv[inner] - c[1])
        s = plane - win[inner]
        total = float(s.sum())
        if not total > 0:
            raise InputError("tip", (round(float(c[0]), 1), round(float(c[1]), 1)),
                             "shows no dark disc")
        depth = float(s[dist[inner] < radius_px].mean())  # mean darkening over the disc
        core = float(win[dist < 0.7 * radius_px].mean())
        sector = np.floor((np.arctan2(vv - c[1], uu - c[0]) + math.pi) / (math.pi / 4))
        medians = [float(np.median(win[ring & (sector % 8 == k)])) for k in range(8)]
        contrast = min(medians) - core
        crowded = (max(medians) - min(medians)) / max(max(medians) - core, 1.0)
        c = np.array([float((s * uu[inner]).sum()) / total, float((s * vv[inner]).sum()) / total])
    return c, depth, contrast, crowded


def noise_level(image: NDArray[np.generic]) -> float:
    """Robust white-noise σ (grey levels) from neighbouring-pixel differences.

    The variance of the smallest 80 % of the differences, corrected for that truncation of
    a normal law (edges fall in the discarded 20 %), halved; never below the rounding noise
    of integer grey levels, 1/√12 (so a clean or JPEG-smoothed frame does not give 0).
    """
    return differences_noise(np.diff(_check_image(image), axis=1).ravel())


def differences_noise(d: NDArray[np.float64]) -> float:
    """σ of the pixels whose neighbouring differences are `d` (see `noise_level`)."""
    d = np.abs(np.asarray(d, dtype=float).ravel())
    if d.size < 10:
        raise InputError("image", f"{d.size} differences", "are too few to measure the noise")
    n = max(int(_KEEP * d.size), 1)
    kept = np.partition(d, n - 1)[:n]
    var = float(np.mean(kept**2)) / _TRUNCATION / 2.0
    return max(math.sqrt(var), _ROUNDING)


def fit_disc(
    image: NDArray[np.generic], guess: ArrayLike, radius_px: float
) -> tuple[NDArray[np.float64], float]:
    """Sub-pixel centre of a dark disc beside a dark straight edge, and the fit's RMS residual.

    Model (shapes are disjoint, so their darkenings add, blurred or not): a background plane
    − A · ½ erfc((|p − c| − R) / √2σ) − B · ½ erfc((d − n·(p − c)) / √2σ), the last term an
    object edge at distance d from the centre along n (B may fit to 0). It serves a fibre
    touching the object, whose edge biases the centroid of `refine_tip`. Fitted with a
    soft-L1 loss; a few ms.
    """
    img = _check_image(image)
    _check_radius(radius_px)
    c0 = np.asarray(guess, dtype=float).reshape(2)
    half = math.ceil(radius_px + 6)
    iu, iv = int(np.rint(c0[0])), int(np.rint(c0[1]))
    h, w = img.shape
    if iu - half < 0 or iv - half < 0 or iu + half >= w or iv + half >= h:
        raise InputError("tip", (round(float(c0[0]), 1), round(float(c0[1]), 1)),
                         "is too close to the image border to be located")
    win = img[iv - half: iv + half + 1, iu - half: iu + half + 1].ravel()
    du, dv = (a.ravel() for a in np.meshgrid(np.arange(-half, half + 1.0),
                                             np.arange(-half, half + 1.0)))
    cu0, cv0 = float(c0[0] - iu), float(c0[1] - iv)
    dist = np.hypot(du - cu0, dv - cv0)
    ring = (dist > radius_px + 3) & (dist < radius_px + 6)
    sector = np.floor((np.arctan2(dv - cv0, du - cu0) + math.pi) / (math.pi / 4)) % 8
    med = np.array([np.median(win[ring & (sector == k)]) for k in range(8)])
    phi0 = -math.pi + (int(np.argmin(med)) + 0.5) * math.pi / 4  # towards the darkest side
    bg = float(med.max())
    k = 1.0 / math.sqrt(2.0)

    def residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
        cu, cv, a, sb, b0, bu, bv, phi, dd, b = p
        disc = 0.5 * erfc((np.hypot(du - cu, dv - cv) - radius_px) * k / sb)
        along = (du - cu) * math.cos(phi) + (dv - cv) * math.sin(phi)
        edge = 0.5 * erfc((dd - along) * k / sb)
        return np.asarray(b0 + bu * du + bv * dv - a * disc - b * edge - win)

    r = radius_px
    x0 = np.array([cu0, cv0, max(bg - float(win.min()), 2.0), 1.0, bg, 0.0, 0.0, phi0,
                   r + 2.0, max(bg - float(med.min()), 1.0)])
    lo = np.array([cu0 - r, cv0 - r, 1.0, 0.3, -50.0, -30.0, -30.0, phi0 - 1.2, r - 1.0, 0.0])
    hi = np.array([cu0 + r, cv0 + r, 600.0, 6.0, 400.0, 30.0, 30.0, phi0 + 1.2, half + 3.0,
                   400.0])
    sol = least_squares(residual, np.clip(x0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi),
                        loss="soft_l1", f_scale=5.0)
    return np.array([iu + sol.x[0], iv + sol.x[1]]), float(np.sqrt(np.mean(sol.fun**2)))


def detect_tips(
    image: NDArray[np.generic],
    radius_px: float,
    min_depth: float = 40.0,
    max_tips: int | None = None,
) -> NDArray[np.float64]:
    """Sub-pixel centres (k, 2) of the dark discs of radius ≈ `radius_px` in `image`.

    `min_depth` is the least darkening (grey levels) of a disc below its surroundings; the
    result is sorted by decreasing depth and cut at `max_tips`.
    """
    img = _check_image(image)
    _check_radius(radius_px)
    f = img.astype(np.float32)
    # Smooth first (a matched-ish filter), so that the top-hat is not biased by noise.
    smooth = cv2.GaussianBlur(f, (0, 0), max(radius_px / 2, 0.8))
    k = 2 * math.ceil(2 * radius_px + 2) + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))  # separable: fast
    smooth = cv2.morphologyEx(smooth, cv2.MORPH_CLOSE, kernel) - smooth
    nms = 2 * math.ceil(radius_px) + 1
    peak = cv2.dilate(smooth, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (nms, nms)))
    margin = math.ceil(radius_px + 7)
    cand = (smooth >= peak) & (smooth > 0.5 * min_depth)
    cand[:margin, :] = False
    cand[-margin:, :] = False
    cand[:, :margin] = False
    cand[:, -margin:] = False
    vs, us = np.nonzero(cand)
    order = np.argsort(-smooth[vs, us])[:_MAX_CANDIDATES]
    found: list[tuple[float, float, float]] = []
    noise: float | None = None
    for u, v in zip(us[order], vs[order], strict=True):
        if any(math.hypot(u - fu, v - fv) < 2 * radius_px for fu, fv, _ in found):
            continue
        try:
            c, depth, contrast, crowded = _refine(img, (u, v), radius_px)
            if crowded > _CROWDED:  # another dark shape in the ring: fit a disc model
                if noise is None:
                    noise = noise_level(img)
                fitted, rms = fit_disc(img, c, radius_px)
                if rms < 2.0 * noise + 1.0:  # kept only where the model explains the pixels
                    c = fitted
        except InputError:
            continue
        if depth < min_depth or contrast < 0.5 * min_depth:
            continue
        if math.hypot(c[0] - u, c[1] - v) > radius_px:
            continue
        if any(math.hypot(c[0] - fu, c[1] - fv) < 2 * radius_px for fu, fv, _ in found):
            continue
        found.append((float(c[0]), float(c[1]), depth))
    found.sort(key=lambda t: -t[2])
    if max_tips is not None:
        found = found[:max_tips]
    return np.array([[u, v] for u, v, _ in found], dtype=float).reshape(-1, 2)
