"""The plan's time law against closed forms: bang-coast-bang stretches, rest points at every
contact change and corner, the lower bound, and the limits by finite differences."""

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

import microdex.planning.timing as timing
from microdex.model import StageLimits
from microdex.planning import plan
from microdex.planning.planner import build_sequence
from microdex.planning.segments import Segment, path_samples
from microdex.planning.timing import (
    TRACKING_SHARE,
    TURNING_SHARE,
    plan_times,
    rest_points,
    rest_to_rest_time,
    stretch_times,
)

LIMITS = StageLimits(velocity=1e-3, acceleration=10e-3)
TIMED = dataclasses.replace(LIMITS, acceleration=LIMITS.acceleration * TRACKING_SHARE)
"""The limits the time law uses (a share of the acceleration kept for the feedback loop)."""
LOWER_SHARE = 0.6
"""A turning share below the tracking share (TURNING_SHARE's value until 2026-12-18)."""


def _segment(start: np.ndarray, move: np.ndarray, n: int, touching: bool = False) -> Segment:
    """A straight move of finger 2's base from `start` by `move`, sampled as the planner
    samples (minimum-jerk path parameters); finger 2 touches the object if `touching`."""
    s = path_samples(n)
    base = np.zeros((n, 3, 2))
    base[:, 1] = start + s[:, None] * move
    contact = np.full((n, 3, 2), np.nan)
    if touching:
        contact[:, 1] = 0.0
    return Segment("move", s, np.zeros((n, 3)), base, contact, np.zeros((n, 3, 2)),
                   (2,) if touching else ())


def _closed_form_time(d: np.ndarray, length: float, v: float, a: float) -> np.ndarray:
    """When the fastest rest-to-rest move over `length` has covered each d (written here
    from the kinematics, not from the code under test)."""
    peak = min(v, math.sqrt(a * length))
    t_ramp, d_ramp = peak / a, peak**2 / (2 * a)
    total = 2 * t_ramp + (length - 2 * d_ramp) / peak
    out = np.empty_like(d)
    for i, x in enumerate(d):
        if x <= d_ramp:
            out[i] = math.sqrt(2 * x / a)
        elif x <= length - d_ramp:
            out[i] = t_ramp + (x - d_ramp) / peak
        else:
            out[i] = total - math.sqrt(2 * max(length - x, 0.0) / a)
    return out


def test_rest_to_rest_closed_form() -> None:
    v, a = LIMITS.velocity, LIMITS.acceleration
    short, long_ = 0.5 * v**2 / a, 10 * v**2 / a
    assert rest_to_rest_time(np.array(short), LIMITS) == pytest.approx(2 * math.sqrt(short / a))
    assert rest_to_rest_time(np.array(long_), LIMITS) == pytest.approx(long_ / v + v / a)


@pytest.mark.parametrize("distance", [4e-6, 60e-6, 2e-3])  # a triangle, near, a long cruise
def test_a_straight_move_follows_bang_coast_bang_and_takes_its_bound(distance: float) -> None:
    move = np.array([distance, -0.4 * distance])  # x limits: y moves at 0.4 of its speed
    seg = _segment(np.array([1e-3, 2e-3]), move, 101)
    t, lower = plan_times([seg], LIMITS)
    expected = _closed_form_time(distance * seg.s, distance, TIMED.velocity,
                                 TIMED.acceleration)
    np.testing.assert_allclose(t, expected, rtol=1e-9, atol=1e-12)
    assert lower == pytest.approx(float(rest_to_rest_time(np.array(distance), LIMITS)))
    assert t[-1] == pytest.approx(float(rest_to_rest_time(np.array(distance), TIMED)), rel=1e-9)


def _closed_form_position(t: np.ndarray, length: float, v: float, a: float) -> np.ndarray:
    """Where the fastest rest-to-rest move over `length` is at each time t."""
    peak = min(v, math.sqrt(a * length))
    t_ramp = peak / a
    total = 2 * t_ramp + (length - peak * t_ramp) / peak
    t = np.clip(t, 0.0, total)
    return np.where(t <= t_ramp, a * t**2 / 2,
                    np.where(t >= total - t_ramp, length - a * (total - t) ** 2 / 2,
                             peak * t_ramp / 2 + peak * (t - t_ramp)))


