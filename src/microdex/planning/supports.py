"""Finger supports as triangles fixed to the bases, and their pairwise clearance."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from microdex.mechanics import outward_normals
from microdex.model import FINGER_COUNT, StationLayout

Array = NDArray[np.float64]


def support_template(layout: StationLayout, finger: int) -> Array:
    """Support triangle of finger index `finger` (0-2) relative to its base, (3, 2), CCW
    (`StationLayout.support_triangle`)."""
    return np.array(layout.support_triangle(finger))


PAIRS = ((0, 1), (0, 2), (1, 2))
_FIRST, _SECOND = [i for i, _ in PAIRS], [j for _, j in PAIRS]


@lru_cache(maxsize=16)
def _projections(layout: StationLayout) -> tuple[Array, Array, Array]:
    """Separating axes of every pair (6, 1, 3, 2: both templates' edge normals, for pairs
    12, 13, 23), and the extents on them: min of j's template − max of i's, and min of
    i's − max of j's, each (6, 1, 3)."""
    templates = [support_template(layout, i) for i in range(FINGER_COUNT)]
    axes, ij, ji = [], [], []
    for i, j in PAIRS:
        ax = np.vstack([outward_normals(templates[i]), outward_normals(templates[j])]).T
        pi, pj = templates[i] @ ax, templates[j] @ ax
        axes.append(ax)
        ij.append(pj.min(axis=0) - pi.max(axis=0))
        ji.append(pi.min(axis=0) - pj.max(axis=0))
    # the six axes of a pair lead, so that the maximum over them runs on whole slabs
    return (np.array(axes).transpose(2, 0, 1)[:, None], np.array(ij).T[:, None],
            np.array(ji).T[:, None])


def support_gaps(layout: StationLayout, base: Array) -> Array:
    """Separation of every pair of supports at every sample, (N, 3) for pairs 12, 13, 23.

    Separating-axis test on the triangles' edge normals: a positive value is a lower
    bound on the distance between the two supports; zero or less means they overlap.
    """
    axes, ij, ji = _projections(layout)
    rel = base[:, _SECOND] - base[:, _FIRST]  # (N, 3, 2): support j's offset from i's
    d = rel[..., 0] * axes[..., 0] + rel[..., 1] * axes[..., 1]  # (6, N, 3) on each axis
    return np.asarray(np.maximum(d + ij, ji - d).max(axis=0))
