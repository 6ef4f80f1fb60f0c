"""The tracker and estimator on frames the project's renderer did not make.

An independent generator: every shape is blurred in closed form, never rasterised then
blurred. A rectangle under a Gaussian blur σ is the product of two erf differences in its
own axes (the Gaussian separates in any orthonormal frame); a disc of radius R at distance
ρ is P(|X| ≤ R) for X ~ N(ρ, σ² I₂), the CDF of a non-central χ² (2 degrees of freedom,
non-centrality ρ²/σ²) at R²/σ²; a half disc (a fibre half hidden) is a 1-D Gauss–Legendre
integral of erf differences. Disjoint shapes add their darkenings exactly. Each pixel is
the 3 × 3 Gauss–Legendre mean over its area. Then vignetting, Poisson and read noise,
JPEG. Ground truth is the geometry itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
import pytest
from scipy.special import ndtr
from scipy.stats import ncx2

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.mechanics.beam import stiffness
from microdex.model import Body, Finger, Pose, Scene
from microdex.vision import CameraModel
from microdex.vision.estimate import VisionEstimate, estimate_state

R_D = 3.5e-6
SIDE = 220e-6
FINGER = Finger()
K = stiffness(FINGER)
_GL = np.polynomial.legendre.leggauss(3)
_NODES = _GL[0] / 2  # pixel-area quadrature, offsets in (−½, ½)
_WEIGHTS = _GL[1] / 2


@dataclass
class Look:
    """What the generator's camera does to the scene."""

    magnification: float = 5.0
    blur: float = 1.0
    background: float = 200.0
    object: float = 70.0
    tip: float = 25.0
    substrate: float = 140.0
    read_noise: float = 0.5  # grey levels
    snr: float | None = None  # background − tip over the noise σ at the background
    vignetting: float = 0.08
    jpeg: int | None = None
    occlude: float = 0.0  # share of each grasping tip hidden (0 or 0.5)
    dust: bool = False
    extra: dict[str, float] = field(default_factory=dict)


