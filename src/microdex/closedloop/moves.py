"""The supervisor's own motions: straight, rest-to-rest moves of the bases between two
configurations, within the stages' limits."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from microdex.model import StageLimits
from microdex.planning.timing import bang_coast_bang

Array = NDArray[np.float64]

SPEED_SHARE = 0.9  # of the stages' velocity and acceleration (the planner's time law uses 90 %)
STEP = 0.5e-6  # m: largest base step between two samples of a correction move


def straight_move(b0: Array, b1: Array, t0: float, limits: StageLimits,
                  step: float = STEP) -> tuple[Array, Array]:
    """Samples (t (n,), base (n, 3, 2)) of the fastest straight move from rest at `b0` to
    rest at `b1` starting at t0 (excluded), each axis within SPEED_SHARE of `limits`:
    bang-coast-bang on the axis that moves most (the others move proportionally)."""
    d = np.asarray(b1, dtype=float) - np.asarray(b0, dtype=float)
    length = float(np.abs(d).max())
    if length == 0.0:
        return np.array([t0 + 1e-3]), np.asarray(b1, dtype=float)[None]
    n = max(2, math.ceil(length / step))
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    v, a = SPEED_SHARE * limits.velocity, SPEED_SHARE * limits.acceleration
    t = t0 + bang_coast_bang(s * length, np.full(n, length), v, a)
    return t, np.asarray(b0, dtype=float)[None] + s[:, None, None] * d[None]
