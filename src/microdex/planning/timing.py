"""Time-parameterisation of segments under per-axis velocity and acceleration limits."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from microdex.model import StageLimits

Array = NDArray[np.float64]


def segment_timings(bases: Sequence[Array], limits: StageLimits) -> tuple[Array, Array]:
    """Duration and lower bound of each minimum-jerk segment (samples uniform in time).

    Duration: with samples uniform in normalised time tau, axis velocity is (dq/dtau)/T
    and acceleration (d2q/dtau2)/T^2, so T = max(max|dq/dtau|/v, sqrt(max|d2q/dtau2|/a)),
    and the speed of the first and last steps, from and to rest, is at most a dt / 2.
    A segment that moves no axis takes no time.
    Lower bound on any rest-to-rest traversal of the same path within the limits: each
    axis must cover its total variation at speed <= v, starting and ending at rest;
    stopping at reversals only adds time, so one bang-coast-bang move over the total
    variation bounds it from below. All segments are done at once, on their concatenation.
    """
    n = np.array([len(b) for b in bases])
    q = np.concatenate([b.reshape(len(b), -1) for b in bases])
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    pad = np.zeros((2, q.shape[1]))  # so that every segment's start indexes both arrays
    step = np.abs(np.concatenate([np.diff(q, axis=0), pad[:1]]))
    bend = np.abs(np.concatenate([np.diff(q, n=2, axis=0), pad]))
    joins = start[1:]  # differences that straddle two segments count for neither
    step[joins - 1] = 0.0
    bend[np.concatenate([joins - 1, joins - 2])] = 0.0
    total = np.add.reduceat(step, start, axis=0)  # each axis's total variation
    peak_step = np.maximum.reduceat(step, start, axis=0).max(axis=1)
    peak_bend = np.maximum.reduceat(bend, start, axis=0).max(axis=1)
    # each segment starts and ends at rest: its first and last steps may take at most half
    # the acceleration (the other half is the neighbour's), so that the discrete
    # acceleration across a join, the change of speed over the mean step, stays within it
    ends = np.maximum(step[start], step[start + n - 2]).max(axis=1) * (n > 1)
    dtau = 1.0 / np.maximum(n - 1, 1)
    duration = np.maximum.reduce([peak_step / dtau / limits.velocity,
                                  np.sqrt(peak_bend / dtau**2 / limits.acceleration),
                                  np.sqrt(2 * ends / dtau**2 / limits.acceleration)])
    return duration, rest_to_rest_time(total, limits).max(axis=1)


def rest_to_rest_time(distance: Array, limits: StageLimits) -> Array:
    """Least time to move an axis by each `distance` from rest to rest: bang-coast-bang."""
    v, a = limits.velocity, limits.acceleration
    d = np.asarray(distance, dtype=float)
    return np.where(d <= v**2 / a, 2 * np.sqrt(d / a), d / v + v / a)
