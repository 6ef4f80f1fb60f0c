"""Checks on whole sampled trajectories: fibre overload, over-bending, travel, stage speed
and acceleration, supports, fibres touching each other or the substrate.

Vectorised over samples with NumPy (these run once per trace, not in the solver loop).
Each check reports an event at the first sample of every episode (rising edge).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.mechanics.fibre import FibreLaw, fibre_law
from microdex.mechanics.supports import PAIRS, pair_gaps
from microdex.model import FINGER_COUNT, Finger

EventDict = dict[str, Any]


def _rising(flag: NDArray[np.bool_]) -> NDArray[np.intp]:
    prev = np.concatenate([[False], flag[:-1]])
    return np.flatnonzero(flag & ~prev)


def _rising_columns(flag: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """`_rising` of each column of `flag` (N, ...: the columns in row-major order), at once:
    most columns of a trajectory have none."""
    flat = flag.reshape(len(flag), math.prod(flag.shape[1:]))
    rise = flat.copy()
    rise[1:] &= ~flat[:-1]
    if not rise.any():
        return [_NONE] * flat.shape[1]
    cols, rows = np.nonzero(rise.T)
    return np.split(rows, np.searchsorted(cols, np.arange(1, flat.shape[1])))


_NONE = np.zeros(0, dtype=np.intp)


def load_events(
    t: NDArray[np.float64], base: NDArray[np.float64], tip: NDArray[np.float64],
    finger: Finger, edge: float, law: FibreLaw | None = None,
) -> list[EventDict]:
    """`overload` when the root stress reaches R_e (eq. (13a)) and `over_bending` when the
    bending |B - F| exceeds L/2 (eq. (13b)), per finger. The stress is the fibre law's
    (`law`, linear by default): with the elastica the lever arm is H less the tip's rise."""
    out: list[EventDict] = []
    bend = np.hypot(*(base - tip).transpose(2, 0, 1))  # (N, 3)
    law = law or fibre_law(finger)
    force = law.force(bend)
    sigma = law.root_stress(bend)
    overloads = _rising_columns(sigma >= finger.yield_strength)
    overbent = _rising_columns(bend > edge / 2)
    for i in range(bend.shape[1]):
        for j in overloads[i]:
            out.append({"t": float(t[j]), "kind": "overload", "finger": i + 1,
                        "stress": float(sigma[j, i]), "yield": finger.yield_strength,
                        "force": float(force[j, i])})
        for j in overbent[i]:
            out.append({"t": float(t[j]), "kind": "over_bending", "finger": i + 1,
                        "bending": float(bend[j, i]), "limit": edge / 2})
    return out


def travel_events(t: NDArray[np.float64], base: NDArray[np.float64],
                  travel: float) -> list[EventDict]:
    """`travel_exceeded` when a base goes beyond +-travel/2 from its first sample, per axis."""
    out: list[EventDict] = []
    exc = np.abs(base - base[:1])  # (N, 3, 2)
    beyond = _rising_columns(exc > travel / 2)
    for i in range(base.shape[1]):
        for a, axis in enumerate("xy"):
            for j in beyond[2 * i + a]:
                out.append({"t": float(t[j]), "kind": "travel_exceeded", "finger": i + 1,
                            "axis": axis, "excursion": float(exc[j, i, a]),
                            "limit": travel / 2})
    return out


STAGE_TOL = 1e-3  # relative: a plan timed exactly at the limits does not trip them


def stage_limit_events(t: NDArray[np.float64], base: NDArray[np.float64], velocity: float,
                       acceleration: float, upto: int | None = None) -> list[EventDict]:
    """`stage_limit` when a commanded base moves faster than the stages' `velocity` or
    accelerates beyond their `acceleration` ([stages]), per finger and axis: the speed of
    each step between samples and the change of speed between consecutive steps. With
    `upto`, those of the first `upto` samples only (as if given `t[:upto]`, `base[:upto]`),
    from the whole arrays' events, which are kept for the last `STAGE_CACHE` trajectories
    checked (a campaign's trials share the plan's)."""
    if upto is None:
        return [e for _, e in _stage_limits(t, base, velocity, acceleration)]
    timed = _cached_stage_limits(_Trajectory(t, base), velocity, acceleration)
    return [e for need, e in timed if need <= upto]


STAGE_CACHE = 4  # trajectories whose stage-limit events are kept (a few plans at a time)


