"""The plan's time law (timing.stretch_times) in numpy, where numba is not loaded: every
stretch at once, vectorised; the reference of the compiled law (fast_timing.py), which gives
its bits (tests/test_planning_fast_timing.py)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microdex.model import StageLimits
from microdex.planning.curved import curved_steps
from microdex.planning.timing import STRAIGHT, _covered, _law

Array = NDArray[np.float64]
Index = NDArray[np.intp]


def stretch_times(q: Array, bounds: Index, limits: StageLimits,
                  turning: float | Array = 1.0) -> Array:
    """timing.stretch_times in numpy: every stretch at once, the curved ones by
    `curved.curved_steps`, then each slowed to the limits at its samples (`_slowdown`)."""
    v, a = limits.velocity, limits.acceleration
    n = len(q)
    qt = np.ascontiguousarray(q.T)  # axis by sample: the maxima over the axes run along rows
    step = qt[:, 1:] - qt[:, :-1]
    dsig = np.abs(step).max(axis=0) if n > 1 else np.zeros(0)
    big = np.concatenate([[0.0], np.cumsum(dsig)])
    # the samples of each stretch: from its first rest point to before the next (the last
    # stretch to the end); `which` is the stretch of each sample
    count = np.diff(bounds)
    count[-1] += 1
    which = np.repeat(np.arange(len(count)), count)
    sigma = big - np.repeat(big[bounds[:-1]], count)
    lengths = big[bounds[1:]] - big[bounds[:-1]]  # of each stretch
    # straight: every sample on the chord at its sigma (to rounding)
    chord = (qt[:, bounds[1:]] - qt[:, bounds[:-1]]) / np.where(lengths > 0, lengths, 1.0)
    off = np.abs(qt - np.repeat(qt[:, bounds[:-1]], count, axis=1)
                 - np.repeat(chord, count, axis=1) * sigma).max(axis=0)
    off[bounds] = 0.0
    curved = np.maximum.reduceat(off, bounds[:-1]) > STRAIGHT * lengths
    # the time of each sample from its stretch's start, and each stretch's duration: a step
    # ending on a rest point ends its stretch there
    law = _law(lengths, v, a)
    at = _covered(sigma, tuple(np.repeat(x, count) for x in law), a)
    arrive = at[1:].copy()
    arrive[bounds[1:] - 1] = law[3]  # each stretch's duration: its whole length covered
    dt = arrive - at[:-1]
    starts, ends = bounds[:-1][curved], bounds[1:][curved]
    if len(starts):
        share = np.asarray(turning, dtype=float)
        share = np.broadcast_to(share.T if share.ndim == 2 else share,
                                (q.shape[1], len(lengths)))[:, curved]
        steps = curved_steps(q, starts, ends, v, a * share)
        k = np.arange(steps.shape[1])
        inside = k[None, :] < (ends - starts)[:, None]
        dt[(starts[:, None] + k[None, :])[inside]] = steps[inside]
    dt *= _slowdown(dt, step, bounds, limits)[which[:-1]]
    return np.concatenate([[0.0], np.cumsum(dt)])


def _slowdown(dt: Array, step: Array, bounds: Index, limits: StageLimits) -> Array:
    """Factor (>= 1) for each stretch that brings the finite-difference speeds and
    accelerations of its steps (`step`, axis by step, taking `dt`) within the limits, from
    and to rest at its ends (the first and last steps count as a change of speed from or
    to zero over half the step, the other half being the neighbour's, so that stretches
    join within the acceleration)."""
    moving = dt > 0
    vel = step / np.where(moving, dt, np.inf)
    fastest = np.abs(vel).max(axis=0)  # of each step, over the axes
    speed = fastest / limits.velocity
    acc = np.zeros(len(dt))  # acceleration at the start of each step, over a
    mean = 0.5 * (dt[1:] + dt[:-1])
    acc[1:] = np.abs(vel[:, 1:] - vel[:, :-1]).max(axis=0) / np.where(mean > 0, mean, np.inf)
    starts, ends = bounds[:-1], bounds[1:] - 1
    acc[starts] = 2 * fastest[starts] / np.where(moving[starts], dt[starts], np.inf)
    last = 2 * fastest[ends] / np.where(moving[ends], dt[ends], np.inf)
    acc /= limits.acceleration
    worst_acc = np.maximum(np.maximum.reduceat(acc, starts), last / limits.acceleration)
    return np.maximum.reduce([np.ones(len(starts)), np.maximum.reduceat(speed, starts),
                              np.sqrt(worst_acc)])
