"""Sampled pieces of a plan: each a smooth move of the bases with the intended state."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from microdex.budgets import active

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Segment:
    """n samples of one smooth move, from rest to rest, belonging to one phase.

    Compared and hashed by identity, so checks can be cached per segment (clearance.py).

    `s` is the path parameter at each sample (a minimum-jerk profile of uniform time steps,
    so samples are uniform in time once the segment's duration is known).
    """

    phase: str
    s: Array  # (n,)
    pose: Array  # (n, 3) intended object pose x, y, theta
    base: Array  # (n, 3, 2) commanded bases, work frame
    contact: Array  # (n, 3, 2) intended contact points, NaN where free
    force: Array  # (n, 3, 2) intended force of each finger on the object
    fingers: tuple[int, ...]  # fingers (1-3) in contact at some sample of the segment
    detaching: tuple[int, ...] = ()  # fingers (1-3) being pulled off: their pull-off counts
    lands_moving: bool = False  # its fibres may touch at speed: the join before it may run


def minimum_jerk(tau: Array) -> Array:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: rest to rest, zero acceleration at the ends."""
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


@lru_cache(maxsize=1024)
def unit_steps(n: int) -> Array:
    """n ≥ 2 equal steps from 0 to 1 (read-only: shared by every caller)."""
    tau = np.arange(n) / (n - 1)
    tau.flags.writeable = False
    return tau


@lru_cache(maxsize=1024)
def path_samples(n: int) -> Array:
    """Path parameters of n samples equally spaced in time along a minimum-jerk move
    (read-only: shared by every caller)."""
    s = minimum_jerk(unit_steps(max(n, 2)))
    s.flags.writeable = False
    return s


def sample_count(max_move: float, max_turn: float, step: float, angle_step: float) -> int:
    """Enough samples that no base moves more than `step` and the object turns less than
    `angle_step` between two samples (the minimum-jerk peak speed is 15/8 of the mean).
    A move needing more samples than the whole plan's budget is refused."""
    n = 1.875 * max(max_move / step, abs(max_turn) / angle_step)
    budget = active()
    if not n <= budget.samples:  # one move beyond the whole plan's budget (or NaN)
        raise budget.refuse("samples", n, f"one move of {max_move * 1e6:.6g} µm and "
                                          f"{math.degrees(max_turn):.6g}°")
    return math.ceil(n) + 2


def to_world(pose: Array, points: Array) -> Array:
    """Object-frame points (n or 1, ..., 2) to the work frame for poses (n, 3), eq. (11)."""
    extra = (slice(None),) + (None,) * (points.ndim - 2)
    theta = pose[:, 2][extra]
    return turned(np.cos(theta), np.sin(theta), pose[:, 0][extra], pose[:, 1][extra], points)


def turned(c: Array, s: Array, x0: Array | float, y0: Array | float, points: Array) -> Array:
    """Points (..., 2) turned by the angles of cosine c and sine s (broadcast against the
    points' leading axes) and moved by (x0, y0), eq. (11)."""
    x, y = points[..., 0], points[..., 1]
    wx = c * x - s * y + x0
    out = np.empty(wx.shape + (2,))
    out[..., 0] = wx
    out[..., 1] = s * x + c * y + y0
    return out
