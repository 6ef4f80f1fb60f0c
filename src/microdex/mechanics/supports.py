"""Finger supports (the tip holders): the one polygon definition, at the bases, and the
clearance between them.

The shape is `StationLayout.support_triangle`; planner, simulator, renderer, animation and
twin take it from here as arrays, and test clearance with the same separating-axis code.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.kernels import kernel, numba_loaded
from microdex.mechanics.geometry import outward_normals
from microdex.model import FINGER_COUNT, StationLayout

Array = NDArray[np.float64]
Polygons = tuple[tuple[tuple[float, float], ...], ...]

PAIRS = ((0, 1), (0, 2), (1, 2))


def _relative_matrix() -> Array:
    """This times the bases laid out (2 F, N), x then y of each finger by sample: each pair's
    second base less its first, x of each pair then y, (6, N). Its entries are 0 and ±1, so
    each result is one subtraction rounded once, whatever the order of the product's sums."""
    m = np.zeros((6, 2 * FINGER_COUNT))
    for c in (0, 1):
        for p, (i, j) in enumerate(PAIRS):
            m[3 * c + p, 2 * j + c], m[3 * c + p, 2 * i + c] = 1.0, -1.0
    return m


_RELATIVE = _relative_matrix()


def support_templates(layout: StationLayout) -> list[Array]:
    """The support triangle of each finger relative to its base, (3, 2) each, CCW, metres
    (`StationLayout.support_triangle`)."""
    return [np.array(layout.support_triangle(i), dtype=float) for i in range(FINGER_COUNT)]


def support_triangles(layout: StationLayout, bases: ArrayLike) -> tuple[Array, ...]:
    """The support triangles (3, 2) of each finger in W, apex at its base B_i; `bases` is
    (F, 2), one row per finger (F <= 3)."""
    b = np.asarray(bases, dtype=float).reshape(-1, 2)
    return tuple(t + base for t, base in zip(support_templates(layout), b, strict=False))


@lru_cache(maxsize=16)
def _projections(polygons: Polygons) -> tuple[Array, Array, Array, Array]:
    """Separating axes of every pair (both polygons' edge normals n, for pairs 12, 13, 23)
    as their x and y components, and the offsets on n and on -n, each (axes, 3, 1): on n,
    the min of j's polygon - the max of i's; on -n, the min of i's - the max of j's. Pairs
    with fewer axes repeat their last one. Contiguous, so that the broadcasts over the
    samples run on whole rows."""
    shapes = [np.array(p, dtype=float) for p in polygons]
    count = max(len(shapes[i]) + len(shapes[j]) for i, j in PAIRS)
    axes, ij, ji = [], [], []
    for i, j in PAIRS:
        ax = np.vstack([outward_normals(shapes[i]), outward_normals(shapes[j])])
        ax = np.vstack([ax, np.repeat(ax[-1:], count - len(ax), axis=0)]).T
        pi, pj = shapes[i] @ ax, shapes[j] @ ax
        axes.append(ax)
        ij.append(pj.min(axis=0) - pi.max(axis=0))
        ji.append(pi.min(axis=0) - pj.max(axis=0))
    # the axes of a pair lead, so that the maximum over them runs on whole slabs
    both = np.array(axes).transpose(2, 0, 1)  # (axes, 3, 2)
    return (np.ascontiguousarray(both[..., 0, None]), np.ascontiguousarray(both[..., 1, None]),
            np.ascontiguousarray(np.array(ij).T[..., None]),
            np.ascontiguousarray(np.array(ji).T[..., None]))


def pair_gaps(polygons: Sequence[ArrayLike], base: Array) -> Array:
    """Separation of every pair of three convex CCW polygons, each fixed to its finger's
    base (base frame, m), at every sample of `base` (N, 3, 2): (N, 3) for pairs 12, 13, 23.

    Separating-axis test on the polygons' edge normals, all samples at once (the supports
    only translate): a positive value is a lower bound on the distance between the two
    polygons; zero means they touch, less that they overlap.
    """
    return _gaps(tuple(tuple((float(x), float(y)) for x, y in np.asarray(p, dtype=float))
                       for p in polygons), base)


