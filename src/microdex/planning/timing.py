"""Time law of a plan's path under per-axis velocity and acceleration limits.

The path is the planner's samples; only the times change. The plan stops at its rest
points and runs each stretch between two of them time-optimally: bang-coast-bang along a
straight stretch, the path-constrained optimum along a curved one (planning/curved.py); see
docs/planner.md (Timing) for the rest points, the bound and why closed forms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from microdex.kernels import kernel, numba_loaded
from microdex.model import FINGER_COUNT, StageLimits
from microdex.planning.segments import Segment

Array = NDArray[np.float64]
Index = NDArray[np.intp]

PARALLEL = 1e-6
"""Largest 1 - cos of the angle between the directions of motion either side of a join that
the plan runs through without stopping."""


STRAIGHT = 1e-9
"""Largest distance of a sample from its stretch's chord, over the stretch's length, of a
straight stretch."""

TRACKING_SHARE = 0.9
"""Share of `[stages] acceleration` the time law uses: the host's feed-forward loop
(station.streaming) needs the rest to catch up with the plan. At the full acceleration the
digital twin of paper_220 lagged by up to 10 µm and the object's corner touched the substrate
during the place; at 0.9 it tracked within 2.4 µm and 8 of 10 default stations ended at the
target (tests/test_station_twin.py). Measured with the feed-forward before its two fixes
(targets never short of the plan, the speed ramp allowed for), which track paper_220 within
0.96 µm on error-free stages."""

TURNING_SHARE = 0.9
"""Share of `[stages] acceleration` the time-optimal law of a curved stretch (a rotation)
uses along the path for the axes of the fingers that touch during it (the samples are then
checked at TRACKING_SHARE): their lag behind the plan turns the object; the others' does
not, and they keep TRACKING_SHARE (a routed free move, an idle finger moving during a
stroke). It was 0.6 while the host's feed-forward fell short of the plan: the digital twin
of paper_220 then ended its second rotation 0.39° behind at 0.9, and 16 of 300 default
stations slipped in the place or the release (7 at 0.6). With the feed-forward's two fixes
(see TRACKING_SHARE) the twin ends at the target on 294, 293 and 296 of those 300 stations
at 0.6, 0.75 and 0.9, and with the four [task] options of the fast plans on 293 and 296 at
0.6 and 0.9 (benchmarks/bench_turning_share.py, docs/planner.md, Timing): it no longer asks
for less than the tracking share. A station whose stages lag more would need it lower
(a constant: bench_turning_share.py sets it in each of its processes)."""


def plan_times(segments: Sequence[Segment], limits: StageLimits) -> tuple[Array, float]:
    """Times of the plan's samples (each segment's first sample dropped after the first
    segment, as the plan keeps them) and the lower bound on the duration of any time law of
    the same path within the limits: the sum of `stretch_bound` over the stretches between
    rest points (`rest_points`). All stretches are timed at once (`stretch_times`), within
    TRACKING_SHARE of the acceleration (on the curved ones, the axes of a finger that
    touches at TURNING_SHARE); the bound is at the full limits."""
    kept = np.array([len(seg.s) - (1 if i else 0) for i, seg in enumerate(segments)])
    q = np.concatenate([seg.base.reshape(len(seg.s), -1)[1 if i else 0:]
                        for i, seg in enumerate(segments)])
    rest = rest_points(segments)
    bounds = np.concatenate([[0], (np.cumsum(kept) - 1)[rest]])
    touching = np.zeros((int(rest.sum()), FINGER_COUNT), dtype=bool)  # stretch by finger
    np.logical_or.at(touching, np.cumsum(rest) - rest,
                     [[f + 1 in seg.fingers for f in range(FINGER_COUNT)] for seg in segments])
    timed = replace(limits, acceleration=limits.acceleration * TRACKING_SHARE)
    turning = np.where(touching, TURNING_SHARE, TRACKING_SHARE).repeat(2, axis=1) / TRACKING_SHARE
    return stretch_times(q, bounds, timed, turning), stretch_bound(q, bounds, limits)


def durations(segments: Sequence[Segment], limits: StageLimits) -> Array:
    """Each segment's duration timed alone, from rest to rest as one stretch (as
    `plan_times` times a segment with no rest point inside it), all of them at once: the
    step from one segment's last sample to the next one's first is a stretch of its own,
    not counted. Infinite where a step takes no time. Each segment has two samples or more."""
    n = np.array([len(seg.s) for seg in segments])
    ends = np.cumsum(n) - 1
    bounds = np.sort(np.concatenate([ends - n + 1, ends]))
    q = np.concatenate([seg.base.reshape(len(seg.s), -1) for seg in segments])
    touching = np.array([[f + 1 in seg.fingers for f in range(FINGER_COUNT)]
                         for seg in segments])
    share = np.where(touching, TURNING_SHARE, TRACKING_SHARE).repeat(2, axis=1)
    turning = np.ones((len(bounds) - 1, q.shape[1]))
    turning[::2] = share / TRACKING_SHARE
    timed = replace(limits, acceleration=limits.acceleration * TRACKING_SHARE)
    t = stretch_times(q, bounds, timed, turning)
    starts = ends - n + 1
    moving = np.diff(t) > 0
    ok = np.array([bool(moving[a:b].all()) for a, b in zip(starts, ends, strict=True)])
    return np.where(ok, t[ends] - t[starts], np.inf)


def rest_points(segments: Sequence[Segment]) -> NDArray[np.bool_]:
    """Whether the plan is at rest at the end of each segment (always at the last): at
    every contact event (`contact_events`) and at every corner, where the directions of
    motion either side of the join differ (by more than `PARALLEL`). At a corner the
    velocity would turn at once, an unbounded acceleration: any time law that keeps the
    path stops there."""
    n = np.array([len(seg.s) for seg in segments])
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    last = first + n - 1
    q = np.concatenate([seg.base for seg in segments]).reshape(int(n.sum()), -1)
    u = q[last[:-1]] - q[last[:-1] - 1]  # last step before each join
    w = q[first[1:] + 1] - q[first[1:]]  # first step after it
    norm = np.sqrt((u * u).sum(axis=1)) * np.sqrt((w * w).sum(axis=1))  # np.linalg.norm's
    cos = np.einsum("ij,ij->i", u, w) / np.where(norm > 0, norm, np.inf)
    return contact_events(segments) | np.concatenate([cos <= 1 - PARALLEL, [True]])


def contact_events(segments: Sequence[Segment]) -> NDArray[np.bool_]:
    """Whether something about the contacts changes at the end of each segment (always at
    the last): a finger touches or leaves within either segment of the join, either pulls
    a finger off, or the intended force jumps across the join (the pull-off before the
    lift). Such a join stays a rest point, as in the rest-to-rest plan, but for the join
    into a segment that `lands_moving` (the squeeze that begins moving, run_in.py): its
    fibres touch within it, at speed, and the join itself runs through if nothing about the
    contacts differs across it."""
    n = np.array([len(seg.s) for seg in segments])
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    last = first + n - 1
    touching = np.isfinite(np.concatenate([seg.contact for seg in segments])[..., 0])
    flips = np.ascontiguousarray(touching.T) != np.repeat(touching[first].T, n, axis=1)
    changes = np.logical_or.reduceat(flips, first, axis=1).any(axis=0)  # finger by sample
    steady = ~changes & np.array([not seg.detaching for seg in segments])
    force = np.concatenate([seg.force for seg in segments]).reshape(len(touching), -1)
    landing = np.array([seg.lands_moving for seg in segments])
    calm = (steady[:-1] & (steady[1:] | landing[1:])
            & np.all(touching[last[:-1]] == touching[first[1:]], axis=1)
            & np.all(np.abs(force[last[:-1]] - force[first[1:]]) <= 1e-12, axis=1))
    return np.concatenate([~calm, [True]])


def stretch_times(q: Array, bounds: Index, limits: StageLimits,
                  turning: float | Array = 1.0) -> Array:
    """Times (from 0) of samples q (n, m), at rest at the sample indices `bounds` (first and
    last included), every axis within the stage limits (a curved stretch's law along its
    path at `turning` times their acceleration: one for all, one per stretch, or one per
    stretch and axis (stretches, m)).

    Between rest points the samples are parameterised by their path length in the max
    norm, sigma (the largest axis step of each step), so no axis moves faster than sigma.
    On a straight stretch sigma follows the fastest rest-to-rest law within `velocity` and
    `acceleration` (accelerate, cruise, brake): the limiting axis's own optimum, so the
    stretch takes exactly its bound. On a curved stretch (a rotation) the turning of the
    path adds q'' sigma_dot² to each axis's acceleration: sigma follows the time-optimal law
    along the path with every axis within the limits (`curved.curved_steps`). Last, each
    stretch is slowed by the one factor that brings its worst finite-difference speed and
    acceleration (the change of speed over the mean step, as the station checks it, from
    and to rest at its ends) within the limits; finite differences of a motion within the
    limits are weighted means of its speed and acceleration, so a straight stretch needs
    none (a curved one about 2 %: the law holds along the path, the check at the samples).
    Compiled (fast_timing.py) in a process that has loaded numba already (a simulation, a
    campaign's worker, the web server), else in numpy (timing_numpy.py): the same bits.
    Fewer than two samples take no time (zeros) on both paths; ValueError on both if the
    rest points do not increase (a stretch of no step: numpy's reduceat would misread it).
    """
    if len(q) < 2:  # no step to time, on either path
        return np.zeros(len(q))
    if not (bounds[1:] > bounds[:-1]).all():
        raise ValueError(f"rest points not increasing: {bounds}")  # a stretch of no step
    if not numba_loaded():
        from microdex.planning import timing_numpy

        return timing_numpy.stretch_times(q, bounds, limits, turning)
    share = np.asarray(turning, dtype=float)
    share = np.broadcast_to(share.T if share.ndim == 2 else share, (q.shape[1], len(bounds) - 1))
    compiled = kernel("microdex.planning.fast_timing", "stretch_times")
    return compiled(np.ascontiguousarray(q, dtype=float),
                    np.ascontiguousarray(bounds, dtype=np.intp),
                    float(limits.velocity), float(limits.acceleration),
                    np.ascontiguousarray(share))


def bang_coast_bang(d: Array, length: Array, v: float, a: float) -> Array:
    """Time at which the fastest rest-to-rest move over `length` (speed <= v, acceleration
    <= a) has covered the distance d: d = a t²/2 while accelerating, the cruise at the peak
    speed min(v, sqrt(a length)), then the mirror image while braking. 0 where length is 0."""
    return _covered(d, _law(np.asarray(length, dtype=float), v, a), a)


def _law(length: Array, v: float, a: float) -> tuple[Array, ...]:
    """`bang_coast_bang`'s quantities of each length: the length, the distance to the peak
    speed, the peak speed (inf where 0), the total time, the time to the peak, and where
    the braking starts."""
    peak = np.minimum(v, np.sqrt(a * length))
    ramp = peak**2 / (2 * a)  # distance to reach the peak speed
    speed = np.where(peak > 0, peak, np.inf)
    total = 2 * peak / a + (length - 2 * ramp) / speed
    return length, ramp, speed, total, peak / a, length - ramp


def _covered(d: Array, law: tuple[Array, ...], a: float) -> Array:
    """`bang_coast_bang` of d from its length's `_law`."""
    length, ramp, speed, total, rise, brake = law
    d = np.clip(d, 0.0, length)
    cruise = rise + (d - ramp) / speed
    return np.where(d <= ramp, np.sqrt(2 * d / a),
                    np.where(d >= brake, total - np.sqrt(2 * (length - d) / a), cruise))


def stretch_bound(q: Array, bounds: Index, limits: StageLimits) -> float:
    """Least time of any motion along samples q (n, m) within the limits, at rest at the
    sample indices `bounds`: in each stretch each axis must cover its total variation at
    speed <= v, from and to rest; stopping at its reversals only adds time, so one
    bang-coast-bang move over it bounds the stretch. The sum over the stretches."""
    total = np.add.reduceat(np.abs(np.diff(q, axis=0)), bounds[:-1], axis=0) \
        if len(q) > 1 else np.zeros((1, q.shape[1]))
    return float(rest_to_rest_time(total, limits).max(axis=1).sum())


def rest_to_rest_time(distance: Array, limits: StageLimits) -> Array:
    """Least time to move an axis by each `distance` from rest to rest: bang-coast-bang."""
    v, a = limits.velocity, limits.acceleration
    d = np.asarray(distance, dtype=float)
    return np.where(d <= v**2 / a, 2 * np.sqrt(d / a), d / v + v / a)
