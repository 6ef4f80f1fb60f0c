"""Tracking fibre tips: each finger's disc fitted where it must be, keeping its identity.

A tip is searched only inside a window around its prediction (its base seen through the
finger's homography, eq. (18), or its last position), wide enough for the largest bending
the fibre survives (eq. (13a)). Candidates are the peaks of a black top-hat in the window;
each is fitted by `discfit` (a disc, or a disc beside the object's edge), and the one whose
fit explains the pixels is kept. Every tip comes back with a status; a rejected one has NaN
coordinates and the reason. Thresholds follow from the camera model (the disc radius in
pixels) and from the frame itself (its noise and contrast).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from microdex.errors import InputError
from microdex.mechanics.beam import bending, second_moment
from microdex.model import Finger
from microdex.vision.camera_model import CameraModel
from microdex.vision.discfit import DiscFit, fit_disc_window
from microdex.vision.tips import _check_radius, differences_noise

_CANDIDATES = 4  # top-hat peaks tried per window, strongest first
_OUTLIERS = 0.25  # share of the disc's pixels the fit may drop (dust) before rejection
_MODEL_ERR = 0.03  # residual allowed per grey level of depth (the erfc disc is approximate)
_MAX_BLUR = 5.0  # px: a fitted blur beyond this is not a fibre tip in focus
_AMBIGUOUS = 0.7  # peaks this strong relative to a kept one are fitted too (ambiguity)
_FLOOR_PX = 0.05  # σ floor (px): model error of the erfc disc beside an edge


@dataclass(frozen=True, eq=False)
class TipTrack:
    """One finger's tip in one frame.

    `status` is "tracked" or "lost"; `uv` (px) and `cov_px` (2×2, px²) are NaN when lost,
    `reason` then says why. `residual` is the fit's RMS residual and `noise` the frame's
    pixel σ (grey levels); `depth` the disc's darkening.
    """

    finger: int
    status: str
    uv: NDArray[np.float64]
    cov_px: NDArray[np.float64]
    residual: float
    noise: float
    depth: float
    reason: str = ""

    @property
    def tracked(self) -> bool:
        """True when the tip was located."""
        return self.status == "tracked"

    @property
    def sigma_px(self) -> NDArray[np.float64]:
        """Standard deviations (σu, σv) of `uv` (px)."""
        return np.sqrt(np.diag(self.cov_px))


def tip_radius_px(finger: Finger, camera: CameraModel) -> float:
    """The fibre's radius R_d in pixels of `camera` (object-plane pixel size)."""
    return finger.radius / camera.metres_per_pixel


def max_bending(finger: Finger) -> float:
    """Largest bending |B − F| (m) before the root yields, eq. (13a) with eq. (1):
    F = σ_y I / (H R_d), |d| = F / k."""
    force = finger.yield_strength * second_moment(finger.radius) / (finger.length
                                                                    * finger.radius)
    return float(bending(force, finger))


def _lost(finger: int, reason: str, noise: float) -> TipTrack:
    """A tip not found: NaN position, covariance, residual and depth, and the reason."""
    nan = np.full(2, math.nan)
    return TipTrack(finger, "lost", nan, np.full((2, 2), math.nan), math.nan, noise, math.nan,
                    reason)


def _window(img: NDArray[np.generic], centre: NDArray[np.float64], half: int
            ) -> tuple[NDArray[np.float64], int, int] | None:
    """The square window (float) of half-size `half` around `centre`, clipped to the
    image, and its origin."""
    h, w = img.shape
    iu, iv = int(np.rint(centre[0])), int(np.rint(centre[1]))
    u0, v0, u1, v1 = max(iu - half, 0), max(iv - half, 0), min(iu + half + 1, w), \
        min(iv + half + 1, h)
    if u1 - u0 < 8 or v1 - v0 < 8:
        return None
    return img[v0:v1, u0:u1].astype(float), u0, v0


def _candidates(win: NDArray[np.float64], radius: float) -> list[tuple[int, int, float]]:
    """The strongest dark-disc peaks (u, v, strength) of a window: black top-hat, smoothed."""
    f = win.astype(np.float32)
    k = 2 * math.ceil(2 * radius + 2) + 1
    closed = cv2.morphologyEx(f, cv2.MORPH_CLOSE,
                              cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)),
                              borderType=cv2.BORDER_REPLICATE)
    th = cv2.GaussianBlur(closed - f, (0, 0), max(radius / 2, 0.8))
    n = 2 * math.ceil(radius) + 1
    peak = cv2.dilate(th, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (n, n)))
    vs, us = np.nonzero((th >= peak) & (th > 0.1 * float(th.max())))
    order = np.argsort(-th[vs, us])[:_CANDIDATES]
    return [(int(us[i]), int(vs[i]), float(th[vs[i], us[i]])) for i in order]


