"""The plan's time law (timing.stretch_times) in compiled code: every stretch of the plan
timed in one call, the straight ones by bang-coast-bang, the curved ones by the
path-constrained optimum's passes (curved.py), then each slowed to the limits at its samples.

It repeats the operations of the numpy reference (timing_numpy.py, curved.py) one by one
in the same order, so that it gives the same bits: sequential sums where numpy's cumsum is
sequential, the same products and quotients (no fused multiply-add: numba's default), NaN
carried through the maxima and minima as numpy's are.

Used only in a process that has loaded numba already (timing.stretch_times): a one-plan
process (`microdex plan`) would spend on numba's import and this module's cached kernels
(0.6 s of CPU) some hundred plans' worth of the time saved.
"""

from __future__ import annotations

import math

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

# copies of the numpy code's constants: numba freezes a global when it compiles, and its
# cache does not see an edit of another module (tests/test_kernel_copies.py compares them)
STRAIGHT = 1e-9  # timing.STRAIGHT
ROUNDS = 8  # curved.ROUNDS
TINY = 1e-12  # curved.TINY
SETTLED = 1e-9  # curved.SETTLED


@njit(cache=True)
def stretch_times(q: Array, bounds: Index, v: float, a: float, share: Array) -> Array:
    """`timing_numpy.stretch_times` of samples q (n, m) at rest at `bounds`, within speed
    v and acceleration a, a curved stretch i's law at share[j, i] times a on axis j."""
    n, m = q.shape
    ns = len(bounds) - 1
    step = np.empty((m, max(n - 1, 0)))
    dsig = np.zeros(max(n - 1, 0))
    for k in range(n - 1):
        top = 0.0
        for j in range(m):
            d = q[k + 1, j] - q[k, j]
            step[j, k] = d
            top = nan_max(top, abs(d)) if j else abs(d)
        dsig[k] = top
    big = np.empty(n)
    big[0] = 0.0
    if n > 1:
        big[1] = dsig[0]
    for k in range(1, n - 1):
        big[k + 1] = big[k] + dsig[k]
    dt = np.empty(max(n - 1, 0))
    curved = np.zeros(ns, dtype=np.bool_)
    for i in range(ns):
        b0, b1 = bounds[i], bounds[i + 1]
        end = n if i == ns - 1 else b1  # the last stretch keeps its last sample
        length = big[b1] - big[b0]
        curved[i] = _off_chord(q, big, b0, b1, end, length) > STRAIGHT * length
        _straight_steps(big, b0, b1, length, v, a, dt)
    starts = bounds[:-1][curved]
    if len(starts):
        curved_a = np.empty((m, len(starts)))
        for j in range(m):
            curved_a[j] = a * share[j][curved]
        ends = bounds[1:][curved]
        steps = curved_steps(q, starts, ends, v, curved_a)
        for i in range(len(starts)):
            for k in range(ends[i] - starts[i]):
                dt[starts[i] + k] = steps[i, k]
    factor = _slowdown(dt, step, bounds, v, a)
    t = np.empty(n)
    t[0] = 0.0
    stretch = 0
    for k in range(n - 1):
        while stretch < ns - 1 and k >= bounds[stretch + 1]:
            stretch += 1
        dt[k] *= factor[stretch]
        t[k + 1] = dt[k] if k == 0 else t[k] + dt[k]
    return t


@njit(cache=True)
def _off_chord(q: Array, big: Array, b0: int, b1: int, end: int, length: float) -> float:
    """The largest distance (max norm) of the samples b0..end-1 from the chord of the
    stretch b0..b1 at their path length, its rest points counted as on it."""
    m = q.shape[1]
    scale = length if length > 0 else 1.0
    chord = np.empty(m)
    for j in range(m):
        chord[j] = (q[b1, j] - q[b0, j]) / scale
    worst = 0.0
    for k in range(b0 + 1, end):
        off = 0.0
        if k != b1:
            sigma = big[k] - big[b0]
            for j in range(m):
                x = abs(q[k, j] - q[b0, j] - chord[j] * sigma)
                off = nan_max(off, x) if j else x
        worst = nan_max(worst, off)
    return worst


@njit(cache=True)
def _law(length: float, v: float, a: float) -> tuple[float, float, float, float, float]:
    """timing._law of one stretch's length: the distance to the peak speed, the peak speed
    (inf where 0), the total time, the time to the peak, and where the braking starts."""
    peak = nan_min(v, math.sqrt(a * length))
    ramp = peak * peak / (2 * a)
    speed = peak if peak > 0 else math.inf
    total = 2 * peak / a + (length - 2 * ramp) / speed
    return ramp, speed, total, peak / a, length - ramp


@njit(cache=True)
def _straight_steps(big: Array, b0: int, b1: int, length: float, v: float, a: float,
                    dt: Array) -> None:
    """The steps b0..b1-1 of a stretch timed by bang-coast-bang over its path length
    (timing._covered; the step onto its end arriving at the stretch's total time), written
    into dt."""
    ramp, speed, total, rise, brake = _law(length, v, a)
    before = 0.0
    for k in range(b0, b1):
        if k == b1 - 1:
            after = total
        else:
            d = nan_min(nan_max(big[k + 1] - big[b0], 0.0), length)
            if d <= ramp:
                after = math.sqrt(2 * d / a)
            elif d >= brake:
                after = total - math.sqrt(2 * (length - d) / a)
            else:
                after = rise + (d - ramp) / speed
        dt[k] = after - before
        before = after