@pytest.mark.parametrize("distance", [4e-6, 60e-6, 2e-3])
def test_a_straight_move_is_within_the_limits_on_a_fine_resampling(distance: float) -> None:
    """The plan's samples lie on the closed-form motion, which resampled every 10 us has
    finite-difference speeds and accelerations within the limits."""
    move = np.array([-distance, 0.7 * distance])
    seg = _segment(np.zeros(2), move, 61)
    t, _ = plan_times([seg], LIMITS)
    along = _closed_form_position(t, distance, TIMED.velocity, TIMED.acceleration)
    np.testing.assert_allclose(seg.base[:, 1], along[:, None] * move / distance, rtol=0,
                               atol=1e-9 * distance)
    h = 1e-5
    fine = np.arange(-5 * h, t[-1] + 5 * h, h)  # from rest to rest
    q = _closed_form_position(fine, distance, TIMED.velocity, TIMED.acceleration)[:, None] \
        * move / distance
    v = np.diff(q, axis=0) / h
    acc = np.diff(q, n=2, axis=0) / h**2
    assert np.abs(v).max() <= TIMED.velocity * (1 + 1e-9)
    assert np.abs(acc).max() <= TIMED.acceleration * (1 + 1e-4)  # rounding at h = 10 us
    assert np.abs(acc).max() >= TIMED.acceleration * (1 - 1e-3)  # at the share: no slack


def test_collinear_free_moves_are_run_through_and_corners_stop() -> None:
    a, b = 30e-6, 50e-6
    first = _segment(np.zeros(2), np.array([a, 0.0]), 41)
    on = _segment(np.array([a, 0.0]), np.array([b, 0.0]), 41)  # same direction
    turn = _segment(np.array([a, 0.0]), np.array([0.0, b]), 41)  # a right angle
    t, lower = plan_times([first, on], LIMITS)
    assert list(rest_points([first, on])) == [False, True]
    assert lower == pytest.approx(float(rest_to_rest_time(np.array(a + b), LIMITS)))
    assert t[-1] == pytest.approx(float(rest_to_rest_time(np.array(a + b), TIMED)), rel=1e-6)
    assert list(rest_points([first, turn])) == [True, True]
    _, lower = plan_times([first, turn], LIMITS)
    assert lower == pytest.approx(float(rest_to_rest_time(np.array([a, b]), LIMITS).sum()))


def test_a_contact_change_is_a_rest_point_even_on_a_straight_line() -> None:
    first = _segment(np.zeros(2), np.array([30e-6, 0.0]), 41)
    touching = _segment(np.array([30e-6, 0.0]), np.array([50e-6, 0.0]), 41, touching=True)
    held = _segment(np.array([80e-6, 0.0]), np.array([20e-6, 0.0]), 41, touching=True)
    pulled = dataclasses.replace(held, detaching=(2,))
    assert list(rest_points([first, touching])) == [True, True]
    assert list(rest_points([touching, held])) == [False, True]
    assert list(rest_points([touching, pulled])) == [True, True]
    pushed = dataclasses.replace(held, force=held.force + 1e-6)  # the force jumps
    assert list(rest_points([touching, pushed])) == [True, True]


@pytest.fixture(scope="module")
def timed_plans() -> list:
    """paper_220 at 180° and 720°, and with substrate adhesion down to none (where the pull
    before the lift is a step of nanometres or nothing)."""
    sc = paper220()
    plans = [plan(sc), plan(sc, dataclasses.replace(sc.task, rotation=math.radians(720)))]
    for adhesion in (1.0, 0.0):
        plans.append(plan(dataclasses.replace(
            sc, substrate=dataclasses.replace(sc.substrate, adhesion=adhesion))))
    return plans


def test_planned_samples_respect_the_stage_limits_everywhere(timed_plans: list) -> None:
    """The discrete speed and acceleration (change of speed over the mean step, as the
    station checks them) of every sample of every plan, within [stages]."""
    for p in timed_plans:
        lim = p.scene.stages
        t, q = p.samples.t, p.samples.base.reshape(len(p.samples.t), -1)
        dt = np.diff(t)
        assert np.all(dt > 0)
        v = np.diff(q, axis=0) / dt[:, None]
        a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
        assert np.abs(v).max() <= lim.velocity * (1 + 1e-6)
        assert np.abs(a).max() <= lim.acceleration * TRACKING_SHARE * (1 + 1e-6)
        # the plan starts and ends at rest: its first and last steps within a / 2
        assert np.abs(v[[0, -1]] / dt[[0, -1], None]).max() <= lim.acceleration / 2 * (1 + 1e-6)