class _Trajectory:
    """A copy of commanded samples (t, base), hashable: the key of `_cached_stage_limits`
    (equal when the arrays are; the hash reads their shapes, last time and sum)."""

    __slots__ = ("base", "key", "t")

    def __init__(self, t: NDArray[np.float64], base: NDArray[np.float64]) -> None:
        self.t, self.base = t.copy(), base.copy()
        self.key = hash((t.shape, base.shape, float(t[-1]) if len(t) else 0.0,
                         float(base.sum())))

    def __hash__(self) -> int:
        return self.key

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Trajectory) and np.array_equal(self.t, other.t) \
            and np.array_equal(self.base, other.base)


@lru_cache(maxsize=STAGE_CACHE)
def _cached_stage_limits(run: _Trajectory, velocity: float, acceleration: float
                         ) -> tuple[tuple[int, EventDict], ...]:
    """`_stage_limits` of `run`, kept for the last `STAGE_CACHE` calls' arguments."""
    return tuple(_stage_limits(run.t, run.base, velocity, acceleration))


def _stage_limits(t: NDArray[np.float64], base: NDArray[np.float64], velocity: float,
                  acceleration: float) -> list[tuple[int, EventDict]]:
    """The events of `stage_limit_events`, each with the number of leading samples it
    depends on (a speed on two samples, an acceleration on three)."""
    out: list[tuple[int, EventDict]] = []
    if len(t) < 2:
        return out
    dt = np.diff(t)
    v = np.diff(base, axis=0) / dt[:, None, None]  # (N-1, 3, 2), over [t_j, t_j+1]
    a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None, None]  # at t_1..t_N-2
    fast = _rising_columns(np.abs(v) > velocity * (1 + STAGE_TOL))
    sharp = _rising_columns(np.abs(a) > acceleration * (1 + STAGE_TOL))
    for i in range(base.shape[1]):
        for ax, axis in enumerate("xy"):
            for quantity, values, limit, at, rising, span in (
                    ("velocity", v, velocity, t[:-1], fast, 2),
                    ("acceleration", a, acceleration, t[1:-1], sharp, 3)):
                for j in rising[2 * i + ax]:
                    out.append((int(j) + span, {
                        "t": float(at[j]), "kind": "stage_limit", "finger": i + 1,
                        "axis": axis, "quantity": quantity,
                        "value": float(abs(values[j, i, ax])), "limit": limit}))
    return out


READING_SIGMAS = 5.0  # a measured base is within this many sigma of the true position


def measured_stage_limit_events(t: NDArray[np.float64], base: NDArray[np.float64],
                                velocity: float, acceleration: float,
                                sigma: float) -> list[EventDict]:
    """`stage_limit` from *measured* bases (a twin's encoder readings), honest about their
    positioning error: with every reading within z sigma (z = `READING_SIGMAS`) of the true
    position, a first difference over a span h is off by at most 2 z sigma / h and a second
    divided difference over spans h1, h2 by 2 z sigma (1/h1 + 1/h2) / ((h1 + h2) / 2). Spans
    of 1, 2, 4, ... samples are tried; a limit is reported only when a rate less its
    allowance exceeds it (`value` is that lower bound: a rate the stages certainly
    reached), so noise alone never trips it and a path too fast still does."""
    out: list[EventDict] = []
    n = len(t)
    zs = READING_SIGMAS * sigma
    first: dict[tuple[int, int, str], tuple[float, float]] = {}
    w = 1
    while w < n:
        h = t[w:] - t[:-w]
        v = (base[w:] - base[:-w]) / h[:, None, None]
        lv = np.abs(v) - (2 * zs / h)[:, None, None]
        found = [("velocity", lv, velocity, t[:-w])]
        if 2 * w < n:
            h1, h2 = h[:-w], h[w:]
            a = (v[w:] - v[:-w]) / (0.5 * (h1 + h2))[:, None, None]
            la = np.abs(a) - (2 * zs * (1 / h1 + 1 / h2) / (0.5 * (h1 + h2)))[:, None, None]
            found.append(("acceleration", la, acceleration, t[w:-w]))
        for quantity, low, limit, at in found:
            over = low > limit * (1 + STAGE_TOL)
            for j, i, ax in zip(*np.nonzero(over), strict=True):
                key = (int(i), int(ax), quantity)
                if key not in first or at[j] < first[key][0]:
                    first[key] = (float(at[j]), float(low[j, i, ax]))
        w *= 2
    for (i, ax, quantity), (when, value) in sorted(first.items()):
        out.append({"t": when, "kind": "stage_limit", "finger": i + 1, "axis": "xy"[ax],
                    "quantity": quantity, "value": value,
                    "limit": velocity if quantity == "velocity" else acceleration,
                    "measured": True})
    return out


