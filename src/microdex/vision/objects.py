"""The object's pose from an image: threshold, blob, rough rectangle, then sub-pixel edges.

The dark object above the substrate line is segmented (Otsu), its largest blob boxed with
`cv2.minAreaRect`; each of the four edges is then located to a few hundredths of a pixel
from intensity profiles across it: a blurred step a + b Φ((s − e)/σ) is fitted to each
(`edgefit`; with the substrate's own blurred step where its line crosses the profile outside
the object), σ per profile first, then their median held with windows of ±(3σ + 2) px.
Profiles the step does not explain (a fibre tip or dust beside the edge) are dropped, and a
robust straight line is fitted through the edge points. Corners are the intersections of
neighbouring lines; the centre is their mean, the angle the mean edge direction modulo the
shape's symmetry (90° for a square)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError
from microdex.model import Body, Pose
from microdex.vision.camera_model import CameraModel
from microdex.vision.edgefit import fit_steps

_HALF_PROFILE = 6.0  # px each side of the edge, at least (3σ + 2 px once σ is known)
_SAMPLES = 49  # along a profile
_MIN_STEP = 15.0  # grey levels between the object and the outside
_RESIDUAL_RATIO, _RESIDUAL_FLOOR = 3.0, 0.5  # a profile's RMS residual beyond this is dropped
_MIN_POINTS = 8  # edge points a side needs
_AREA_MISS = math.log(1.44)  # |ln(blob area / body area)| that means a wrong camera model


@dataclass(frozen=True, eq=False)
class ObjectDetection:
    """A detected rectangle: pose in W (theta modulo `period`), corners and fit quality.

    `corners_px` (4, 2) are in the image; `edge_rms_px` is the RMS distance of the kept
    edge points to their lines; `side_lengths` (m) are the four measured edge lengths;
    `blur_px` the edges' fitted Gaussian blur σ (px, with the pixels' area and the profiles'
    interpolation), the median over their profiles.
    """

    pose: Pose
    period: float
    corners_px: NDArray[np.float64]
    side_lengths: NDArray[np.float64]
    edge_rms_px: float
    blur_px: float = math.nan


@lru_cache(maxsize=8)
def _above(camera: CameraModel, level: float | None, shape: tuple[int, ...]
           ) -> NDArray[np.bool_]:
    """Pixels whose centre lies above the substrate line y = level (all if None)."""
    if level is None:
        return np.ones(shape, dtype=bool)
    vv, uu = np.mgrid[0:shape[0], 0:shape[1]]
    y = camera.image_to_work(np.stack([uu, vv], axis=-1).astype(float))[..., 1]
    region = np.asarray(y > level)
    region.setflags(write=False)
    return region


def _segment(img: NDArray[np.float64], camera: CameraModel, level: float | None,
             min_area_px: int, tip_radius_px: float, area_px: float | None = None
             ) -> NDArray[np.float64]:
    """Contour points (n, 2) of the largest dark blob above the substrate line.

    The threshold is Otsu's; with the body's expected area `area_px`, Otsu's threshold of
    the dark class alone is tried too (a third, intermediate level such as a tip holder's
    shadow), and the blob whose area is nearer the body's is kept.
    """
    g = np.clip(img, 0, 255).astype(np.uint8)
    region = _above(camera, level, g.shape)
    if region.sum() < min_area_px:
        raise InputError("image", "substrate", "leaves no room above it for an object")
    thr, _ = cv2.threshold(g[region].reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    thresholds = [thr]
    dark = g[region & (g < thr)]
    if area_px is not None and dark.size > min_area_px:
        thresholds.append(cv2.threshold(dark.reshape(-1, 1), 0, 255,
                                        cv2.THRESH_BINARY + cv2.THRESH_OTSU)[0])
    best: tuple[float, NDArray[np.int32], int] | None = None
    k = 2 * math.ceil(tip_radius_px) + 5
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    for t in thresholds:
        mask = ((g < t) & region).astype(np.uint8)
        # Opening wider than a fibre tip detaches tips touching the object from its blob.
        opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
        if n < 2:
            continue
        j = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        area = int(stats[j, cv2.CC_STAT_AREA])
        miss = 0.0 if area_px is None else abs(math.log(max(area, 1) / area_px))
        if best is None or miss < best[0]:
            best = (miss, labels == j, area)
    if best is None:
        raise InputError("image", "object", "shows no dark object above the substrate")
    if area_px is not None and best[0] > _AREA_MISS:
        raise InputError("camera model", f"object of {best[2]} px",
                         f"is not the body's {area_px:.0f} px (sides off by more than "
                         f"{math.expm1(_AREA_MISS / 2):.0%}): the magnification or pixel pitch "
                         "is wrong")
    if best[2] < min_area_px:
        raise InputError("image", f"{best[2]} px",
                         f"largest dark blob is below the minimum object area {min_area_px} px")
    contours, _ = cv2.findContours(best[1].astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    return np.asarray(max(contours, key=len).reshape(-1, 2), dtype=float)


def _substrate_line(camera: CameraModel, level: float | None
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """A point of the substrate's line y = level in the image and its unit normal pointing
    into the substrate (None without a substrate)."""
    if level is None:
        return None
    q, q1, below = camera.work_to_image(np.array([[0.0, level], [1e-4, level],
                                                  [0.0, level - 1e-4]]))
    t = (q1 - q) / np.hypot(*(q1 - q))
    normal = np.array([-t[1], t[0]])
    return q, normal if np.dot(below - q, normal) > 0 else -normal


def _edge_points(img32: NDArray[np.float32], p0: NDArray[np.float64], p1: NDArray[np.float64],
                 outward: NDArray[np.float64], sigma: float | None,
                 substrate: tuple[NDArray[np.float64], NDArray[np.float64]] | None
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel points of the edge near the segment p0–p1 (outward normal given) and each
    one's fitted blur σ (px): a blurred step fitted to each profile across the edge
    (`edgefit`), σ fitted per profile if `sigma` is None, else held. Profiles whose object
    side reaches the substrate are kept only if too few others remain; profiles that the
    step does not explain (a fibre tip or dust beside the edge) are dropped."""
    d = p1 - p0
    length = float(np.hypot(*d))
    half = _HALF_PROFILE if sigma is None else max(_HALF_PROFILE, 3.0 * sigma + 2.0)
    # one profile per px along the middle 76 %; every other one in the first pass
    t = np.linspace(0.12, 0.88, max(int(length * (0.38 if sigma is None else 0.76)), 8))
    s = np.linspace(-half, half, _SAMPLES)
    base = p0[None, :] + t[:, None] * d[None, :]
    pts = base[:, None, :] + s[None, :, None] * outward[None, None, :]
    h, w = img32.shape
    inside = ((pts[..., 0] >= 0) & (pts[..., 0] <= w - 1) & (pts[..., 1] >= 0)
              & (pts[..., 1] <= h - 1)).all(axis=1)
    prof = cv2.remap(img32, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(float)
    n_end = max(round(2.5 / (s[1] - s[0])), 2)
    lo = np.median(prof[:, :n_end], axis=1)  # inside the object (dark)
    hi = np.median(prof[:, -n_end:], axis=1)  # outside
    rows = np.nonzero(inside & (hi - lo > _MIN_STEP))[0]
    empty = np.zeros((0, 2)), np.zeros(0)
    if len(rows) == 0:
        return empty
    prof, base = prof[rows], base[rows]
    mid = 0.5 * (lo[rows] + hi[rows])[:, None]
    above = prof >= mid
    cross = ~above[:, :-1] & above[:, 1:]  # rising 50 % crossings; start at the central one
    e0 = np.where(cross.any(axis=1), s[np.argmin(np.where(cross, np.abs(s[:-1]), np.inf),
                                                 axis=1)], 0.0)
    sig_ref = 1.5 if sigma is None else sigma
    sub = None
    mixed = np.zeros(len(rows), dtype=bool)
    if substrate is not None:
        q, normal = substrate
        dist = (pts[rows] - q) @ normal  # (n, m) px into the substrate
        clear = (dist.max(axis=1) < -3 * sig_ref) | (dist.min(axis=1) > 3 * sig_ref)
        inner = np.maximum(dist[:, 0], dist[:, 0] + (e0 + 0.5 - s[0]) * (outward @ normal))
        mixed = ~clear & (inner > -0.5)
        sub = np.where((clear | mixed)[:, None], -np.inf, dist)
    fit = fit_steps(prof, s, e0, sig_ref, sigma is None, sub)
    good = (np.isfinite(fit.e) & (fit.height > _MIN_STEP) & (np.abs(fit.e) < half - 1.0)
            & np.isfinite(fit.rms))
    if not good.any():
        return empty
    good &= fit.rms <= _RESIDUAL_RATIO * float(np.median(fit.rms[good])) + _RESIDUAL_FLOOR
    if (good & ~mixed).sum() >= _MIN_POINTS:
        good &= ~mixed
    return base[good] + fit.e[good, None] * outward, fit.sigma[good]


def _fit_line(pts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Robust total-least-squares line: (point, unit direction, RMS of kept points)."""
    keep = np.ones(len(pts), dtype=bool)
    for _ in range(5):
        c = pts[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(pts[keep] - c, full_matrices=False)
        direction, normal = vt[0], vt[1]
        r = (pts - c) @ normal
        mad = 1.4826 * float(np.median(np.abs(r[keep])))
        new = np.abs(r) <= max(3.0 * mad, 0.05)
        if np.array_equal(new, keep) or new.sum() < 5:
            break
        keep = new
    rms = float(np.sqrt(np.mean(((pts[keep] - c) @ normal) ** 2)))
    return c, direction, rms


def _intersect(c1: NDArray[np.float64], d1: NDArray[np.float64], c2: NDArray[np.float64],
               d2: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.column_stack([d1, -d2])
    t = np.linalg.solve(a, c2 - c1)
    return np.asarray(c1 + t[0] * d1)


def detect_object_pose(
    image: NDArray[np.generic],
    camera: CameraModel,
    body: Body | None = None,
    substrate_level: float | None = 0.0,
    min_area_px: int = 400,
    tip_radius_px: float = 4.0,
    segment_image: NDArray[np.generic] | None = None,
) -> ObjectDetection:
    """Pose (x, y, theta) in W of a dark square or rectangle in `image`.

    theta is returned in [−period/2, period/2): period 90° for a square (or `body=None`),
    180° for a rectangle, whose longer measured side is matched to the body's. Fibre tips
    (radius up to `tip_radius_px`) may touch the edges. The object is segmented in
    `segment_image` (e.g. the flat-fielded image; default `image`), its edges located in
    `image`.
    """
    img = np.asarray(image)
    if img.ndim != 2 or img.size == 0:
        raise InputError("image", getattr(img, "shape", None), "must be a non-empty H×W array")
    if body is not None and body.shape not in ("square", "rectangle"):
        raise InputError("body.shape", body.shape, "pose detection supports squares and "
                         "rectangles")
    f = img.astype(float)
    seg = f if segment_image is None else np.asarray(segment_image, dtype=float)
    if seg.shape != f.shape:
        raise InputError("segment_image", seg.shape, f"must have the image's shape {f.shape}")
    area = None
    if body is not None:
        x, y = body.points[:, 0], body.points[:, 1]
        area = abs(float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())) / 2 \
            / camera.metres_per_pixel**2
    contour = _segment(seg, camera, substrate_level, min_area_px, tip_radius_px, area)
    box = cv2.boxPoints(cv2.minAreaRect(contour.astype(np.float32))).astype(float)
    img32 = f.astype(np.float32)
    substrate = _substrate_line(camera, substrate_level)
    rms = blur = 0.0
    sigma: float | None = None  # the blur, fitted per profile in the first pass
    for _ in range(2):  # second pass: profiles centred on the refined lines, σ held
        centre = box.mean(axis=0)
        lines = []
        rms_all = []
        sigmas = []
        for k in range(4):
            p0, p1 = box[k], box[(k + 1) % 4]
            d = (p1 - p0) / np.hypot(*(p1 - p0))
            n = np.array([d[1], -d[0]])
            if np.dot(n, 0.5 * (p0 + p1) - centre) < 0:
                n = -n
            pts, sig = _edge_points(img32, p0, p1, n, sigma, substrate)
            if len(pts) < _MIN_POINTS:
                raise InputError("image", "object", f"edge {k + 1} could not be located")
            c, direction, r = _fit_line(pts)
            lines.append((c, direction))
            rms_all.append(r)
            sigmas.append(sig)
        box = np.array([_intersect(*lines[k - 1], *lines[k]) for k in range(4)])
        rms = float(np.sqrt(np.mean(np.square(rms_all))))
        sigma = blur = float(np.median(np.concatenate(sigmas)))
    work = camera.image_to_work(box)
    centre_w = work.mean(axis=0)
    edges = np.roll(work, -1, axis=0) - work
    sides = np.hypot(edges[:, 0], edges[:, 1])
    alpha = np.arctan2(edges[:, 1], edges[:, 0])
    theta = float(np.angle(np.exp(4j * alpha).sum()) / 4)  # mean direction mod 90°
    period = math.pi / 2
    if body is not None and body.shape == "rectangle":
        period = math.pi
        w_body, h_body = np.ptp(body.points[:, 0]), np.ptp(body.points[:, 1])
        along = np.abs(np.cos(alpha - theta)) > 0.5  # edges parallel to the object x axis
        long_along_x = sides[along].mean() >= sides[~along].mean()
        if long_along_x != (w_body >= h_body):
            theta += math.pi / 2
    theta = (theta + period / 2) % period - period / 2
    return ObjectDetection(Pose(float(centre_w[0]), float(centre_w[1]), theta), period, box,
                           sides, rms, blur)
