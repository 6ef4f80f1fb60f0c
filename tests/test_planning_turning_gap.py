"""planning/turning_gap.py: an idle tip clear of the turning object and of the other fibres
at every instant of a stroke, judged here against the same motion cut into many more steps
(exact Euclidean distances from the polygon and from the fibre segments); and the folded
routes' lower bound (overlap._route_bounds) against the monotone pieces of densely sampled
curves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.planning.clearance import Clearance
from microdex.planning.overlap import _route_bounds, bezier
from microdex.planning.segments import Segment
from microdex.planning.timing import rest_to_rest_time
from microdex.planning.turning_gap import apart_from_fibres, clear_of_object

SCENE = load_scene(EXAMPLES / "paper_220um.toml")
SPACE = Clearance(SCENE)
HALF = SCENE.body.circumradius / math.sqrt(2)  # the square's half side
NEED = SCENE.finger.radius + SCENE.station.clearance / 3


def stroke(angles: np.ndarray, base: np.ndarray | None = None,
           contact: np.ndarray | None = None) -> Segment:
    """A turn of the object about the origin through `angles`, the fingers' bases and
    contacts given (or all free at the origin)."""
    n = len(angles)
    pose = np.zeros((n, 3))
    pose[:, 2] = angles
    return Segment("rotate", np.linspace(0.0, 1.0, n), pose,
                   np.zeros((n, 3, 2)) if base is None else base,
                   np.full((n, 3, 2), np.nan) if contact is None else contact,
                   np.zeros((n, 3, 2)), ())


def square_distance(p: np.ndarray, theta: float) -> float:
    """Euclidean distance of p from the square turned by theta (0 inside)."""
    c, s = math.cos(theta), math.sin(theta)
    q = np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1]])  # into the square's frame
    out = np.maximum(np.abs(q) - HALF, 0.0)
    return float(np.hypot(*out))


def finely(angles: np.ndarray, tips: np.ndarray, k: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The same piecewise-linear motion at k points between each two samples."""
    lam = np.linspace(0.0, 1.0, k, endpoint=False)
    a = np.concatenate([angles[i] + lam * (angles[i + 1] - angles[i])
                        for i in range(len(angles) - 1)] + [angles[-1:]])
    t = np.concatenate([tips[i] + lam[:, None] * (tips[i + 1] - tips[i])
                        for i in range(len(tips) - 1)] + [tips[-1:]])
    return a, t


def test_clear_of_object_agrees_with_the_motion_cut_finer(kernels_path: str) -> None:
    """Over random tip paths around a turning square: whatever the check passes stays at
    least R_d + clearance/3 from the square at every one of 400 instants between each two
    samples; and some paths that are clear at every sample but not between are refused."""
    rng = np.random.default_rng(7)
    passed = refused_between = 0
    for _ in range(400):
        n = int(rng.integers(2, 6))
        angles = np.sort(rng.uniform(0.0, math.pi / 2, n))
        radius = rng.uniform(HALF, 1.6 * SCENE.body.circumradius, n)
        bearing = rng.uniform(-math.pi, math.pi) + np.cumsum(rng.normal(0, 0.3, n))
        tips = np.stack([radius * np.cos(bearing), radius * np.sin(bearing)], axis=1)
        ok = bool(clear_of_object(SPACE, stroke(angles), tips[None])[0])
        a, t = finely(angles, tips)
        least = min(square_distance(p, th) for p, th in zip(t, a, strict=True))
        at_samples = min(square_distance(p, th) for p, th in zip(tips, angles, strict=True))
        if ok:
            passed += 1
            assert least >= NEED * (1 - 1e-9), (least, NEED)
        elif at_samples >= NEED and least < NEED:
            refused_between += 1
    assert passed > 20 and refused_between > 5, (passed, refused_between)


