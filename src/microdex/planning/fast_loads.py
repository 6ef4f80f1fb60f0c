"""The contact loads of a plan's samples (assemble.contact_loads) in compiled code: each
finger's force magnitude, its normal and tangential parts on its edge and its friction-cone
ratio, as the numpy code computes them (libm's hypot in both; the same products and sums in
the same order), without its temporaries.

Used only in a process that has loaded numba already, as planning/fast_timing.py is.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from microdex.compiled import nan_max
from microdex.kernel_cache import forget_if_callees_changed

IMPORTED = ("microdex.compiled", "microdex.kernel_cache")
"""The modules this one imports from: numba compiles their kernels into these"""
forget_if_callees_changed(__file__, IMPORTED)

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


@njit(cache=True)
def contact_loads(contact: Array, force: Array, pose: Array, cos: Array, sin: Array,
                  detaching: Mask, pull_off: float
                  ) -> tuple[Array, Array, Array, Mask, Array]:
    """`assemble.contact_loads` of the samples' contacts and forces (n, 3, 2), poses (n, 3)
    and the cos and sin of their angles: |F|, N, T, touching and the cone |T| / (N + A)
    (A, the finger pull-off, only while detaching), each (n, 3)."""
    n, fingers = contact.shape[0], contact.shape[1]
    fmag = np.empty((n, fingers))
    normal = np.empty((n, fingers))
    tangential = np.empty((n, fingers))
    touching = np.empty((n, fingers), dtype=np.bool_)
    cone = np.empty((n, fingers))
    for k in range(n):
        c, s = cos[k], sin[k]
        for f in range(fingers):
            px, py = contact[k, f, 0], contact[k, f, 1]
            fxw, fyw = force[k, f, 0], force[k, f, 1]
            fmag[k, f] = math.hypot(fxw, fyw)
            x_obj = c * (px - pose[k, 0]) + s * (py - pose[k, 1])
            side = 1.0 if x_obj > 0 else (-1.0 if x_obj < 0 else 0.0)  # NaN (free): 0
            fx = c * fxw + s * fyw
            fy = -s * fxw + c * fyw
            normal[k, f] = -side * fx
            tangential[k, f] = fy
            touching[k, f] = math.isfinite(px)
            load = normal[k, f] + (pull_off if detaching[k, f] else 0.0)
            cone[k, f] = (abs(fy) / nan_max(load, 1e-30) if touching[k, f] and load > 0
                          else 0.0)
    return fmag, normal, tangential, touching, cone