def test_the_path_is_the_planners_and_contact_changes_are_at_rest(timed_plans: list) -> None:
    """Only the times changed: the samples are the planner's, in order; and at every join
    of two pieces where a finger touches or leaves (within either piece), a finger is
    pulled off or the intended force jumps (the pull-off before the lift), the plan is at
    rest: the steps either side go from and to zero speed within the acceleration."""
    for p in timed_plans:
        segs = [s for i, s in enumerate(build_sequence(p.scene, p.task).segments)
                if i == 0 or np.ptp(s.base, axis=0).max() > 0]
        path = np.concatenate([s.base[1 if i else 0:] for i, s in enumerate(segs)])
        np.testing.assert_array_equal(p.samples.base, path)
        t, q = p.samples.t, p.samples.base.reshape(len(p.samples.t), -1)
        dt = np.diff(t)
        v = np.abs(np.diff(q, axis=0)).max(axis=1) / dt
        joins = np.cumsum([len(s.s) - (i > 0) for i, s in enumerate(segs)])[:-1] - 1
        events = 0
        for k, a, b in zip(joins, segs[:-1], segs[1:], strict=True):
            touch = np.isfinite(np.concatenate([a.contact, b.contact])[..., 0])
            if (np.any(touch != touch[0]) or a.detaching or b.detaching
                    or np.abs(a.force[-1] - b.force[0]).max() > 1e-12):
                events += 1
                for j in (k - 1, k):
                    assert v[j] <= p.scene.stages.acceleration * dt[j] / 2 * (1 + 1e-6), k
        assert events >= 6  # grasp, pull-off, regrasp touch and pull-off, release...


def test_paper_220_execution_within_1_1_of_its_lower_bound(timed_plans: list) -> None:
    """Issue 15 asks for 1.1x at 180° and 720°: the law makes 1.069x and 1.065x (1.091x at
    both with the turning share of 60 % before 2026-12-18), at the TRACKING_SHARE and
    TURNING_SHARE the digital twin needs (docs/planner.md, Timing)."""
    for p in timed_plans[:2]:
        assert p.execution_time_lower_bound_s <= p.execution_time_s
        assert p.execution_time_s <= 1.1 * p.execution_time_lower_bound_s
        assert p.execution_time_s == pytest.approx(float(p.samples.t[-1]))


def _arc(n: int, radius: float = 90e-6) -> Segment:
    """Fingers 2 and 3, touching an object, on opposite quarter circles of `radius` (as
    their bases turn it), sampled as the planner samples (minimum-jerk path parameters)."""
    phi = path_samples(n) * math.pi / 2
    base = np.zeros((n, 3, 2))
    base[:, 1] = radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    base[:, 2] = -base[:, 1]
    contact = np.full((n, 3, 2), np.nan)
    contact[:, 1:] = 0.0
    return Segment("rotate", path_samples(n), np.zeros((n, 3)), base, contact,
                   np.zeros((n, 3, 2)), (2, 3))


def _arc_optimum(v: float, a: float, radius: float = 90e-6, n: int = 4001) -> float:
    """Least time along `_arc` from rest to rest, |dq/dt| <= v and |d²q/dt²| <= a on every
    axis, written from the kinematics on the angle phi (analytic q' and q'' of the circle,
    y = phi_dot²): the maximum velocity curve by bisection, then the sequential passes of
    the fastest braking from the end and the fastest speeding up from the start."""
    phi = np.linspace(0.0, math.pi / 2, n)
    c, s = np.cos(phi), np.sin(phi)
    d1 = radius * np.stack([-s, c, s, -c], axis=1)
    d2 = radius * np.stack([-c, -s, c, s], axis=1)

    def band(y: np.ndarray, i: slice | int) -> tuple[np.ndarray, np.ndarray]:
        """Range of phi_ddot keeping every axis within a at y = phi_dot² (low > high: none)."""
        p, r = d1[i], d2[i]
        y = np.asarray(y)[..., None]
        moving = np.abs(p) > 1e-15
        safe = np.where(moving, p, 1.0)
        ends = np.stack([(-a - r * y) / safe, (a - r * y) / safe])
        low = np.where(moving, ends.min(axis=0), -np.inf).max(axis=-1)
        high = np.where(moving, ends.max(axis=0), np.inf).min(axis=-1)
        still_ok = np.all(moving | (np.abs(r * y) <= a), axis=-1)
        return np.where(still_ok, low, np.inf), high

    top = (v / np.abs(d1).max(axis=1)) ** 2
    lo, hi = np.zeros(n), top.copy()
    ok = band(hi, slice(None))
    lo = np.where(ok[0] <= ok[1], hi, lo)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        low, high = band(mid, slice(None))
        lo, hi = np.where(low <= high, mid, lo), np.where(low <= high, hi, mid)
    cap = lo
    cap[[0, -1]] = 0.0
    h = phi[1] - phi[0]
    back = np.zeros(n)
    for i in range(n - 2, -1, -1):
        back[i] = min(cap[i], back[i + 1] - 2 * h * float(band(back[i + 1], i + 1)[0]))
    y = np.zeros(n)
    for i in range(n - 1):
        y[i + 1] = min(back[i + 1], max(y[i] + 2 * h * float(band(y[i], i)[1]), 0.0))
    root = np.sqrt(y)
    return float((2 * h / (root[1:] + root[:-1])).sum())


