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

Array = NDArray[np.float64]

PAIRS = ((0, 1), (0, 2), (1, 2))  # supports.PAIRS


@njit(cache=True)
def least_gaps(base: Array, ax_x: Array, ax_y: Array, on_n: Array, on_minus_n: Array
               ) -> Array:
    """The least gap over the three pairs of supports at each sample of `base` (N, 3, 2),
    from `supports._projections` (each (axes, 3, 1))."""
    n = base.shape[0]
    axes = ax_x.shape[0]
    out = np.empty(n)
    for k in range(n):
        least = 0.0
        for p in range(3):
            i, j = PAIRS[p]
            rx = base[k, j, 0] - base[k, i, 0]
            ry = base[k, j, 1] - base[k, i, 1]
            gap = 0.0
            for a in range(axes):
                d = rx * ax_x[a, p, 0] + ry * ax_y[a, p, 0]
                here = nan_max(d + on_n[a, p, 0], on_minus_n[a, p, 0] - d)
                gap = nan_max(gap, here) if a else here
            least = nan_min(least, gap) if p else gap
        out[k] = least
    return out