def substrate_events(t: NDArray[np.float64], base: NDArray[np.float64],
                     tip: NDArray[np.float64], radius: float, level: float,
                     tol: float = 1e-9) -> list[EventDict]:
    """`finger_on_substrate` when a fibre reaches the substrate line y = level: its lowest
    point, the base or the tip (a cantilever bends monotonically between them), less than
    its radius R_d above it (by more than `tol`). The contact itself is not modelled."""
    out: list[EventDict] = []
    low = np.minimum(base[..., 1], tip[..., 1]) - radius  # (N, 3)
    touching = _rising_columns(low < level - tol)
    for i in range(base.shape[1]):
        for j in touching[i]:
            out.append({"t": float(t[j]), "kind": "finger_on_substrate", "finger": i + 1,
                        "depth": float(level - low[j, i])})
    return out


def _point_segment(p: NDArray[np.float64], a: NDArray[np.float64],
                   b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from points p to segments [a, b], all (N, 2)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    u = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    q = a + u[:, None] * d
    return np.asarray(np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1]))


def _cross(o: NDArray[np.float64], a: NDArray[np.float64],
           b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray((a[:, 0] - o[:, 0]) * (b[:, 1] - o[:, 1])
                      - (a[:, 1] - o[:, 1]) * (b[:, 0] - o[:, 0]))


def segment_distance(a0: NDArray[np.float64], a1: NDArray[np.float64], b0: NDArray[np.float64],
                     b1: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance between segments [a0, a1] and [b0, b1], all (N, 2): 0 where they cross."""
    d = np.minimum.reduce([_point_segment(a0, b0, b1), _point_segment(a1, b0, b1),
                           _point_segment(b0, a0, a1), _point_segment(b1, a0, a1)])
    crossing = ((_cross(a0, a1, b0) * _cross(a0, a1, b1) < 0)
                & (_cross(b0, b1, a0) * _cross(b0, b1, a1) < 0))
    return np.asarray(np.where(crossing, 0.0, d))


def fibre_events(t: NDArray[np.float64], base: NDArray[np.float64], tip: NDArray[np.float64],
                 radius: float, tol: float = 1e-9) -> list[EventDict]:
    """`fibre_collision` when two fibres come closer than 2 R_d: the fibres, base to tip,
    projected on the plane (each bends in the vertical plane of its bending, so its
    projection is the segment from its base to its tip), less than twice their radius apart
    (by more than `tol`). A conservative test: it ignores that the fibres may pass at
    different heights. The contact itself is not modelled."""
    out: list[EventDict] = []
    n = base.shape[1]
    lo, hi = np.minimum(base, tip), np.maximum(base, tip)  # bounding boxes, (N, fingers, 2)
    for i in range(n):
        for j in range(i + 1, n):
            # boxes further apart than 2 R_d on an axis: the fibres are (distance >= that)
            close = (lo[:, j] - hi[:, i] <= 2 * radius) & (lo[:, i] - hi[:, j] <= 2 * radius)
            near = np.flatnonzero(close[:, 0] & close[:, 1])  # on both axes (x, y)
            if not len(near):  # no sample where they could touch (the usual case)
                continue
            gap = np.full(len(t), np.inf)
            gap[near] = segment_distance(base[near, i], tip[near, i], base[near, j],
                                         tip[near, j]) - 2 * radius
            for k in _rising(gap < -tol):
                out.append({"t": float(t[k]), "kind": "fibre_collision", "finger": i + 1,
                            "other": j + 1, "gap": float(gap[k])})
    return out


def check_supports(supports: Sequence[ArrayLike] | None) -> list[NDArray[np.float64]] | None:
    """Validate per-finger support polygons (convex, CCW, in the base frame, metres)."""
    if supports is None:
        return None
    if len(supports) != FINGER_COUNT:
        raise InputError("supports", len(supports), f"must give {FINGER_COUNT} polygons")
    out = []
    for i, s in enumerate(supports):
        a = np.asarray(s, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3 or not np.all(np.isfinite(a)):
            raise InputError(f"supports[{i}]", a.shape, "must be (m >= 3, 2) finite metres")
        x, y = a[:, 0], a[:, 1]
        if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() < 0:
            a = a[::-1]
        out.append(a)
    return out


def support_events(t: NDArray[np.float64], base: NDArray[np.float64],
                   supports: list[NDArray[np.float64]]) -> list[EventDict]:
    """`support_collision` when two finger supports (convex polygons fixed to their bases)
    overlap (`pair_gaps` below zero; touching is no collision)."""
    out: list[EventDict] = []
    gaps = pair_gaps(supports, base)
    overlaps = _rising_columns(gaps < 0)
    for p, (i, j) in enumerate(PAIRS):
        for k in overlaps[p]:
            out.append({"t": float(t[k]), "kind": "support_collision", "finger": i + 1,
                        "other": j + 1})
    return out
