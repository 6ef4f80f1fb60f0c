"""Free-finger moves run during the strokes (`[task] overlap_free_moves`, docs/planner.md).

A rotation (`moves.turn`) sweeps the object over the disc of its circumradius R_c about its
centre (11). The idle finger may move during the stroke while its tip stays outside that
disc, R_c + R_d plus a third of the clearance from the centre: the replaced finger's way
back to its park (or on to its next waiting point) once it is out of the disc, and the free
finger's approach to a waiting point outside the disc from where a straight leg with the
object still reaches its landing point. Or the whole run is folded into the stroke: the
tip leaves the edge beside it (comes in to the edge it lands on) during the stroke, on a
cubic curve checked against the object's polygon at its pose at each instant, between the
samples too (turning_gap.py). Each overlapped stroke keeps the planner's clearance
(supports, substrate) and the fibres apart; where no candidate route is clear the pieces
stay one after the other.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from itertools import islice

import numpy as np
from numpy.typing import NDArray

from microdex.model import FINGER_COUNT, StageLimits
from microdex.planning.clearance import Clearance
from microdex.planning.moves import ANGLE_STEP, STEP
from microdex.planning.segments import Segment, path_samples, sample_count
from microdex.planning.timing import (
    TRACKING_SHARE,
    plan_times,
    rest_to_rest_time,
)
from microdex.planning.turning_gap import apart_from_fibres, clear_of_object

Array = NDArray[np.float64]


EXIT_ANGLES = tuple(math.radians(a) for a in (0, 30, -30, 45, -45, 60, -60, 90, -90))
"""Directions of the legs out of (into) the swept disc, from the edge's outward normal: each
moves away from the edge, so the tip stays beyond it."""

TIMED_STROKES = 12
"""Most candidate strokes timed for one stroke of the plan (the best by their lower bound:
the planning time stays a few times the default's)."""

HANDLES = (1.0, 2.0, 3.0, 4.0)
"""Handle lengths of a folded route's curve (overlap.folded_routes), in exit distances."""

FOLDED_TIMED = 4
"""Most clear folded routes timed for one candidate (the least bound first)."""

CHECKED_TOGETHER = 64
"""Folded routes sampled at once, in the samples the fastest of them needs."""

CHECKED_FIRST = 8
"""Of those, the routes checked first, then twice as many at a time (the least bounds
first: the caller takes only the first few that are clear)."""

Resample = Callable[[Segment, int], "Segment | None"]
"""A stroke of the plan sampled again in (at least) n samples, or None."""


def overlapped(space: Clearance, segments: list[Segment], resample: Resample) -> list[Segment]:
    """The segments with each stroke's neighbouring free moves of its idle finger run during
    it where that is faster and a clear route exists (the retreat before it, the approach
    after it); `resample` samples a stroke finer for a long route."""
    out = list(segments)
    k = 0
    while k < len(out):
        f = idle_finger(out[k])
        if f is not None:
            merged = _merge(space, out, k, f, resample)
            if merged is not None:
                first, last, new = merged
                out[first:last] = new
                k = first + new.index(next(s for s in new if s.phase == "rotate"))
        k += 1
    return out


def idle_finger(seg: Segment) -> int | None:
    """The finger (index) idle and still during a stroke: a rotation about a fixed centre by
    two touching fingers; None for any other segment."""
    if seg.phase != "rotate" or len(seg.fingers) != 2:
        return None
    if (seg.pose[:, :2] != seg.pose[0, :2]).any() or seg.pose[0, 2] == seg.pose[-1, 2]:
        return None
    f = next(i for i in range(FINGER_COUNT) if i + 1 not in seg.fingers)
    return f if bool((seg.base[:, f] == seg.base[0, f]).all()) else None


def swept_reach(space: Clearance) -> float:
    """Least distance of an idle tip's centre from the turning object's centre: R_c + R_d
    and a third of the clearance (the margin `min_gap` keeps between fibres)."""
    return (space.scene.body.circumradius + space.g.radius + space.layout.clearance / 3)


def _free_run(segments: list[Segment], start: int, step: int, f: int, pose: Array) -> int:
    """The end (exclusive, walking by `step`) of the run of regrasp free moves of finger f
    alone from index `start`, the object still at `pose`."""
    others = [j for j in range(FINGER_COUNT) if j != f]
    i = start
    while 0 <= i < len(segments):
        seg = segments[i]
        if (seg.phase != "regrasp" or f + 1 in seg.fingers or (seg.pose != pose).any()
                or (seg.base[:, others] != seg.base[0, others]).any()):
            break
        i += step
    return i


def _merge(space: Clearance, segs: list[Segment], k: int, f: int, resample: Resample
           ) -> tuple[int, int, list[Segment]] | None:
    """The fastest clear replacement (by the time law, timing.plan_times) of the retreat run
    before stroke k, the stroke and the approach run after it (either run may be empty):
    a leg out of the disc, the stroke with the idle finger moving, a leg in; either run may
    stay as it was, or be folded into the stroke whole (no leg at rest). None if nothing is
    faster than the pieces one after the other.

    Every join is a rest point (a corner: the idle finger alone moves either side of the
    stroke), so the time is the sum of the pieces' times. The candidates are tried in the
    order of a lower bound: their legs' times and the longer of the bare stroke's and the
    idle finger's own rest-to-rest travel at TRACKING_SHARE (an idle finger's axes keep it
    in a stroke, timing.TURNING_SHARE); they stop once it is no shorter
    than the best so far, or after TIMED_STROKES strokes timed (a folded candidate's routes
    in the order of their own bound, `_route_bounds`, at most FOLDED_TIMED of them)."""
    turn = segs[k]
    first = _free_run(segs, k - 1, -1, f, turn.pose[0]) + 1
    last = _free_run(segs, k + 1, 1, f, turn.pose[-1])
    if first == k and last == k + 1:
        return None
    park = turn.base[0, f]
    before, after = segs[first:k], segs[k + 1:last]
    outs = _timed_legs(space, before, _exits(space, segs[first], f, True) if before else ())
    ins = _timed_legs(space, after, _exits(space, segs[last - 1], f, False) if after else ())
    # folded: the whole run during the stroke, from (to) its point beside the edge
    leaving = segs[first].base[0, f] if before else None
    landing = segs[last - 1].base[-1, f] if after else None
    outs += [(FOLDED, 0.0)] if before else []
    ins += [(FOLDED, 0.0)] if after else []
    bare = duration(space, [turn])
    resample = _kept(resample)
    best, best_time = None, outs[0][1] + bare + ins[0][1]
    tried = []
    limits = space.scene.stages
    idle = replace(limits, acceleration=limits.acceleration * TRACKING_SHARE)
    for leg_out, t_out in outs:
        for leg_in, t_in in ins:
            if (isinstance(leg_out, Segment) and leg_in is FOLDED) or \
                    (leg_out is FOLDED and isinstance(leg_in, Segment)):
                # not tried: on paper_220 at 720° they gained nothing (11.552 s either way)
                # for 1.7 times the planning time
                continue
            a = _joint(leg_out, park, leaving, -1, f)
            b = _joint(leg_in, park, landing, 0, f)
            # the stroke takes at least the bare turn and the idle finger's own travel
            alone = float(rest_to_rest_time(np.abs(b - a), idle).max())
            tried.append((t_out + t_in + max(bare, alone), t_out, t_in, leg_out, leg_in, a, b))
    tried.sort(key=lambda x: x[0])
    timed = 0
    legs: dict[Segment, bool] = {}
    for least, t_out, t_in, leg_out, leg_in, a, b in tried:
        if least >= best_time or timed >= TIMED_STROKES:
            break
        if not (_clear_leg(space, leg_out, f, legs) and _clear_leg(space, leg_in, f, legs)):
            continue
        out_folded, in_folded = leg_out is FOLDED, leg_in is FOLDED
        strokes: Iterable[Segment]
        if out_folded or in_folded:
            routes = folded_routes(space, turn, a, b, out_folded, in_folded)
            strokes = islice(folded_strokes(space, turn, f, routes, bare, idle,
                                             best_time - t_out - t_in, resample), FOLDED_TIMED)
        else:
            strokes = _clear_strokes(space, turn, f, a, b, resample)
        for stroke in strokes:
            timed += 1
            took = t_out + duration(space, [stroke]) + t_in
            if took < best_time:
                best_time = took
                best = [*_kept_run(before, leg_out), stroke, *_kept_run(after, leg_in)]
    return None if best is None else (first, last, best)


class _Folded:
    """A run of free moves folded into the stroke whole: none of it stays at rest."""


FOLDED = _Folded()
Leg = Segment | _Folded | None
"""A run kept as it is (None), replaced by a straight leg at rest, or FOLDED."""


def _joint(leg: Leg, park: Array, beside: Array | None, end: int, f: int) -> Array:
    """Where finger f is as the stroke starts (end -1 of the leg out) or ends (end 0 of the
    leg in): at its park if the run stays, at the leg's end, or beside the edge if folded."""
    if isinstance(leg, Segment):
        return np.asarray(leg.base[end, f])
    if leg is None or beside is None:
        return park
    return beside


def _kept_run(run: list[Segment], leg: Leg) -> list[Segment]:
    """What stays of a run at rest beside the stroke: all of it, its leg, or nothing."""
    return run if leg is None else [leg] if isinstance(leg, Segment) else []


def _kept(resample: Resample) -> Resample:
    """`resample` keeping each sample count's stroke (the candidates share them)."""
    known: dict[tuple[Segment, int], Segment | None] = {}

    def again(stroke: Segment, n: int) -> Segment | None:
        if (stroke, n) not in known:
            known[stroke, n] = resample(stroke, n)
        return known[stroke, n]
    return again


def _timed_legs(space: Clearance, run: list[Segment], legs: Iterable[Segment]
                ) -> list[tuple[Leg, float]]:
    """The run as it is (None) and each leg, with their times: a leg is one straight
    stretch, which the time law runs in the rest-to-rest time of its largest axis travel
    at TRACKING_SHARE (timing.stretch_times)."""
    limits = space.scene.stages
    tracking = replace(limits, acceleration=limits.acceleration * TRACKING_SHARE)
    return [(None, duration(space, run) if run else 0.0),
            *((leg, float(rest_to_rest_time(np.abs(leg.base[-1] - leg.base[0]),
                                            tracking).max())) for leg in legs)]


def duration(space: Clearance, pieces: list[Segment]) -> float:
    """How long the time law takes over the pieces (from rest to rest); infinite where it
    cannot time them (a step of no time: the path turns too sharply for its samples)."""
    t = plan_times(pieces, space.scene.stages)[0]
    return float(t[-1]) if bool((np.diff(t) > 0).all()) else math.inf


def _exits(space: Clearance, seg: Segment, f: int, leaving: bool) -> Iterator[Segment]:
    """Straight legs of finger f, the object still, between its point beside the edge
    (where the run of `seg` starts when `leaving`, else where it ends; one clearance off the
    edge, as the hand-over leaves it and the landing starts) and a point outside the swept
    disc: out along the edge's normal, or turned from it towards the edge either way by up
    to 90° (EXIT_ANGLES); not yet checked (`_clear_leg`)."""
    at = 0 if leaving else -1
    pose, base = seg.pose[at], seg.base[at].copy()
    c, p = pose[:2], base[f]
    n = _edge_normal(space, pose, p)
    reach = swept_reach(space)
    e = np.array([-n[1], n[0]])
    for phi in EXIT_ANGLES:
        u = math.cos(phi) * n + math.sin(phi) * e
        far = p + _exit_distance(p - c, u, reach) * u
        pts = [p, far] if leaving else [far, p]
        pts = [q for i, q in enumerate(pts) if i == 0 or np.hypot(*(q - pts[i - 1])) > 0]
        if len(pts) < 2:
            continue
        start = base.copy()
        start[f] = pts[0]
        yield _free_leg(seg, at, start, f, np.array(pts))


def _clear_leg(space: Clearance, leg: Leg, f: int, known: dict[Segment, bool]) -> bool:
    """Whether a leg at rest (if it is one) stays beyond an edge, the fibres apart and keeps
    the planner's clearance; each leg's answer kept in `known`."""
    if not isinstance(leg, Segment):
        return True
    if leg not in known:
        known[leg] = space.misses_object(leg) and _apart(space, leg, f) and space.clear([leg])
    return known[leg]


def _apart(space: Clearance, leg: Segment, f: int) -> bool:
    """Whether finger f stays clear of the other fibres along a free leg (they are still):
    at least 2 R_d and a third of the clearance (the planner's `min_gap`) from each one's
    projection, base to tip, whose tip lies within R_d of its contact."""
    need = 3 * space.g.radius + space.layout.clearance / 3
    for j in range(FINGER_COUNT):
        if j == f:
            continue
        base, contact = leg.base[0, j], leg.contact[0, j]
        end = contact if np.isfinite(contact[0]) else base
        if _point_distances(leg.base[:, f], base, end).min() < need:
            return False
    return True


def _point_distances(points: Array, a: Array, b: Array) -> Array:
    """Distances of points (n, 2) from the segment a-b."""
    d = b - a
    dd = float(d @ d)
    t = np.clip((points - a) @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(points))
    return np.asarray(np.hypot(*(a + t[:, None] * d - points).T))


def _edge_normal(space: Clearance, pose: Array, p: Array) -> Array:
    """Outward normal (work frame) of the object's edge the point p lies farthest beyond."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    normals = space.g.normals @ np.array([[c, s], [-s, c]])
    beyond = normals @ (p - pose[:2]) - space.g.offsets
    return np.asarray(normals[int(np.argmax(beyond))])


def _exit_distance(w: Array, u: Array, reach: float) -> float:
    """Least d >= 0 with |w + d u| >= reach (u a unit vector): the far root of the circle's
    quadratic d² + 2 (w·u) d + |w|² - reach² = 0, or 0 when w is outside already."""
    wu, ww = float(w @ u), float(w @ w)
    if ww >= reach * reach:
        return 0.0
    return -wu + math.sqrt(wu * wu - ww + reach * reach)


def _free_leg(template: Segment, at: int, start: Array, f: int, pts: Array) -> Segment:
    """Finger f along the polyline `pts` at a minimum-jerk pace, the object and the other
    fingers as at sample `at` of `template` (a free move: they are still)."""
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    s = path_samples(sample_count(length, 0.0, STEP, ANGLE_STEP))
    n = len(s)
    base = start[None].repeat(n, axis=0)
    base[:, f] = _along(pts, s)
    return Segment(template.phase, s, template.pose[at][None].repeat(n, axis=0), base,
                   template.contact[at][None].repeat(n, axis=0),
                   template.force[at][None].repeat(n, axis=0), template.fingers)


def _along(pts: Array, s: Array) -> Array:
    """Points at the fractions s of the polyline's length (its ends exact)."""
    lengths = np.hypot(*np.diff(pts, axis=0).T)
    at = np.concatenate(([0.0], np.cumsum(lengths))) / lengths.sum()
    out = np.stack([np.interp(s, at, pts[:, 0]), np.interp(s, at, pts[:, 1])], axis=1)
    out[0], out[-1] = pts[0], pts[-1]
    return out


def _clear_strokes(space: Clearance, turn: Segment, f: int, a: Array, b: Array,
                   resample: Resample) -> Iterator[Segment]:
    """The stroke with finger f moving from a to b at the stroke's pace (its path parameter):
    straight if that is clear, else around the disc either way where clear; sampled again
    where the route needs more samples than the stroke (STEP)."""
    c = turn.pose[0, :2]
    reach = swept_reach(space)
    routes = [[a, b], *([a, *_arc(c, a, b, d, reach), b] for d in (1.0, -1.0))]
    for r, pts in enumerate(routes):
        pts = [q for i, q in enumerate(pts) if i == 0 or np.hypot(*(q - pts[i - 1])) > 0]
        poly = np.array(pts)
        if len(poly) < 2 or _least_distance(poly, c) < reach * (1 - 1e-9):
            continue
        stroke = _sampled(turn, float(np.hypot(*np.diff(poly, axis=0).T).sum()), resample)
        if stroke is None:
            continue
        tip = _along(poly, stroke.s)
        seg = with_tip(stroke, f, tip)
        if apart_from_fibres(space, stroke, f, tip) and space.clear([seg]):
            yield seg
            if r == 0:
                return


def _sampled(turn: Segment, length: float, resample: Resample) -> Segment | None:
    """The stroke in enough samples for a route of the idle tip of this length (STEP): as
    it is, or sampled again (a multiple of 16 samples, shared by several routes)."""
    n = -(-sample_count(length, 0.0, STEP, ANGLE_STEP) // 16) * 16
    return turn if n <= len(turn.s) else resample(turn, n)


def with_tip(stroke: Segment, f: int, tip: Array) -> Segment:
    """The stroke (any segment) with finger f's base at the points `tip` (one a sample)."""
    base = stroke.base.copy()
    base[:, f] = tip
    return Segment(stroke.phase, stroke.s, stroke.pose, base, stroke.contact, stroke.force,
                   stroke.fingers, stroke.detaching)


def folded_strokes(space: Clearance, turn: Segment, f: int, ctrl: Array, bare: float,
                    idle: StageLimits, within: float, resample: Resample
                    ) -> Iterator[Segment]:
    """The stroke with finger f along each clear folded route (Bézier control points ctrl,
    (m, 4, 2)) whose lower bound (`_route_bounds`) is below `within`, the least bound first.
    Clear: the tip off the object at its pose at each instant and the fibres apart
    (turning_gap.py), and the planner's clearance."""
    bounds = np.maximum(_route_bounds(ctrl, idle), bare)
    keep = np.flatnonzero(bounds < within)
    ctrl = ctrl[keep[np.argsort(bounds[keep], kind="stable")]]
    for lo in range(0, len(ctrl), CHECKED_TOGETHER):
        stroke, tips = _sampled_curves(turn, ctrl[lo:lo + CHECKED_TOGETHER], resample)
        if stroke is None:
            continue
        for some in _doubling_parts(tips, CHECKED_FIRST):  # the caller may stop early
            some = some[clear_of_object(space, stroke, some)]
            if not len(some):
                continue
            for tip in some[apart_from_fibres(space, stroke, f, some)]:
                seg = with_tip(stroke, f, tip)
                if space.clear([seg]):
                    yield seg


def _doubling_parts(items: Array, first: int) -> Iterator[Array]:
    """`items` in consecutive parts of `first`, then twice as many each time."""
    lo, n = 0, first
    while lo < len(items):
        yield items[lo:lo + n]
        lo, n = lo + n, 2 * n


def _route_bounds(ctrl: Array, idle: StageLimits) -> Array:
    """A lower bound on the time of a stroke along each route (ctrl (m, 4, 2)): the time law
    stops each axis of the tip where it turns back, so each axis takes at least the sum of
    the rest-to-rest times of its monotone pieces within the `idle` finger's limits (a
    cubic's: split at the roots in (0, 1) of its derivative, a quadratic)."""
    d = np.diff(ctrl, axis=1)  # (m, 3, 2): the derivative's Bézier coefficients / 3
    qa, qb, qc = d[:, 0] - 2 * d[:, 1] + d[:, 2], 2 * (d[:, 1] - d[:, 0]), d[:, 0]
    square = qb * qb - 4 * qa * qc
    disc = np.sqrt(np.maximum(square, 0.0))
    flat = np.abs(qa) < 1e-12 * (np.abs(qb) + np.abs(qc) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.where(flat[..., None],
                         np.stack([-qc / qb, -qc / qb], axis=-1),
                         np.stack([(-qb - disc) / (2 * qa), (-qb + disc) / (2 * qa)], axis=-1))
    # only sign changes split a piece (a split elsewhere would add time)
    turns = (flat & (qb != 0)) | (~flat & (square > 0))
    roots = np.where(turns[..., None], roots, 0.0)
    roots = np.clip(np.nan_to_num(roots, nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)
    at = np.sort(np.concatenate([np.zeros(roots.shape[:-1] + (1,)), roots,
                                 np.ones(roots.shape[:-1] + (1,))], axis=-1), axis=-1)
    w = _bernstein(at, -1)  # (m, 2 axes, 4 points, 4 weights)
    x = np.einsum("mapk,mka->map", w, ctrl)
    pieces = np.abs(np.diff(x, axis=-1))
    return np.asarray(rest_to_rest_time(pieces, idle).sum(axis=-1).max(axis=-1))


def _sampled_curves(turn: Segment, ctrl: Array, resample: Resample
                    ) -> tuple[Segment | None, Array]:
    """The stroke sampled so that no tip of the curves ctrl (m, 4, 2) moves more than STEP
    between two samples, and the tips at its samples (m, n, 2)."""
    stroke: Segment | None = turn
    while stroke is not None:
        tips = bezier(ctrl, stroke.s)
        most = float(np.hypot(*np.moveaxis(np.diff(tips, axis=1), -1, 0)).max())
        if most <= STEP:
            return stroke, tips
        stroke = resample(turn, -(-int(len(stroke.s) * most / STEP * 1.05 + 1) // 16) * 16)
    return None, np.empty((0, 2))


def folded_routes(space: Clearance, turn: Segment, a: Array, b: Array, leaving: bool,
                   landing: bool) -> Array:
    """Control points (m, 4, 2) of cubic Bézier curves from a to b that leave the edge
    beside a (`leaving`) and come in to the edge beside b (`landing`) along a direction of
    EXIT_ANGLES from its normal, their handle HANDLES times the exit distance out of the
    swept disc; the handle of an end not beside an edge a third of the way to the other end
    or to the other end's handle."""
    c = turn.pose[0, :2]
    reach = swept_reach(space)

    def off_edge(p: Array, pose: Array) -> list[Array]:
        n = _edge_normal(space, pose, p)
        e = np.array([-n[1], n[0]])
        out = []
        for phi in EXIT_ANGLES:
            u = math.cos(phi) * n + math.sin(phi) * e
            d = _exit_distance(p - c, u, reach)
            out += [p + k * d * u for k in HANDLES]
        return out

    if leaving and landing:
        ins = off_edge(b, turn.pose[-1])
        return np.array([[a, h0, h1, b] for h0 in off_edge(a, turn.pose[0]) for h1 in ins])
    if leaving:
        return np.array([[a, h, b + (q - b) / 3, b] for h in off_edge(a, turn.pose[0])
                         for q in (a, h)])
    return np.array([[a, a + (q - a) / 3, h, b] for h in off_edge(b, turn.pose[-1])
                     for q in (b, h)])


def bezier(ctrl: Array, s: Array) -> Array:
    """Cubic Bézier curves of the control points ctrl (m, 4, 2) at the parameters s:
    (m, len(s), 2), their ends exact."""
    out = np.matmul(_bernstein(s, 1)[None], ctrl)
    out[:, 0], out[:, -1] = ctrl[:, 0], ctrl[:, -1]
    return np.asarray(out)


def _bernstein(s: Array, axis: int) -> Array:
    """The cubic Bernstein weights at the parameters s, stacked along `axis`."""
    return np.stack([(1 - s) ** 3, 3 * (1 - s) ** 2 * s, 3 * (1 - s) * s ** 2, s ** 3],
                    axis=axis)


def _arc(c: Array, a: Array, b: Array, direction: float, reach: float) -> Array:
    """Points around c from a's bearing to b's, turning `direction` (+1 CCW), far enough out
    (reach / cos of half their angular step) that the chords between them stay >= reach."""
    a0 = math.atan2(a[1] - c[1], a[0] - c[0])
    sweep = (math.atan2(b[1] - c[1], b[0] - c[0]) - a0) % (2 * math.pi)
    if direction < 0:
        sweep -= 2 * math.pi
    n = max(int(abs(sweep) / math.radians(3)), 2)
    angles = a0 + np.linspace(0.0, sweep, n)
    radius = reach / math.cos(abs(sweep) / (2 * (n - 1)))
    return np.asarray(c[None] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))


def _least_distance(poly: Array, c: Array) -> float:
    """Least distance of the point c from the polyline (m, 2), over its whole legs."""
    a, d = poly[:-1], np.diff(poly, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return float(np.hypot(*(a + t[:, None] * d - c).T).min())
