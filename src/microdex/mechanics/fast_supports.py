"""The least gap between the finger supports at each sample (supports.least_support_gap) in
compiled code: the separating-axis test of `supports._axis_gaps`, operation for operation
(each pair's offset one subtraction, as `_RELATIVE`'s product rounds it; the projections'
products and sums in its order; NaN carried through the maxima and minima as numpy's are),
so the same bits, without its (axes, 3, N) temporaries.

Used only in a process that has loaded numba already (supports.least_support_gap), as
planning/fast_timing.py is.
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

PAIRS = ((0, 1), (0, 2), (1, 2))  # supports.PAIRS


@njit(cache=True)
def least_gaps(base: Array, projections: Array) -> Array:
    """The least gap over the three pairs of supports at each sample of `base` (N, 3, 2),
    from `supports._packed` (axes, 3, 4): each pair's axes' x and y and its offsets on them
    and on their opposites."""
    n = base.shape[0]
    axes = projections.shape[0]
    out = np.empty(n)
    for k in range(n):
        least = 0.0
        for p in range(3):
            i, j = PAIRS[p]
            rx = base[k, j, 0] - base[k, i, 0]
            ry = base[k, j, 1] - base[k, i, 1]
            gap = 0.0
            for a in range(axes):
                x, y, on_n, on_minus_n = projections[a, p]
                d = rx * x + ry * y
                here = nan_max(d + on_n, on_minus_n - d)
                gap = nan_max(gap, here) if a else here
            least = nan_min(least, gap) if p else gap
        out[k] = least
    return out