def _pixels(u0: int, v0: int, u1: int, v1: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature points (h, w, 9) of the pixels [u0, u1) × [v0, v1)."""
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    ou, ov = np.meshgrid(_NODES, _NODES)
    return uu[..., None] + ou.ravel(), vv[..., None] + ov.ravel()


_W9 = np.outer(_WEIGHTS, _WEIGHTS).ravel()


Fn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _box(img: np.ndarray, centre: np.ndarray, reach: float, fn: Fn) -> None:
    """Add `fn(u, v)` (pixel-area means) to `img` over the box `reach` around `centre`."""
    h, w = img.shape
    u0, v0 = max(int(centre[0] - reach), 0), max(int(centre[1] - reach), 0)
    u1, v1 = min(int(centre[0] + reach) + 2, w), min(int(centre[1] + reach) + 2, h)
    if u1 <= u0 or v1 <= v0:
        return
    u, v = _pixels(u0, v0, u1, v1)
    img[v0:v1, u0:u1] += (fn(u, v) * _W9).sum(axis=-1)


def blurred_disc(u: np.ndarray, v: np.ndarray, c: np.ndarray, r: float, s: float) -> np.ndarray:
    """Gaussian-blurred disc indicator: the non-central χ² CDF (exact)."""
    rho2 = (u - c[0]) ** 2 + (v - c[1]) ** 2
    return np.asarray(ncx2.cdf(r * r / (s * s), 2, rho2 / (s * s)))


def blurred_rect(u: np.ndarray, v: np.ndarray, c: np.ndarray, half: tuple[float, float],
                 angle: float, s: float) -> np.ndarray:
    """Gaussian-blurred rectangle (image frame, `angle` CCW on screen): erf products."""
    ca, sa = math.cos(angle), math.sin(angle)
    a = (u - c[0]) * ca + (v - c[1]) * sa
    b = -(u - c[0]) * sa + (v - c[1]) * ca
    return ((ndtr((a + half[0]) / s) - ndtr((a - half[0]) / s))
            * (ndtr((b + half[1]) / s) - ndtr((b - half[1]) / s)))


def blurred_half_disc(u: np.ndarray, v: np.ndarray, c: np.ndarray, r: float, n: np.ndarray,
                      s: float) -> np.ndarray:
    """Blurred half disc {|p − c| < r, (p − c)·n < 0}: ∫ over t ∈ (−r, 0) along n of the
    normal density times an erf difference across (64-node Gauss–Legendre)."""
    x, w = np.polynomial.legendre.leggauss(64)
    t = (x - 1) * r / 2  # (−r, 0)
    half = np.sqrt(r * r - t * t)
    a = (u - c[0]) * n[0] + (v - c[1]) * n[1]
    b = -(u - c[0]) * n[1] + (v - c[1]) * n[0]
    dens = np.exp(-((a[..., None] - t) ** 2) / (2 * s * s)) / (math.sqrt(2 * math.pi) * s)
    across = ndtr((half - b[..., None]) / s) - ndtr((-half - b[..., None]) / s)
    return np.asarray((dens * across * w).sum(axis=-1) * r / 2)


@dataclass
class Truth:
    image: np.ndarray
    camera: CameraModel
    pose: Pose
    tips: np.ndarray  # (3, 2) m
    bases: np.ndarray  # (3, 2) m
    forces: np.ndarray  # (3, 2) N on the object
    grasping: tuple[int, ...]


def _to_px(cam: CameraModel, p: np.ndarray) -> np.ndarray:
    """The generator's own projection: u = u0 + x / m, v = v0 − y / m (camera roll 0)."""
    m = cam.pixel_pitch / cam.magnification
    return np.array([cam.origin_px[0] + p[..., 0] / m, cam.origin_px[1] - p[..., 1] / m]).T


def generate(look: Look, rng: np.random.Generator) -> Truth:
    """One frame: the square held by fingers 1 and 2 on opposite edges, finger 0 free."""
    cam = CameraModel(magnification=look.magnification)
    mpp = cam.pixel_pitch / cam.magnification
    theta = rng.uniform(-0.4, 0.4)
    pose = Pose(rng.uniform(-40e-6, 40e-6), rng.uniform(SIDE / 2 + 5e-6, SIDE / 2 + 20e-6),
                theta)
    ex = np.array([math.cos(theta), math.sin(theta)])
    ey = np.array([-ex[1], ex[0]])
    centre = np.array([pose.x, pose.y])
    tips, bases, forces = [], [], []
    free = centre + np.array([rng.uniform(-30e-6, 30e-6), SIDE / 2 + rng.uniform(30e-6, 40e-6)])
    tips.append(free)
    bases.append(free)
    forces.append(np.zeros(2))
    for sign in (+1, -1):
        n = sign * ex  # outward normal of the edge the fibre presses on
        f = rng.uniform(100e-6, 450e-6)
        tip = centre + n * (SIDE / 2 + R_D) + ey * rng.uniform(-70e-6, 70e-6)
        tips.append(tip)
        bases.append(tip - n * f / K)
        forces.append(-n * f)
    tips_a, bases_a = np.array(tips), np.array(bases)
    s = look.blur
    r_px = R_D / mpp
    img = np.full((cam.height, cam.width), look.background)
    c_px = _to_px(cam, centre)
    half = (SIDE / 2 / mpp, SIDE / 2 / mpp)
    _box(img, c_px, SIDE / mpp + 6 * s, lambda u, v: -(look.background - look.object)
         * blurred_rect(u, v, c_px, half, -theta, s))
    tips_px = _to_px(cam, tips_a)
    depth = look.background - look.tip
    for i, t in enumerate(tips_px):
        out = t - _to_px(cam, centre)
        out /= np.hypot(*out)  # from the object's centre through the tip
        if look.occlude and i > 0:
            # the outer half hidden behind a bar half as dark, which starts at the tip's
            # centre line and so stays clear of the object
            _box(img, t, r_px + 6 * s, lambda u, v, t=t, n=out: -depth
                 * blurred_half_disc(u, v, t, r_px, -n, s))
            oc = t + out * (r_px + 3.0)
            _box(img, oc, 3 * r_px + 6 * s, lambda u, v, oc=oc, n=out: -0.5 * depth
                 * blurred_rect(u, v, oc, (r_px + 3.0, r_px + 1.0), math.atan2(n[1], n[0]),
                                s))
        else:
            _box(img, t, r_px + 6 * s, lambda u, v, t=t: -depth
                 * blurred_disc(u, v, t, r_px, s))
        if look.dust and i > 0:
            # a speck 0.5–3 px from the tip's rim, away from the object
            d = t + out * (r_px + rng.uniform(0.5, 3.0) + 1.0)
            _box(img, d, 2 + 6 * s, lambda u, v, d=d: -0.6 * depth
                 * blurred_disc(u, v, d, 1.0, s))
    if look.dust:  # fibre-sized dust far from every tip
        for _ in range(3):
            d = np.array([rng.uniform(40, cam.width - 40), rng.uniform(40, 200)])
            if np.min(np.hypot(*(tips_px - d).T)) > 200:
                _box(img, d, r_px + 6 * s, lambda u, v, d=d: -(look.background - look.tip)
                     * blurred_disc(u, v, d, r_px, s))
    # the substrate: the half-plane below v0, blurred (1-D in v), behind the object
    v = np.arange(cam.height, dtype=float)[:, None] + _NODES
    sub = (ndtr((v - cam.origin_px[1]) / s) * _WEIGHTS).sum(axis=1)
    img -= (look.background - look.substrate) * sub[:, None]
    # vignetting (radial), Poisson and read noise
    uu, vv = np.meshgrid((np.arange(cam.width) - cam.width / 2) / cam.width,
                         (np.arange(cam.height) - cam.height / 2) / cam.width)
    img *= 1.0 - look.vignetting * 4 * (uu**2 + vv**2) / 1.6
    if look.snr is not None:
        sigma_bg = (look.background - look.tip) / look.snr
        gain = sigma_bg**2 / look.background  # Poisson: variance = level × gain
        img = rng.poisson(np.maximum(img, 0) / gain) * gain
    img = img + look.read_noise * rng.standard_normal(img.shape)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if look.jpeg is not None:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, look.jpeg])
        assert ok
        out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    return Truth(out, cam, pose, tips_a, bases_a, np.array(forces), (1, 2))


