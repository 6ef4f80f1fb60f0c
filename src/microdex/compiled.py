"""Scalar helpers for the compiled kernels (planning/fast_timing.py,
mechanics/fast_supports.py): numpy's maximum and minimum of two floats, NaN if either is
and the second one on a tie, so that a kernel's reductions give numpy's bits. Imports numba:
only the kernels' modules import this one."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def nan_max(a: float, b: float) -> float:
    """np.maximum(a, b)."""
    return a if (a > b or a != a) else b


@njit(cache=True)
def nan_min(a: float, b: float) -> float:
    """np.minimum(a, b)."""
    return a if (a < b or a != a) else b