@njit(cache=True)
def _slowdown(dt: Array, step: Array, bounds: Index, v: float, a: float) -> Array:
    """timing_numpy._slowdown: the factor (>= 1) of each stretch that brings the
    finite-difference speeds and accelerations of its steps within v and a, from and to
    rest at its ends."""
    m, steps = step.shape
    ns = len(bounds) - 1
    vel = np.empty((m, steps))
    fastest = np.empty(steps)
    for k in range(steps):
        scale = dt[k] if dt[k] > 0 else math.inf
        top = 0.0
        for j in range(m):
            vel[j, k] = step[j, k] / scale
            top = nan_max(top, abs(vel[j, k])) if j else abs(vel[j, k])
        fastest[k] = top
    acc = np.zeros(steps)  # at the start of each step, over a
    for k in range(1, steps):
        mean = 0.5 * (dt[k] + dt[k - 1])
        change = 0.0
        for j in range(m):
            x = abs(vel[j, k] - vel[j, k - 1])
            change = nan_max(change, x) if j else x
        acc[k] = change / (mean if mean > 0 else math.inf)
    factor = np.empty(ns)
    for i in range(ns):
        b0 = bounds[i]
        last = bounds[i + 1] - 1
        end = steps if i == ns - 1 else max(bounds[i + 1], b0 + 1)  # numpy's reduceat
        acc[b0] = 2 * fastest[b0] / (dt[b0] if dt[b0] > 0 else math.inf)
        worst_acc = acc[b0] / a
        worst_speed = fastest[b0] / v
        for k in range(b0 + 1, end):
            worst_acc = nan_max(worst_acc, acc[k] / a)
            worst_speed = nan_max(worst_speed, fastest[k] / v)
        stop = 2 * fastest[last] / (dt[last] if dt[last] > 0 else math.inf)
        worst_acc = nan_max(worst_acc, stop / a)
        factor[i] = nan_max(nan_max(1.0, worst_speed), math.sqrt(worst_acc))
    return factor


@njit(cache=True)
def curved_steps(q: Array, starts: Index, ends: Index, v: float, a: Array) -> Array:
    """curved.curved_steps: the durations of the steps of the stretches
    q[starts[i]:ends[i] + 1], each from rest to rest, every axis j within speed v and
    acceleration a[j, i] along the samples' path ((stretches, longest - 1), zero after each
    stretch's last step). The stretches are padded to the longest with their last sample,
    as the reference pads them, and the axes that never move are left out."""
    s = len(starts)
    count = ends - starts + 1
    n = count.max()
    axes = _moving_axes(q, starts, ends)
    path = np.empty((len(axes), s, n))
    for c in range(len(axes)):
        for i in range(s):
            for k in range(n):
                path[c, i, k] = q[min(starts[i] + k, ends[i]), axes[c]]
    dsig, r = _unit_steps(path)
    first, second = _derivatives(r, dsig, count)
    alpha = np.empty(first.shape)
    beta = np.empty(first.shape)
    for c in range(len(axes)):
        for i in range(s):
            for k in range(n):
                size = nan_max(abs(first[c, i, k]), TINY)
                alpha[c, i, k] = a[axes[c], i] / size
                beta[c, i, k] = (-second[c, i, k] if first[c, i, k] < 0
                                 else second[c, i, k]) / size
    x_max = _max_velocity_curve(alpha, beta, first, v)
    for i in range(s):
        x_max[i, 0] = 0.0
        for k in range(count[i] - 1, n):
            x_max[i, k] = 0.0  # at rest at the end (and after it)
    x = _profile(alpha, beta, 2 * dsig, x_max, v)
    steps = np.zeros((s, n - 1))
    for i in range(s):
        for k in range(n - 1):
            if dsig[i, k] > 0:
                total = math.sqrt(x[i, k + 1]) + math.sqrt(x[i, k])
                steps[i, k] = 2 * dsig[i, k] / (total if total > 0 else math.inf)
    return steps


@njit(cache=True)
def _moving_axes(q: Array, starts: Index, ends: Index) -> Index:
    """The axes whose samples in the stretches are not all equal (np.ptp > 0)."""
    m = q.shape[1]
    keep = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        hi = lo = q[starts[0], j]
        for i in range(len(starts)):
            for k in range(starts[i], ends[i] + 1):
                hi = nan_max(hi, q[k, j])
                lo = nan_min(lo, q[k, j])
        keep[j] = hi - lo > 0
    return np.flatnonzero(keep)