def test_a_corner_sweeping_through_a_still_tip_is_refused(kernels_path: str) -> None:
    tip = np.array([HALF + 10e-6, 0.0])  # 10 µm off the right edge's middle
    angles = np.array([0.0, math.pi / 2])
    assert min(square_distance(tip, th) for th in angles) > NEED  # clear at both samples
    assert square_distance(tip, math.pi / 4) == 0.0  # a corner passes through it
    assert not clear_of_object(SPACE, stroke(angles), np.array([[tip, tip]]))[0]
    fine = np.linspace(0.0, math.pi / 2, 200)  # sampled finely, the bound still refuses it
    assert not clear_of_object(SPACE, stroke(fine), np.repeat(tip[None, None], 200, axis=1))[0]
    far = np.array([SCENE.body.circumradius + NEED + 2e-6, 0.0])  # just outside the disc
    assert clear_of_object(SPACE, stroke(fine), np.repeat(far[None, None], 200, axis=1))[0]


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = 0.0 if d @ d == 0 else min(max(float((p - a) @ d / (d @ d)), 0.0), 1.0)
    return float(np.hypot(*(a + t * d - p)))


def test_apart_from_fibres_agrees_with_the_motion_cut_finer(kernels_path: str) -> None:
    """Finger 1's tip moving past finger 2's fibre (base to contact, both moving): passed
    only where it stays 3 R_d + clearance/3 from that segment at every instant, finger 3's
    far away; a tip that jumps across the fibre between two samples is refused."""
    need = 3 * SCENE.finger.radius + SCENE.station.clearance / 3
    rng = np.random.default_rng(3)
    passed = refused_between = 0
    for _ in range(300):
        n = int(rng.integers(2, 5))
        base = np.zeros((n, 3, 2))
        contact = np.full((n, 3, 2), np.nan)
        base[:, 1] = [0.0, -200e-6] + rng.normal(0, 5e-6, (n, 2))
        contact[:, 1] = [0.0, 0.0] + rng.normal(0, 5e-6, (n, 2))
        base[:, 2], contact[:, 2] = [1e-3, 0.0], [1e-3, 0.0]
        tips = np.stack([rng.uniform(-90e-6, 90e-6, n), rng.uniform(-150e-6, -50e-6, n)], 1)
        ok = bool(apart_from_fibres(SPACE, stroke(np.zeros(n), base, contact), 0, tips))
        lam = np.linspace(0.0, 1.0, 300)
        least = at_samples = math.inf
        for i in range(n - 1):
            for x in lam:
                p = tips[i] + x * (tips[i + 1] - tips[i])
                a = base[i, 1] + x * (base[i + 1, 1] - base[i, 1])
                b = contact[i, 1] + x * (contact[i + 1, 1] - contact[i, 1])
                least = min(least, segment_distance(p, a, b))
        for i in range(n):
            at_samples = min(at_samples, segment_distance(tips[i], base[i, 1], contact[i, 1]))
        if ok:
            passed += 1
            assert least >= need * (1 - 1e-9)
        elif at_samples >= need and least < need:
            refused_between += 1
    assert passed > 20 and refused_between > 5, (passed, refused_between)


def test_route_bounds_are_the_monotone_pieces_of_the_curves() -> None:
    """Each axis's rest-to-rest times summed over its monotone pieces, found here from
    20001 points of each curve, equal the bound from the cubic's derivative roots."""
    rng = np.random.default_rng(0)
    ctrl = rng.normal(size=(200, 4, 2)) * 1e-4
    ctrl[:5, 1] = ctrl[:5, 0]  # handles at an end: a double root there
    ctrl[5:10, 2] = ctrl[5:10, 1]
    limits = SCENE.stages
    bounds = _route_bounds(ctrl, limits)
    x = bezier(ctrl, np.linspace(0.0, 1.0, 20001))
    for i in range(len(ctrl)):
        times = []
        for axis in range(2):
            d = np.diff(x[i, :, axis])
            cuts = np.flatnonzero(np.sign(d[1:]) * np.sign(d[:-1]) < 0) + 1
            pieces = np.abs([p.sum() for p in np.split(d, cuts)])
            times.append(float(rest_to_rest_time(pieces, limits).sum()))
        assert math.isclose(bounds[i], max(times), rel_tol=1e-4, abs_tol=1e-6), i