@pytest.mark.parametrize("n", [87, 870])  # as the planner samples a rotation, and 10x finer
@pytest.mark.parametrize("turning", [LOWER_SHARE, TURNING_SHARE])
def test_a_curved_stretch_takes_the_time_optimal_law_within_the_limits(
        n: int, turning: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """Along a turn (a curved stretch: no stop) the plan takes the least time any law along
    the path can take within the acceleration it is given (TURNING_SHARE, as the plan's
    and a lower one, set as a slower station would), to its discretisation: within 3 % of
    the optimum computed independently (the law before this one took 1.45x), never below
    it by more than the sampling's 0.5 %; and the finite differences of its samples, on
    the coarse and the ten times finer sampling, are within the limits everywhere."""
    monkeypatch.setattr(timing, "TURNING_SHARE", turning)
    seg = _arc(n)
    q = seg.base.reshape(n, -1)
    t, lower = plan_times([seg], LIMITS)
    assert lower < t[-1]
    assert t[-1] == pytest.approx(stretch_times(q, np.array([0, n - 1]), TIMED,
                                                turning / TRACKING_SHARE)[-1], rel=1e-9)
    best = _arc_optimum(TIMED.velocity, LIMITS.acceleration * turning)
    assert best * 0.995 <= t[-1] <= best * 1.03, (t[-1], best)
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    acc = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    assert np.abs(v).max() <= TIMED.velocity * (1 + 1e-9)
    assert np.abs(acc).max() <= TIMED.acceleration * (1 + 1e-9)
    assert np.abs(v[[0, -1]] / dt[[0, -1], None]).max() <= TIMED.acceleration / 2 * (1 + 1e-9)


def test_a_free_finger_moving_during_a_turn_keeps_the_tracking_share(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A finger that touches nothing while the others turn the object (an idle finger's
    route during a stroke) is timed at TRACKING_SHARE, the turning fingers at TURNING_SHARE
    (here lower, as a slower station would set it):
    the stretch is faster than the free finger's own rest-to-rest move at TURNING_SHARE
    could be, no faster than at TRACKING_SHARE, and by finite differences the free axis
    accelerates beyond TURNING_SHARE while the turning axes stay within it."""
    monkeypatch.setattr(timing, "TURNING_SHARE", LOWER_SHARE)
    n, travel = 870, 300e-6
    seg = _arc(n)
    seg.base[:, 0, 0] = travel * seg.s  # finger 1, free, along x at the stroke's pace
    t, _ = plan_times([seg], LIMITS)
    turning = dataclasses.replace(LIMITS, acceleration=LIMITS.acceleration * LOWER_SHARE)
    assert float(rest_to_rest_time(np.array(travel), TIMED)) * 0.995 <= t[-1]
    assert t[-1] < float(rest_to_rest_time(np.array(travel), turning))
    dt = np.diff(t)
    v = np.diff(seg.base.reshape(n, -1), axis=0) / dt[:, None]
    acc = np.abs(np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]).max(axis=0)
    assert acc[0] > turning.acceleration * 1.1
    assert acc[0] <= TIMED.acceleration * (1 + 1e-9)
    assert acc[2:].max() <= turning.acceleration * 1.03