def support_gaps(layout: StationLayout, base: Array) -> Array:
    """Separation of every pair of the station's supports at every sample, (N, 3) for
    pairs 12, 13, 23 (`pair_gaps` of the support triangles; zero or less: they touch)."""
    return _gaps(_polygons_of(layout), base)


@lru_cache(maxsize=16)
def _station_polygons(layout: StationLayout) -> Polygons:
    return tuple(layout.support_triangle(i) for i in range(FINGER_COUNT))


_last_station: list[tuple[StationLayout, Polygons]] = []  # `_polygons_of`'s last layout


def _polygons_of(layout: StationLayout) -> Polygons:
    """`_station_polygons` of the layout last asked for without hashing it again (a plan
    asks for its station's supports a hundred times; layouts are immutable)."""
    if not (_last_station and _last_station[0][0] is layout):
        _last_station[:] = [(layout, _station_polygons(layout))]
    return _last_station[0][1]


def least_support_gap(layout: StationLayout, base: Array) -> float:
    """The least separation of any two of the station's supports over the samples of
    `base` (N, 3, 2): the minimum of `support_gaps`, without its transpose."""
    if numba_loaded():
        return float(_compiled_gaps(_polygons_of(layout), base).min())
    return float(_axis_gaps(_polygons_of(layout), base).min())


def least_support_gaps(layout: StationLayout, bases: Sequence[Array]) -> list[float]:
    """`least_support_gap` of each of several sets of samples (each (N_k, 3, 2), N_k > 0),
    in one pass over them all: the least gap of each sample, then the least of each set."""
    base = np.concatenate(bases)
    gap = (_compiled_gaps(_polygons_of(layout), base) if numba_loaded()
           else _axis_gaps(_polygons_of(layout), base).min(axis=0))
    starts = np.cumsum([0, *(len(b) for b in bases[:-1])])
    return [float(g) for g in np.minimum.reduceat(gap, starts)]


def _compiled_gaps(polygons: Polygons, base: Array) -> Array:
    """The least gap of the three pairs at each sample, (N,), in compiled code
    (fast_supports.least_gaps, `_axis_gaps`'s bits), for a process that has loaded numba
    already (a simulation, a campaign's worker, the web server)."""
    least_gaps = kernel("microdex.mechanics.fast_supports", "least_gaps")
    return np.asarray(least_gaps(np.ascontiguousarray(base, dtype=float), _packed(polygons)))


@lru_cache(maxsize=16)
def _packed(polygons: Polygons) -> Array:
    """`_projections` as one array (axes, 3, 4): the axes' x and y, the offsets on n and on
    -n (one argument for the compiled kernel: each costs its dispatch)."""
    return np.ascontiguousarray(np.concatenate(_projections(polygons), axis=2))


def _gaps(polygons: Polygons, base: Array) -> Array:
    return np.asarray(_axis_gaps(polygons, base).T)


def _axis_gaps(polygons: Polygons, base: Array) -> Array:
    """`pair_gaps` as (3, N): pairs by sample. The projection d = n . rel of j's offset on
    each axis n is made once: the gap on n is d + the offset on n; on -n it is the offset
    on -n - d, the very number (-n) . rel + that offset rounds to (negation is exact)."""
    ax_x, ax_y, on_n, on_minus_n = _projections(polygons)
    rel = _RELATIVE @ base.reshape(len(base), -1).T  # polygon j's offset from i's, (6, N)
    d = rel[:3] * ax_x  # (axes, 3, N): the broadcasts run along whole rows
    d += rel[3:] * ax_y
    minus = on_minus_n - d
    d += on_n
    np.maximum(d, minus, out=d)
    return np.asarray(d.max(axis=0))
