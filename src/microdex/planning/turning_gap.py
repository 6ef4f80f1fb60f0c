"""Whether an idle tip moving during a stroke stays clear of the turning object and of the
other fibres at every instant, not only at the samples (`[task] overlap_free_moves`,
overlap.py).

Between samples i and i+1 the plan moves linearly in its parameters: the object turns by
Δθ about its centre and the centre moves by Δc, so no point of its polygon moves by more
than B = R_c |Δθ| + |Δc|, a fraction λ of the way by at most λB (R_c the circumradius,
eq. (11)); the tip moves by λ of its step. A distance d_i at sample i and d_{i+1} at the next
is then at least max(d_i - λB', d_{i+1} - (1 - λ)B') ≥ (d_i + d_{i+1} - B')/2 in between,
with B' the sum of the two moves. Each check requires that bound above its gap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microdex.kernels import kernel, numba_loaded
from microdex.model import FINGER_COUNT
from microdex.planning.clearance import Clearance
from microdex.planning.segments import Segment

Array = NDArray[np.float64]


COARSE = 8
"""Every COARSE-th sample is tested first (`clear_of_object`): most routes that enter the
object do so at one of them, and only the others are tested at every sample."""


def _moving(stroke: Segment) -> None:
    """ValueError for a stroke of fewer than two samples (no motion to judge between them),
    on both paths alike: the numpy code has no step to bound, the compiled one would answer."""
    if len(stroke.s) < 2:
        raise ValueError(f"a stroke of {len(stroke.s)} sample(s): nothing moves to be checked")


def clear_of_object(space: Clearance, stroke: Segment, tips: Array) -> Array:
    """Whether the routes of tip centres `tips` (m, n, 2), one point at each sample of the
    stroke, stay at least R_d + clearance/3 (the planner's gap between fibres, less R_d)
    from the object's polygon at its pose at each instant, between the samples too.
    Compiled (fast_turning_gap.py, the same answers) where numba is loaded."""
    pose, g = stroke.pose, space.g
    _moving(stroke)
    if numba_loaded():
        return np.asarray(kernel("microdex.planning.fast_turning_gap", "clear_of_object")(
            pose, np.cos(pose[:, 2]), np.sin(pose[:, 2]), np.ascontiguousarray(tips),
            np.ascontiguousarray(g.normals), g.offsets, g.vertices,
            float(np.hypot(*g.vertices.T).max()), g.radius + space.layout.clearance / 3))
    out = np.zeros(len(tips), dtype=bool)
    rows = np.flatnonzero(_outside(space, pose[::COARSE], tips[:, ::COARSE]))
    if not len(rows):
        return out
    x, y = _object_frame(pose, tips[rows])
    ok = _beyond(space, x, y).min(axis=-1) > 0  # inside the polygon at a sample: not clear
    rows = rows[ok]
    radius = float(np.hypot(*g.vertices.T).max())
    turned = radius * np.abs(np.diff(pose[:, 2])) + np.hypot(*np.diff(pose[:, :2], axis=0).T)
    out[rows] = _bounded_above(_edge_distances(space, x[ok], y[ok]),
                               turned + _steps(tips[rows]), g.radius + space.layout.clearance / 3)
    return out


def _object_frame(pose: Array, tips: Array) -> tuple[Array, Array]:
    """The points `tips` (m, n, 2), one at each pose (n, 3), in the object's frame, where its
    edges are fixed: their coordinates x and y, (m, n) each."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    rel = tips - pose[:, :2]
    return c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]


def _beyond(space: Clearance, x: Array, y: Array) -> Array:
    """How far points (object frame, (...)) lie beyond the edge they are farthest beyond:
    positive outside the convex polygon."""
    g = space.g
    return np.asarray((x[..., None] * g.normals[:, 0] + y[..., None] * g.normals[:, 1]
                       - g.offsets).max(axis=-1))


def _outside(space: Clearance, pose: Array, tips: Array) -> Array:
    """Whether each route of `tips` (m, n, 2) is outside the polygon at each of the poses."""
    return np.asarray(_beyond(space, *_object_frame(pose, tips)).min(axis=-1) > 0)


def _edge_distances(space: Clearance, x: Array, y: Array) -> Array:
    """Euclidean distances of points outside the object's convex polygon, given in its
    frame (coordinates x and y, (...)), from it: from the nearest of its edges."""
    a = space.g.vertices
    d = np.roll(a, -1, axis=0) - a
    px, py = x[..., None] - a[:, 0], y[..., None] - a[:, 1]  # from each corner
    t = np.clip((px * d[:, 0] + py * d[:, 1]) / (d * d).sum(axis=1), 0.0, 1.0)
    return np.asarray(np.hypot(px - t * d[:, 0], py - t * d[:, 1]).min(axis=-1))


def apart_from_fibres(space: Clearance, stroke: Segment, f: int, tips: Array) -> Array:
    """Whether the tip centres `tips` (..., n, 2) of finger f stay at least 3 R_d +
    clearance/3 from each other fibre's projection, base to contact (its tip lies within R_d
    of it), at each instant of the stroke: the planner's fibre gap 2 R_d + clearance/3
    (overlap._apart). One answer per route. Compiled (fast_turning_gap.py, the same
    answers) where numba is loaded."""
    need = 3 * space.g.radius + space.layout.clearance / 3
    _moving(stroke)
    if numba_loaded():
        n = tips.shape[-2]
        return np.asarray(kernel("microdex.planning.fast_turning_gap", "apart_from_fibres")(
            stroke.base, stroke.contact, f, np.ascontiguousarray(tips).reshape(-1, n, 2), need)
        ).reshape(tips.shape[:-2])
    step = _steps(tips)
    ok = np.ones(tips.shape[:-2], dtype=bool)
    for j in range(FINGER_COUNT):
        if j == f:
            continue
        a = stroke.base[:, j]
        b = np.where(np.isfinite(stroke.contact[:, j]), stroke.contact[:, j], a)
        d = b - a
        dd = (d * d).sum(axis=1)
        t = np.clip(((tips - a) * d).sum(axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        gaps = np.hypot(*np.moveaxis(a + t[..., None] * d - tips, -1, 0))
        ends = np.maximum(np.hypot(*np.diff(a, axis=0).T), np.hypot(*np.diff(b, axis=0).T))
        ok &= _bounded_above(gaps, step + ends, need)
    return ok


def _steps(points: Array) -> Array:
    """Lengths of the steps between successive samples (..., n - 1) of points (..., n, 2)."""
    d = np.diff(points, axis=-2)
    return np.asarray(np.hypot(d[..., 0], d[..., 1]))


def _bounded_above(gaps: Array, moved: Array, need: float) -> Array:
    """Whether the gaps (..., n) at the samples, and their bound between each two (the
    module's docstring), are at least `need`."""
    between = (gaps[..., :-1] + gaps[..., 1:] - moved) / 2
    return np.asarray((gaps.min(axis=-1) >= need) & (between.min(axis=-1) >= need))