def _scene() -> Scene:
    return Scene(body=Body.square(SIDE, 100e-6), finger=FINGER)


def _estimate(tr: Truth) -> VisionEstimate:
    cal = Calibration(tr.camera, tuple(FingerCalibration(tr.camera.work_to_image_matrix)
                                       for _ in range(3)))
    return estimate_state(tr.image, cal, tr.bases, _scene())


def _angle_error(a: float, b: float) -> float:
    return abs((a - b + math.pi / 4) % (math.pi / 2) - math.pi / 4)


def test_generator_is_its_own_closed_form() -> None:
    # The disc's CDF at the centre is 1 − exp(−R²/2σ²); the rectangle at its centre is
    # erf(a/√2σ)², the half-plane at its line ½ — checks of the generator, not the code.
    c = np.zeros(2)
    assert blurred_disc(np.zeros(1), np.zeros(1), c, 3.0, 2.0)[0] == pytest.approx(
        1 - math.exp(-9 / 8))
    assert blurred_rect(np.zeros(1), np.zeros(1), c, (5.0, 5.0), 0.3, 2.0)[0] == \
        pytest.approx(math.erf(5 / (2 * math.sqrt(2))) ** 2)
    n = np.array([0.0, 1.0])
    full = blurred_disc(np.array([0.7]), np.array([0.2]), c, 3.0, 1.5)[0]
    a = blurred_half_disc(np.array([0.7]), np.array([0.2]), c, 3.0, n, 1.5)[0]
    b = blurred_half_disc(np.array([0.7]), np.array([0.2]), c, 3.0, -n, 1.5)[0]
    assert a + b == pytest.approx(full, abs=1e-6)


CONDITIONS = {
    "clean, 0.5 grey noise": Look(read_noise=0.5),
    "2 grey noise": Look(read_noise=2.0),
    "blur 3 px": Look(blur=3.0, read_noise=2.0),
    "SNR 10": Look(snr=10.0),
    "0.5× magnification": Look(magnification=2.5, read_noise=2.0, blur=0.8),
    "2× magnification": Look(magnification=10.0, read_noise=2.0),
    "20 % contrast": Look(object=160.0, tip=160.0, substrate=180.0, read_noise=1.0),
    "JPEG q70": Look(read_noise=2.0, jpeg=70),
}
HARD = {
    "50 % occlusion": Look(read_noise=2.0, occlude=0.5),
    "nearby dust": Look(read_noise=2.0, dust=True),
}


def _run(look: Look, frames: int, seed: int) -> tuple[list[float], list[float], list[float],
                                                      list[float], list[str], int]:
    rng = np.random.default_rng(seed)
    pos, ang, force, z, lost, tracked = [], [], [], [], [], 0
    for _ in range(frames):
        tr = generate(look, rng)
        est = _estimate(tr)
        assert est.pose is not None, est.object_reason
        pos.append(math.hypot(est.pose.x - tr.pose.x, est.pose.y - tr.pose.y))
        ang.append(math.degrees(_angle_error(est.pose.theta, tr.pose.theta)))
        truth_px = _to_px(tr.camera, tr.tips)
        for f in est.fingers:
            if not f.track.tracked:
                assert f.track.reason and np.all(np.isnan(f.tip)) and np.all(np.isnan(f.force))
                lost.append(f.track.reason)
                continue
            tracked += 1
            e = f.track.uv - truth_px[f.finger]
            z.append(float(np.max(np.abs(e) / f.track.sigma_px)))
            force.append(float(np.sum((f.force - tr.forces[f.finger]) ** 2)))
    return pos, ang, force, z, lost, tracked


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_every_fibre_tracked_and_honest(name: str) -> None:
    frames = 6
    pos, ang, force, z, lost, tracked = _run(CONDITIONS[name], frames, seed=11)
    assert not lost, lost
    assert tracked == 3 * frames
    assert max(z) <= 3.0  # no tip returned beyond 3σ of its own stated σ
    assert math.sqrt(np.mean(force)) < 10e-6
    assert max(pos) < 0.5e-6
    assert max(ang) < 0.1  # the pose accuracy, on every look


@pytest.mark.parametrize("name", list(HARD))
def test_hidden_or_dusty_fibres_are_tracked_or_lost_with_a_reason(name: str) -> None:
    frames = 6
    pos, ang, force, z, lost, tracked = _run(HARD[name], frames, seed=12)
    assert tracked + len(lost) == 3 * frames
    assert all(isinstance(r, str) and len(r) > 10 for r in lost)
    assert not z or max(z) <= 3.0
    assert max(pos) < 0.5e-6 and max(ang) < 0.1
    if force:
        assert math.sqrt(np.mean(force)) < 10e-6