def _edge_direction(win: NDArray[np.float64], c: NDArray[np.float64], radius: float,
                    depth: float) -> float | None:
    """Direction (rad) of a dark shape in the ring around the disc, or None if the ring is
    even (darkest − brightest of 8 sectors within 15 % of the depth)."""
    vv, uu = np.mgrid[0:win.shape[0], 0:win.shape[1]]
    d = np.hypot(uu - c[0], vv - c[1])
    ring = (d > radius + 3) & (d < radius + 7)
    sector = (np.floor((np.arctan2(vv[ring] - c[1], uu[ring] - c[0]) + math.pi)
                       / (math.pi / 4)) % 8).astype(int)
    count = np.bincount(sector, minlength=8)
    if np.any(count == 0):
        return None
    med = np.bincount(sector, weights=win[ring], minlength=8) / count  # sector means
    if med.max() - med.min() < 0.15 * max(depth, 1.0):
        return None
    return -math.pi + (int(np.argmin(med)) + 0.5) * math.pi / 4


def _fit(img: NDArray[np.generic], guess: NDArray[np.float64], radius: float,
         noise: float) -> tuple[DiscFit | None, int, int]:
    """The fit (a disc, or a disc beside an edge when the ring around it is uneven) near an
    image position `guess`; with the window's origin."""
    half = math.ceil(radius + 8)
    got = _window(img, guess, half)
    if got is None:
        return None, 0, 0
    win, u0, v0 = got
    g = (float(guess[0] - u0), float(guess[1] - v0))
    depth = float(win.max() - win.min())
    phi = _edge_direction(win, np.array(g), radius, depth)
    fit = fit_disc_window(win, g, radius, noise, phi)
    if phi is not None and (fit is None or fit.params[9] < 2.0 * noise):
        fit = fit_disc_window(win, g, radius, noise)  # the edge term fitted nothing
    return fit, u0, v0


def _judge(fit: DiscFit, moved: float, radius: float, noise: float, min_depth: float,
           contrast: float) -> str:
    """Why a fit is rejected ("" if it is kept); `moved` is its distance from the peak."""
    if moved > radius + 1.0:
        return f"the fit drifted {moved:.1f} px from its top-hat peak"
    if not fit.blur < _MAX_BLUR:
        return f"fitted blur {fit.blur:.1f} px above {_MAX_BLUR:.0f} px: no fibre in focus"
    if fit.depth < min_depth:
        return f"disc depth {fit.depth:.1f} below the frame's threshold {min_depth:.1f}"
    if fit.outliers > _OUTLIERS:
        return f"{100 * fit.outliers:.0f} % of the disc unexplained (occluded or dust)"
    bound = 2.5 * noise + _MODEL_ERR * min(fit.depth, contrast)
    if fit.rms > bound:
        return f"fit residual {fit.rms:.1f} above {bound:.1f} grey levels (occluded or dust)"
    sig = float(np.sqrt(np.max(np.diag(fit.cov))))
    if not sig < 0.25 * radius:
        return f"centre σ {sig:.2f} px: the disc is not located"
    return ""


