"""Time-optimal speed along the curved stretches of a plan (the rotations), every axis within
its velocity and acceleration: the path-constrained law (TOPP) in closed-form passes.

Along a stretch parameterised by sigma, each axis moves as q_j' sigma_dot and accelerates as
q_j' sigma_ddot + q_j'' sigma_dot². With x = sigma_dot² the limits are, at every sample,
x <= v² / max |q_j'|² and, for every axis, a band of sigma_ddot bounded by straight lines in
x, empty above the maximum velocity curve x_max. The fastest law from rest to rest is the
lower envelope of the fastest speeding up from the start and the fastest braking towards the
end, each clipped at x_max (the forward and backward passes of numerical TOPP). A pass with a
given sigma_ddot d(sigma) is a closed form, x = D + the running minimum of (x_max - D), D the
integral of 2 d: vectorised over every sample of every curved stretch at once. The bound on
sigma_ddot depends on x itself, so the passes are repeated with it taken at the previous
profile (Picard's rounds, whose error falls like the terms of an exponential's series: 8
rounds settle paper_220's rotations to 1e-5).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Index = NDArray[np.intp]

ROUNDS = 8
"""Most rounds of the passes; they stop once the profile no longer changes. Any profile is
then brought within the limits at the samples by timing.stretch_times."""

TINY = 1e-12
"""|q'| (over the max norm's 1) of an axis counted as at rest."""

SETTLED = 1e-9
"""Largest change of x between two rounds, over v², of a settled profile."""


def curved_steps(q: Array, starts: Index, ends: Index, v: float, a: Array) -> Array:
    """Durations of the steps of the stretches q[starts[i]:ends[i] + 1] (each from rest to
    rest, at least three samples), every axis j within speed v and acceleration a[j, i]
    along the samples' path: a (len(starts), longest - 1) array, zero after each stretch's
    last step.
    sigma is the path length in the max norm; q' and q'' are the central differences of the
    samples in sigma; each step takes 2 dsigma / (sqrt(x_k) + sqrt(x_k+1))."""
    count = ends - starts + 1
    k = np.arange(int(count.max()))
    at = np.minimum(starts[:, None] + k[None, :], ends[:, None])  # (s, n): the end repeated
    samples = q[at]  # (s, n, m)
    axes = np.flatnonzero(np.ptp(samples.reshape(-1, q.shape[1]), axis=0) > 0)  # the others
    # add no limit; (axes, s, n): fast to reduce over axes
    path = samples[..., axes].transpose(2, 0, 1)
    step = path[..., 1:] - path[..., :-1]
    dsig = np.abs(step).max(axis=0)
    first, second = _derivatives(step / np.where(dsig > 0, dsig, 1.0), dsig, count)
    # |q'| u + sign(q') q'' x within ±a: u within ±alpha - beta x; an axis at rest (q' = 0)
    # as one creeping at TINY, whose limit is then |q''| x <= a to rounding
    size = np.maximum(np.abs(first), TINY)
    alpha = a[axes][..., None] / size
    beta = np.where(first < 0, -second, second) / size
    top = np.abs(first).max(axis=0)  # 0 after a stretch's end
    x_max = _max_velocity_curve(alpha, beta, v / np.where(top > 0, top, 1.0))
    x_max[k[None, :] >= count[:, None] - 1] = 0.0  # at rest at the end (and after it)
    x_max[:, 0] = 0.0
    # the forward pass on the rows, the backward pass on the rows reversed, in one array:
    # its second half is the first one mirrored (stretches and samples reversed), so that
    # the profile of both passes is their minimum with the array mirrored
    rows = len(count)
    alpha = np.concatenate([alpha, alpha[..., ::-1, ::-1]], axis=1)
    beta = np.concatenate([-beta, beta[..., ::-1, ::-1]], axis=1)
    h = np.concatenate([2 * dsig, (2 * dsig)[::-1, ::-1]])
    cap = np.concatenate([x_max, x_max[::-1, ::-1]])
    x = np.zeros(cap.shape)  # the profile, and mirrored
    bound = np.empty(alpha.shape)  # each round's alpha + beta x, and `_pass`'s sums:
    rise = np.zeros(cap.shape)  # written in place (its first column stays zero)
    for _ in range(ROUNDS):
        np.multiply(beta, x, out=bound)
        bound += alpha
        rate = bound.min(axis=0)
        both = _pass(h * rate[:, :-1], cap, rise)  # fastest speeding up ahead, braking behind
        new = np.maximum(np.minimum(both, both[::-1, ::-1]), 0.0)
        done = np.abs(new - x).max() <= SETTLED * v * v
        x = new
        if done:
            break
    x = x[:rows]
    root = np.sqrt(x)
    total = root[:, 1:] + root[:, :-1]
    return np.where(dsig > 0, 2 * dsig / np.where(total > 0, total, np.inf), 0.0)


def _pass(gain: Array, x_max: Array, rise: Array) -> Array:
    """x_k+1 = min(x_max_k+1, x_k + gain_k) from x_0 = x_max_0 along each row, in closed form:
    x_k = rise_k + min over j <= k of (x_max_j - rise_j), rise the sum of the gains (written
    into `rise`, of x_max's shape, whose first column is zero)."""
    np.cumsum(gain, axis=1, out=rise[:, 1:])
    return rise + np.minimum.accumulate(x_max - rise, axis=1)


def _derivatives(r: Array, dsig: Array, count: Index) -> tuple[Array, Array]:
    """q' and q'' (axes, s, n) at the samples from the unit steps r (max norm) and their
    lengths dsig: central differences on the uneven grid inside, the end steps' direction
    and the neighbour's q'' at the ends."""
    h0, h1 = dsig[:, :-1], dsig[:, 1:]
    span = np.where(h0 + h1 > 0, h0 + h1, np.inf)
    first = np.concatenate([r[..., :1], (r[..., :-1] * h1 + r[..., 1:] * h0) / span,
                            r[..., -1:]], axis=-1)
    inner = 2 * (r[..., 1:] - r[..., :-1]) / span
    second = np.concatenate([inner[..., :1], inner, inner[..., -1:]], axis=-1)
    rows = np.arange(len(count))
    first[:, rows, count - 1] = r[:, rows, count - 2]  # a shorter stretch's end
    second[:, rows, count - 1] = inner[:, rows, np.maximum(count - 3, 0)]
    return first, second


@lru_cache(maxsize=8)
def _pairs(n: int) -> tuple[Index, Index]:
    """The pairs j < k of n axes, in combinations' order (read-only: shared)."""
    j, k = np.triu_indices(n, 1)
    j.flags.writeable = k.flags.writeable = False
    return j, k


def _max_velocity_curve(alpha: Array, beta: Array, top: Array) -> Array:
    """Largest x at each sample with some sigma_ddot keeping every axis within its
    acceleration, and sqrt(x) within `top`: the intervals -alpha - beta x <= u <= alpha -
    beta x of axes j and k overlap while x |beta_k - beta_j| <= alpha_j + alpha_k (each
    pair once)."""
    j, k = _pairs(len(alpha))
    gap = np.abs(beta[k] - beta[j])
    overlap = np.where(gap > 0, (alpha[j] + alpha[k]) / np.where(gap > 0, gap, 1.0),
                       np.inf).min(axis=0, initial=np.inf)
    return np.minimum(overlap, top * top)