def moving(pose: np.ndarray) -> Segment:
    """A stroke of the object through the poses (n, 3), its centre moving as well as turning
    (as a blended stroke rises or lowers it, blend.py), the fingers free at the origin."""
    n = len(pose)
    return Segment("rotate", np.linspace(0.0, 1.0, n), pose, np.zeros((n, 3, 2)),
                   np.full((n, 3, 2), np.nan), np.zeros((n, 3, 2)), ())


def test_clear_of_object_bounds_the_centres_move_too(kernels_path: str) -> None:
    """Over random tip paths about a square that turns and whose centre moves (by up to
    40 µm a step): whatever the check passes stays at least R_d + clearance/3 from the
    square at every one of 400 instants between each two samples (the pose and the tip
    linear between them); some paths clear at every sample but not between are refused;
    and a square that slides through a still tip between two samples, not turning (Δθ = 0,
    the bound all |Δc|), is refused."""
    rng = np.random.default_rng(11)
    lam = np.linspace(0.0, 1.0, 400, endpoint=False)
    passed = refused_between = 0
    for _ in range(400):
        n = int(rng.integers(2, 6))
        pose = np.zeros((n, 3))
        pose[:, 2] = np.sort(rng.uniform(0.0, math.pi / 4, n))
        pose[:, :2] = np.cumsum(rng.normal(0.0, 20e-6, (n, 2)), axis=0)
        radius = rng.uniform(HALF, 1.6 * SCENE.body.circumradius, n)
        bearing = rng.uniform(-math.pi, math.pi) + np.cumsum(rng.normal(0, 0.3, n))
        tips = np.stack([radius * np.cos(bearing), radius * np.sin(bearing)], axis=1)
        ok = bool(clear_of_object(SPACE, moving(pose), tips[None])[0])
        least = min(square_distance(tips[i] + x * (tips[i + 1] - tips[i])
                                    - pose[i, :2] - x * (pose[i + 1, :2] - pose[i, :2]),
                                    pose[i, 2] + x * (pose[i + 1, 2] - pose[i, 2]))
                    for i in range(n - 1) for x in lam)
        at_samples = min(square_distance(p - q[:2], q[2]) for p, q in zip(tips, pose,
                                                                         strict=True))
        if ok:
            passed += 1
            assert least >= NEED * (1 - 1e-9), (least, NEED)
        elif at_samples >= NEED and least < NEED:
            refused_between += 1
    assert passed > 20 and refused_between > 5, (passed, refused_between)
    tip = np.array([0.0, -HALF - NEED - 1e-6])  # just clear below the square at rest
    slide = np.zeros((2, 3))
    slide[1, :2] = [0.0, -2 * HALF - 2 * NEED - 2e-6]  # to just clear above it: through it
    assert min(square_distance(tip - q[:2], 0.0) for q in slide) > NEED
    assert not clear_of_object(SPACE, moving(slide), np.array([[tip, tip]]))[0]


def test_a_stroke_of_one_sample_is_refused_on_both_paths(kernels_path: str) -> None:
    """No step to bound between samples: both checks refuse it alike (the compiled ones
    answered where numpy raised, or, with every route inside at the sample, returned)."""
    one = stroke(np.array([0.0]), np.zeros((1, 3, 2)), np.full((1, 3, 2), np.nan))
    tips = np.full((2, 1, 2), 3 * HALF)
    with pytest.raises(ValueError, match="1 sample"):
        clear_of_object(SPACE, one, tips)
    with pytest.raises(ValueError, match="1 sample"):
        apart_from_fibres(SPACE, one, 0, tips)