def track_tips(
    image: NDArray[np.generic],
    predictions: ArrayLike,
    radius_px: float,
    search_px: float,
    noise: float | None = None,
) -> tuple[TipTrack, ...]:
    """Each finger's tip (one per row of `predictions`, px) within `search_px` of it.

    `radius_px` is the fibre radius in pixels (`tip_radius_px`), `noise` the pixel σ (grey
    levels; measured in the search windows if None).
    """
    img = np.asarray(image)  # windows are converted to float one by one
    if img.ndim != 2 or img.size == 0:
        raise InputError("image", getattr(img, "shape", None), "must be a non-empty H×W array")
    pred = np.asarray(predictions, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(pred)):
        raise InputError("predictions", pred.tolist(), "must be finite pixel positions")
    _check_radius(radius_px)
    if not (math.isfinite(search_px) and search_px >= 0):
        raise InputError("search radius", search_px, "must be a finite number of pixels ≥ 0")
    half = math.ceil(search_px + 1.5 * radius_px + 10)
    wins = [_window(img, p, half) for p in pred]
    if noise is None:
        diffs = [np.diff(w[0][::3], axis=1).ravel() for w in wins if w is not None]
        noise = differences_noise(np.concatenate(diffs)) if diffs else 1.0
    found: list[tuple[DiscFit, NDArray[np.float64]]] = []  # accepted discs, all windows
    reasons = ["no dark disc in the search window"] * len(pred)
    for i, (p, got) in enumerate(zip(pred, wins, strict=True)):
        if got is None:
            reasons[i] = f"predicted at ({p[0]:.0f}, {p[1]:.0f}) px, outside the image"
            continue
        win, u0, v0 = got
        contrast = float(np.percentile(win[::2, ::2], 90) - win.min())
        min_depth = max(5.0 * noise, 0.2 * contrast)
        first = 0.0
        direct = _fit(img, p, radius_px, noise)  # a tip tracked from its last position
        if direct[0] is not None:
            uv = direct[0].centre + np.array(direct[1:])
            if not _judge(direct[0], math.hypot(*(uv - p)), radius_px, noise, min_depth,
                          contrast):
                if not any(math.hypot(*(uv - other)) < radius_px for _, other in found):
                    found.append((direct[0], uv))
                continue
        for cu, cv, strength in _candidates(win, radius_px):
            c = np.array([cu + u0, cv + v0], dtype=float)
            if math.hypot(*(c - p)) > search_px + radius_px or strength < _AMBIGUOUS * first:
                continue
            seen = [uv for _, uv in found if math.hypot(*(uv - c)) < radius_px]
            if seen:  # this disc was fitted from another window
                first = first or (strength if _nearest(pred, seen[0]) == i else 0.0)
                continue
            fit, fu, fv = _fit(img, c, radius_px, noise)
            if fit is None:
                reasons[i] = "the disc fit failed (window at the image border or no convergence)"
                continue
            uv = fit.centre + np.array([fu, fv])
            if any(math.hypot(*(uv - other)) < radius_px for _, other in found):
                continue  # the same disc, reached from another peak
            why = _judge(fit, math.hypot(*(uv - c)), radius_px, noise, min_depth, contrast)
            if why:
                reasons[i] = why
                continue
            found.append((fit, uv))
            first = first or (strength if _nearest(pred, uv) == i else 0.0)
    return _assign(pred, found, search_px + radius_px, reasons, noise)


def _alike(a: DiscFit, b: DiscFit) -> bool:
    """Two fits that could be the same kind of fibre tip: depths within `_AMBIGUOUS` of
    each other, blurs within 30 %."""
    ratio = min(a.depth, b.depth) / max(a.depth, b.depth)
    return ratio > _AMBIGUOUS and abs(a.blur - b.blur) < 0.3 * max(a.blur, b.blur)


def _nearest(pred: NDArray[np.float64], uv: NDArray[np.float64]) -> int:
    """The finger whose prediction is nearest an image position."""
    return int(np.argmin(np.hypot(*(pred - uv).T)))


def _assign(pred: NDArray[np.float64], found: list[tuple[DiscFit, NDArray[np.float64]]],
            reach: float, reasons: list[str], noise: float) -> tuple[TipTrack, ...]:
    """Give each finger one disc within `reach` of its prediction, the total distance least
    (Hungarian); a finger left with two comparable unclaimed discs is lost (ambiguous)."""
    n, m = len(pred), len(found)
    dist = np.array([[math.hypot(*(uv - p)) for _, uv in found] for p in pred]).reshape(n, m)
    cost = np.where(dist <= reach, dist, 1e9)
    owner = {int(d): int(i) for i, d in zip(*linear_sum_assignment(cost), strict=True)
             if cost[i, d] < 1e9}
    by_finger = {i: d for d, i in owner.items()}
    out = []
    for i in range(n):
        d = by_finger.get(i)
        if d is None:
            out.append(_lost(i, reasons[i], noise))
            continue
        fit, uv = found[d]
        orphan = [j for j in range(n) if j != i and j not in by_finger and dist[j, d] <= reach]
        if orphan:
            out.append(_lost(i, f"the only disc within reach of fingers {i} and {orphan[0]}: "
                             "whose it is is ambiguous", noise))
            continue
        rivals = [found[k][0] for k in range(m) if k != d and k not in owner
                  and dist[i, k] <= reach]
        if any(_alike(r, fit) for r in rivals):
            out.append(_lost(i, f"{len(rivals) + 1} fibre-like discs in the search window",
                             noise))
            continue
        cov = fit.cov + np.eye(2) * _FLOOR_PX**2
        out.append(TipTrack(i, "tracked", uv, cov, fit.rms, noise, fit.depth))
    return tuple(out)