@njit(cache=True)
def _unit_steps(path: Array) -> tuple[Array, Array]:
    """Each step's length in the max norm over the axes (s, n - 1) and the steps over it
    (axes, s, n - 1; a step of zero length over 1)."""
    m, s, n = path.shape
    dsig = np.empty((s, n - 1))
    r = np.empty((m, s, n - 1))
    for i in range(s):
        for k in range(n - 1):
            top = 0.0
            for c in range(m):
                d = path[c, i, k + 1] - path[c, i, k]
                r[c, i, k] = d
                top = nan_max(top, abs(d)) if c else abs(d)
            dsig[i, k] = top
            scale = top if top > 0 else 1.0
            for c in range(m):
                r[c, i, k] = r[c, i, k] / scale
    return dsig, r


@njit(cache=True)
def _derivatives(r: Array, dsig: Array, count: Index) -> tuple[Array, Array]:
    """curved._derivatives: q' and q'' (axes, s, n) at the samples, central differences on
    the uneven grid inside, the end steps' direction and the neighbour's q'' at the ends
    (a shorter stretch's too)."""
    m, s, steps = r.shape
    n = steps + 1
    first = np.empty((m, s, n))
    second = np.empty((m, s, n))
    inner = np.empty((m, s, n - 2))
    for i in range(s):
        for k in range(n - 2):
            span = dsig[i, k] + dsig[i, k + 1]
            span = span if span > 0 else math.inf
            for c in range(m):
                first[c, i, k + 1] = (r[c, i, k] * dsig[i, k + 1]
                                      + r[c, i, k + 1] * dsig[i, k]) / span
                inner[c, i, k] = 2 * (r[c, i, k + 1] - r[c, i, k]) / span
        end = count[i] - 1
        for c in range(m):
            first[c, i, 0] = r[c, i, 0]
            first[c, i, n - 1] = r[c, i, n - 2]
            second[c, i, 0] = inner[c, i, 0]
            for k in range(1, n - 1):
                second[c, i, k] = inner[c, i, k - 1]
            second[c, i, n - 1] = inner[c, i, n - 3]
            first[c, i, end] = r[c, i, end - 1]
            second[c, i, end] = inner[c, i, max(end - 2, 0)]
    return first, second


@njit(cache=True)
def _max_velocity_curve(alpha: Array, beta: Array, first: Array, v: float) -> Array:
    """curved._max_velocity_curve (s, n): the largest x with some sigma_ddot keeping every
    pair of axes' acceleration bands overlapping, and sqrt(x) within v / max |q'|."""
    m, s, n = alpha.shape
    x_max = np.empty((s, n))
    for i in range(s):
        for k in range(n):
            overlap = math.inf
            for j in range(m):
                for c in range(j + 1, m):
                    gap = abs(beta[c, i, k] - beta[j, i, k])
                    bound = (alpha[j, i, k] + alpha[c, i, k]) / gap if gap > 0 else math.inf
                    overlap = nan_min(overlap, bound)
            top = abs(first[0, i, k])
            for c in range(1, m):
                top = nan_max(top, abs(first[c, i, k]))
            cap = v / (top if top > 0 else 1.0)
            x_max[i, k] = nan_min(overlap, cap * cap)
    return x_max


@njit(cache=True)
def _profile(alpha: Array, beta: Array, h: Array, x_max: Array, v: float) -> Array:
    """curved.curved_steps's rounds: x = sigma_dot² (s, n), the least of the fastest speeding
    up from the start and the fastest braking towards the end (`_pass` both ways, the bound
    on sigma_ddot taken at the previous round's profile), until it settles."""
    s, n = x_max.shape
    x = np.zeros((s, n))
    new = np.empty((s, n))
    ahead = np.empty(n)
    behind = np.empty(n)
    for _ in range(ROUNDS):
        change = 0.0
        for i in range(s):
            _pass(alpha, beta, h, x_max, x, i, False, ahead)
            _pass(alpha, beta, h, x_max, x, i, True, behind)
            for k in range(n):
                new[i, k] = nan_max(nan_min(ahead[k], behind[n - 1 - k]), 0.0)
                d = abs(new[i, k] - x[i, k])
                change = nan_max(change, d) if (i or k) else d
        x[:] = new
        if change <= SETTLED * v * v:
            break
    return x


@njit(cache=True)
def _pass(alpha: Array, beta: Array, h: Array, x_max: Array, x: Array, i: int,
          backward: bool, out: Array) -> None:
    """curved._pass along stretch i (backward: its samples reversed, braking): x_k+1 =
    min(x_max_k+1, x_k + h_k rate_k) from x_0 = x_max_0, rate the least bound on sigma_ddot
    over the axes at the profile x; written into `out` (in the pass's order)."""
    m, n = alpha.shape[0], alpha.shape[2]
    rise = low = 0.0
    rate = math.inf  # at the previous sample
    for k in range(n):
        at = n - 1 - k if backward else k
        if k:
            gain = (h[i, n - 1 - k] if backward else h[i, k - 1]) * rate
            rise = gain if k == 1 else rise + gain
        rate = math.inf
        for c in range(m):
            b = beta[c, i, at] if backward else -beta[c, i, at]
            bound = b * x[i, at] + alpha[c, i, at]
            rate = nan_min(rate, bound) if c else bound
        low = nan_min(low, x_max[i, at] - rise) if k else x_max[i, at] - rise
        out[k] = rise + low
