"""turning_gap.clear_of_object and apart_from_fibres in compiled code, route by route: the
same quantities in the same operations (the object frame from numpy's cos and sin of the
poses, libm's hypot, numpy's NaN-carrying maxima and minima), each route left at its first
sample that fails.

Used only in a process that has loaded numba already, as planning/fast_timing.py is.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from microdex.compiled import nan_max, nan_min
from microdex.kernel_cache import forget_if_callees_changed

IMPORTED = ("microdex.compiled", "microdex.kernel_cache")
"""The modules this one imports from: numba compiles their kernels into these"""
forget_if_callees_changed(__file__, IMPORTED)

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


@njit(cache=True)
def clear_of_object(pose: Array, cos: Array, sin: Array, tips: Array, normals: Array,
                    offsets: Array, vertices: Array, radius: float, need: float) -> Mask:
    """turning_gap.clear_of_object of the routes `tips` (m, n, 2) along the poses (n, 3)
    (cos and sin of their angles): each route outside the polygon (`normals`, `offsets`,
    `vertices`, object frame) at every sample, and its distance from it, and the bound
    between samples, at least `need`; `radius` is the polygon's circumradius."""
    m, n = tips.shape[0], tips.shape[1]
    out = np.zeros(m, dtype=np.bool_)
    turned = np.empty(n - 1)
    for k in range(n - 1):
        turned[k] = (radius * abs(pose[k + 1, 2] - pose[k, 2])
                     + math.hypot(pose[k + 1, 0] - pose[k, 0], pose[k + 1, 1] - pose[k, 1]))
    x = np.empty(n)
    y = np.empty(n)
    gaps = np.empty(n)
    for r in range(m):
        outside = True
        for k in range(n):
            rx, ry = tips[r, k, 0] - pose[k, 0], tips[r, k, 1] - pose[k, 1]
            x[k] = cos[k] * rx + sin[k] * ry
            y[k] = -sin[k] * rx + cos[k] * ry
            beyond = x[k] * normals[0, 0] + y[k] * normals[0, 1] - offsets[0]
            for e in range(1, len(offsets)):
                beyond = nan_max(beyond, x[k] * normals[e, 0] + y[k] * normals[e, 1]
                                 - offsets[e])
            if not beyond > 0:
                outside = False
                break
        if not outside:
            continue
        for k in range(n):
            gaps[k] = _edge_distance(x[k], y[k], vertices)
        moved = np.empty(n - 1)
        for k in range(n - 1):
            moved[k] = turned[k] + math.hypot(tips[r, k + 1, 0] - tips[r, k, 0],
                                              tips[r, k + 1, 1] - tips[r, k, 1])
        out[r] = _bounded_above(gaps, moved, need)
    return out


@njit(cache=True)
def _edge_distance(x: float, y: float, vertices: Array) -> float:
    """turning_gap._edge_distances of one point (object frame) outside the polygon."""
    k = len(vertices)
    best = 0.0
    for e in range(k):
        ax, ay = vertices[e, 0], vertices[e, 1]
        dx, dy = vertices[(e + 1) % k, 0] - ax, vertices[(e + 1) % k, 1] - ay
        px, py = x - ax, y - ay
        t = nan_min(nan_max((px * dx + py * dy) / (dx * dx + dy * dy), 0.0), 1.0)
        d = math.hypot(px - t * dx, py - t * dy)
        best = nan_min(best, d) if e else d
    return best


@njit(cache=True)
def _bounded_above(gaps: Array, moved: Array, need: float) -> bool:
    """turning_gap._bounded_above of one route: every gap, and every bound between two
    samples ((g_i + g_i+1 - moved_i) / 2), at least `need` (a NaN: not)."""
    for k in range(len(gaps)):
        if not gaps[k] >= need:
            return False
    for k in range(len(moved)):  # noqa: SIM110 (numba: no generator in all())
        if not (gaps[k] + gaps[k + 1] - moved[k]) / 2 >= need:
            return False
    return True


@njit(cache=True)
def apart_from_fibres(base: Array, contact: Array, f: int, tips: Array, need: float) -> Mask:
    """turning_gap.apart_from_fibres of the routes `tips` (m, n, 2) of finger f along the
    stroke's bases and contacts (n, 3, 2): at least `need` from each other fibre's
    projection, base to contact (to its base where free), at and between the samples."""
    m, n = tips.shape[0], tips.shape[1]
    out = np.ones(m, dtype=np.bool_)
    gaps = np.empty(n)
    moved = np.empty(n - 1)
    step = np.empty((m, n - 1))
    for r in range(m):
        for k in range(n - 1):
            step[r, k] = math.hypot(tips[r, k + 1, 0] - tips[r, k, 0],
                                    tips[r, k + 1, 1] - tips[r, k, 1])
    a = np.empty((n, 2))
    d = np.empty((n, 2))
    dd = np.empty(n)
    ends = np.empty(n - 1)
    for j in range(base.shape[1]):
        if j == f:
            continue
        for k in range(n):
            for c in range(2):
                a[k, c] = base[k, j, c]
                d[k, c] = _end(base, contact, k, j, c) - a[k, c]
            dd[k] = d[k, 0] * d[k, 0] + d[k, 1] * d[k, 1]
        for k in range(n - 1):
            far_x = _end(base, contact, k + 1, j, 0) - _end(base, contact, k, j, 0)
            far_y = _end(base, contact, k + 1, j, 1) - _end(base, contact, k, j, 1)
            ends[k] = nan_max(math.hypot(a[k + 1, 0] - a[k, 0], a[k + 1, 1] - a[k, 1]),
                              math.hypot(far_x, far_y))
        for r in range(m):
            if not out[r]:
                continue
            for k in range(n):
                tx, ty = tips[r, k, 0], tips[r, k, 1]
                t = ((tx - a[k, 0]) * d[k, 0] + (ty - a[k, 1]) * d[k, 1]) / (
                    dd[k] if dd[k] > 0 else 1.0)
                t = nan_min(nan_max(t, 0.0), 1.0)
                gaps[k] = math.hypot(a[k, 0] + t * d[k, 0] - tx, a[k, 1] + t * d[k, 1] - ty)
            for k in range(n - 1):
                moved[k] = step[r, k] + ends[k]
            out[r] = _bounded_above(gaps, moved, need)
    return out


@njit(cache=True)
def _end(base: Array, contact: Array, k: int, j: int, c: int) -> float:
    """The far end of fibre j's projection at sample k, coordinate c: its contact, or its
    base where it is free."""
    return contact[k, j, c] if math.isfinite(contact[k, j, c]) else base[k, j, c]
