"""Anti-aliased rendering of the station as the front camera sees it.

Shapes are drawn with exact-enough area coverage: pixels whose centre lies within 0.75 px
of a boundary are supersampled 16×16, the others are fully in or out. A straight edge thus
crosses the 50 % level at its true sub-pixel position, which is what detection is checked
against. Optics (illumination, blur, noise) are applied after the geometry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.mechanics.supports import support_triangles
from microdex.model import Body, Pose, Scene
from microdex.vision.camera_model import CameraModel

_SUPERSAMPLE = 16
_BAND = 0.75  # px: beyond this from a boundary a pixel is entirely in or out

Cover = tuple[tuple[slice, slice], NDArray[np.float64]] | None
Sdf = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Optics:
    """Grey levels (0–255) of each element and the image defects of the synthetic camera.

    `illumination_gradient` is the relative change of brightness across the image width,
    `vignetting` the relative loss at the corners, `blur_sigma_px` a Gaussian defocus and
    `noise_sigma` additive Gaussian noise in grey levels. Supports (tip holders) lie at the
    fibre roots, about H_d behind the focal plane, and get an extra `support_blur_px`.
    """

    background: float = 200.0
    substrate: float = 140.0
    object: float = 70.0
    support: float = 120.0
    tip: float = 25.0
    blur_sigma_px: float = 1.0
    noise_sigma: float = 2.0
    illumination_gradient: float = 0.10
    vignetting: float = 0.08
    support_blur_px: float = 15.0

    def __post_init__(self) -> None:
        for name in ("blur_sigma_px", "noise_sigma", "illumination_gradient", "vignetting",
                     "support_blur_px"):
            v = getattr(self, name)
            if not v >= 0:
                raise InputError(f"optics.{name}", v, "must be zero or positive")


@dataclass(frozen=True)
class StationView:
    """What is in front of the camera, in the work frame W (metres).

    `tips` are fibre-tip centres (n, 2) drawn as dark discs of radius `tip_radius`; `body` at
    `pose` is the object; `supports` are tip-holder polygons (already in W); the substrate is
    the half-plane y < `substrate_level` (None hides it).
    """

    tips: tuple[tuple[float, float], ...] = ()
    tip_radius: float = 3.5e-6
    body: Body | None = None
    pose: Pose = field(default_factory=Pose)
    supports: tuple[tuple[tuple[float, float], ...], ...] = ()
    substrate_level: float | None = 0.0

    @classmethod
    def of(
        cls,
        tips: ArrayLike = (),
        tip_radius: float = 3.5e-6,
        body: Body | None = None,
        pose: Pose | None = None,
        supports: Sequence[ArrayLike] = (),
        substrate_level: float | None = 0.0,
    ) -> StationView:
        """Build a view from arrays (tips (n, 2), supports as (m, 2) polygons)."""
        t = np.asarray(tips, dtype=float).reshape(-1, 2)
        sup = tuple(
            tuple((float(x), float(y)) for x, y in np.asarray(s, dtype=float)) for s in supports
        )
        return cls(
            tuple((float(x), float(y)) for x, y in t), tip_radius, body, pose or Pose(), sup,
            substrate_level,
        )


def _defocused_cover(shape: tuple[int, int], polys: Sequence[NDArray[np.float64]],
                     blur_px: float) -> NDArray[np.float64]:
    """Coverage of polygons blurred by `blur_px`; heavy blur is done at quarter scale."""
    if blur_px < 4.0:
        sup = np.zeros(shape)
        for p in polys:
            _paint_polygon(sup, p, 1.0)
        if blur_px > 0:
            sup = np.asarray(cv2.GaussianBlur(sup, (0, 0), blur_px,
                                              borderType=cv2.BORDER_REPLICATE), dtype=float)
        return sup
    # Sharp detail is lost under the blur anyway: rasterise 4× smaller (anti-aliased, with
    # sub-pixel vertices) by OpenCV's polygon filler, blur there, and scale back up.
    k = 4
    small = np.zeros((math.ceil(shape[0] / k), math.ceil(shape[1] / k)), dtype=np.float32)
    for p in polys:
        q = np.rint(((p + 0.5) / k - 0.5) * 16).astype(np.int32)  # 4 fractional bits
        cv2.fillConvexPoly(small, q, 1.0, lineType=cv2.LINE_AA, shift=4)
    soft = cv2.GaussianBlur(small, (0, 0), blur_px / k, borderType=cv2.BORDER_REPLICATE)
    big = cv2.resize(soft, (small.shape[1] * k, small.shape[0] * k),
                     interpolation=cv2.INTER_LINEAR)
    return np.clip(big[: shape[0], : shape[1]].astype(float), 0.0, 1.0)


def view_of_scene(
    scene: Scene,
    pose: Pose,
    tips: ArrayLike,
    bases: ArrayLike | None = None,
    supports: bool = False,
) -> StationView:
    """The view of a scene's state: its object at `pose`, fibre tips (3, 2) of radius R_d,
    the substrate at its level, and (if `supports`) the tip holders at `bases` (or the tips).
    """
    t = np.asarray(tips, dtype=float).reshape(-1, 2)
    polys = support_triangles(scene.station, t if bases is None else bases) if supports else ()
    return StationView.of(t, scene.finger.radius, scene.body, pose, polys,
                          scene.substrate.level)


def _convex_sdf(poly: NDArray[np.float64]) -> Sdf:
    """Signed 'distance' (max over edge half-planes) of a convex polygon, any orientation."""
    p = np.asarray(poly, dtype=float)
    x, y = p[:, 0], p[:, 1]
    area2 = float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())
    if area2 < 0:
        p = p[::-1]
    d = np.roll(p, -1, axis=0) - p
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)
    n /= np.hypot(n[:, 0], n[:, 1])[:, None]
    c = np.einsum("ij,ij->i", n, p)

    def sdf(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        out = n[0, 0] * u + n[0, 1] * v - c[0]
        for k in range(1, len(c)):
            out = np.maximum(out, n[k, 0] * u + n[k, 1] * v - c[k])
        return out

    return sdf


def _coverage(
    shape: tuple[int, int], bbox: tuple[float, float, float, float], sdf: Sdf
) -> Cover:
    """Area coverage (0..1) of a shape over the pixels of its bounding box."""
    h, w = shape
    u0 = max(int(np.floor(bbox[0] - 1)), 0)
    v0 = max(int(np.floor(bbox[1] - 1)), 0)
    u1 = min(int(np.ceil(bbox[2] + 2)), w)
    v1 = min(int(np.ceil(bbox[3] + 2)), h)
    if u1 <= u0 or v1 <= v0:
        return None
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    d = sdf(uu, vv)
    cov = (d < 0).astype(float)
    band = np.abs(d) < _BAND
    if band.any():
        off = (np.arange(_SUPERSAMPLE) + 0.5) / _SUPERSAMPLE - 0.5
        ou, ov = (a.ravel() for a in np.meshgrid(off, off))
        su = uu[band][:, None] + ou[None, :]
        sv = vv[band][:, None] + ov[None, :]
        cov[band] = (sdf(su, sv) < 0).mean(axis=1)
    return (slice(v0, v1), slice(u0, u1)), cov


def _paint(img: NDArray[np.float64], cover: Cover, level: float,
           free: NDArray[np.float64] | None = None) -> None:
    """Paint `level` over `img` with the coverage; `free` tracks the uncovered share."""
    if cover is None:
        return
    sl, cov = cover
    img[sl] = img[sl] * (1.0 - cov) + level * cov
    if free is not None:
        free[sl] *= 1.0 - cov


@lru_cache(maxsize=8)
def _substrate_cover(camera: CameraModel, level: float) -> NDArray[np.float64]:
    """Area coverage of the substrate half-plane y < level, over the whole image (cached)."""
    img = np.zeros((camera.height, camera.width), dtype=float)
    cx = camera.image_to_work(np.array([camera.width / 2, camera.height / 2]))[0]
    span = 4.0 * max(camera.width, camera.height) * camera.metres_per_pixel
    sub = np.array([[cx - span, level], [cx + span, level], [cx + span, level - span],
                    [cx - span, level - span]])
    _paint_polygon(img, camera.work_to_image(sub), 1.0)
    img.setflags(write=False)
    return img


def render_geometry(view: StationView, camera: CameraModel, optics: Optics) -> NDArray[np.float64]:
    """Noise-free, unblurred grey levels (float) of the view, uniformly lit."""
    shape = (camera.height, camera.width)
    img = np.full(shape, optics.background, dtype=float)
    free = np.ones(shape)  # share of each pixel still showing the background
    if view.supports:
        # Tip holders sit at the fibre roots, H_d behind the focal plane: drawn defocused.
        polys = [camera.work_to_image(np.asarray(p, dtype=float)) for p in view.supports]
        sup = _defocused_cover(shape, polys, optics.support_blur_px)
        img = img * (1.0 - sup) + optics.support * sup
        free *= 1.0 - sup
    if view.body is not None:
        poly = camera.work_to_image(view.pose.to_world(view.body.points))
        _paint_polygon(img, poly, optics.object, free)
    r_px = view.tip_radius / camera.metres_per_pixel
    for t in view.tips:
        c = camera.work_to_image(np.asarray(t, dtype=float))
        cu, cv = float(c[0]), float(c[1])

        def disc(u: NDArray[np.float64], v: NDArray[np.float64],
                 cu: float = cu, cv: float = cv) -> NDArray[np.float64]:
            return np.asarray(np.hypot(u - cu, v - cv) - r_px)

        _paint(img, _coverage(shape, (cu - r_px, cv - r_px, cu + r_px, cv + r_px), disc),
               optics.tip, free)
    if view.substrate_level is not None:
        # The substrate is the backdrop below its line: it replaces only the background
        # still visible (so an object resting on the line leaves no painter's seam, and
        # whatever is drawn over the substrate stays on top).
        cover = np.minimum(_substrate_cover(camera, view.substrate_level), free)
        img += (optics.substrate - optics.background) * cover
    return img


def _paint_polygon(img: NDArray[np.float64], poly_px: NDArray[np.float64], level: float,
                   free: NDArray[np.float64] | None = None) -> None:
    lo, hi = poly_px.min(axis=0), poly_px.max(axis=0)
    _paint(img, _coverage(img.shape[:2], (lo[0], lo[1], hi[0], hi[1]), _convex_sdf(poly_px)),
           level, free)


def illumination_field(camera: CameraModel, optics: Optics) -> NDArray[np.float64]:
    """Multiplicative brightness: a linear left-to-right gradient and a radial vignetting."""
    return _illumination(camera.width, camera.height, optics.illumination_gradient,
                         optics.vignetting)


@lru_cache(maxsize=8)
def _illumination(width: int, height: int, gradient: float, vignetting: float
                  ) -> NDArray[np.float64]:
    u = (np.arange(width) - (width - 1) / 2) / (width / 2)
    v = (np.arange(height) - (height - 1) / 2) / (width / 2)
    uu, vv = np.meshgrid(u, v)
    r2 = (uu**2 + vv**2) / (1.0 + (height / width) ** 2)
    field = 1.0 + 0.5 * gradient * (uu + 0.3 * vv) - vignetting * r2
    field.setflags(write=False)
    return field


def render(
    view: StationView,
    camera: CameraModel,
    optics: Optics,
    rng: np.random.Generator | None = None,
) -> NDArray[np.uint8]:
    """The image the synthetic camera takes of `view`: geometry, lighting, blur, noise."""
    img = render_geometry(view, camera, optics) * illumination_field(camera, optics)
    if optics.blur_sigma_px > 0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), optics.blur_sigma_px,
                                          borderType=cv2.BORDER_REPLICATE), dtype=float)
    if optics.noise_sigma > 0:
        gen = rng if rng is not None else np.random.default_rng()
        img += optics.noise_sigma * gen.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
