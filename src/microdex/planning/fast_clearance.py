"""Whether the free fibres of a free move miss the object (clearance.misses_object) in
compiled code: each base's distance out of each edge as `misses_object` computes it, the
farthest out of each base, the least over the bases, without the (edges, bases) array.

Used only in a process that has loaded numba already, as planning/fast_timing.py is.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from microdex.compiled import nan_max, nan_min
from microdex.kernel_cache import forget_if_callees_changed

IMPORTED = ("microdex.compiled", "microdex.kernel_cache")
"""The modules this one imports from: numba compiles their kernels into these"""
forget_if_callees_changed(__file__, IMPORTED)

Array = NDArray[np.float64]
Index = NDArray[np.intp]


@njit(cache=True)
def least_clearance(base: Array, free: Index, edges: Array) -> float:
    """The least, over the samples of `base` (n, 3, 2) and the fingers `free`, of how far
    the base is out of the object's edge it is farthest out of: edges (k, 3) holds each
    edge's outward normal x, y and offset (work frame)."""
    least = 0.0
    for k in range(base.shape[0]):
        for f in range(len(free)):
            bx, by = base[k, free[f], 0], base[k, free[f], 1]
            out = 0.0
            for e in range(edges.shape[0]):
                d = edges[e, 0] * bx + edges[e, 1] * by - edges[e, 2]
                out = nan_max(out, d) if e else d
            least = nan_min(least, out) if (k or f) else out
    return least
