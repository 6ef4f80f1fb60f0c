"""Segment timing against the closed forms of a minimum-jerk move and bang-coast-bang."""

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.model import StageLimits
from microdex.planning import plan
from microdex.planning.segments import path_samples
from microdex.planning.timing import rest_to_rest_time, segment_timings

LIMITS = StageLimits(velocity=1e-3, acceleration=10e-3)


def _move(distance: float, n: int, axis: int, offset: float) -> np.ndarray:
    base = np.full((n, 3, 2), offset)
    base[:, 1, axis] += distance * path_samples(n)
    return base


def test_durations_and_bounds_of_consecutive_segments() -> None:
    # peak speed 15/8 D/T, peak acceleration 10/sqrt(3) D/T^2 for a minimum-jerk move;
    # the big jump between the segments (5 mm) belongs to neither
    moves = [(400e-6, 2001, 0, 0.0), (20e-6, 2001, 1, 5e-3), (2e-3, 4001, 0, -1e-3)]
    durations, lowers = segment_timings([_move(*m) for m in moves], LIMITS)
    for (d, _, _, _), t, low in zip(moves, durations, lowers, strict=True):
        expected = max(15 / 8 * d / LIMITS.velocity,
                       math.sqrt(10 / math.sqrt(3) * d / LIMITS.acceleration))
        assert t == pytest.approx(expected, rel=2e-3)
        assert low == pytest.approx(float(rest_to_rest_time(np.array(d), LIMITS)), rel=1e-9)
        assert low < t


def test_rest_to_rest_closed_form() -> None:
    v, a = LIMITS.velocity, LIMITS.acceleration
    short, long_ = 0.5 * v**2 / a, 10 * v**2 / a
    assert rest_to_rest_time(np.array(short), LIMITS) == pytest.approx(2 * math.sqrt(short / a))
    assert rest_to_rest_time(np.array(long_), LIMITS) == pytest.approx(long_ / v + v / a)


def test_short_segments_start_and_stop_within_the_limits() -> None:
    """A move of a few samples is timed from rest to rest: its one step is a velocity change
    at both ends, even beside a neighbour of much shorter steps."""
    d = 4e-6
    durations, _ = segment_timings([_move(d, 3, 0, 0.0)], LIMITS)
    # rest, the 3-sample move, rest again, with neighbours whose steps are 1 us long; the
    # accelerations as the station computes them (trajectory.validate)
    t = np.array([-1e-6, 0.0, durations[0] / 2, durations[0], durations[0] + 1e-6])
    q = np.array([0.0, 0.0, d / 2, d, d])
    dt = np.diff(t)
    v = np.diff(q) / dt
    a = np.diff(v) / (0.5 * (dt[1:] + dt[:-1]))
    assert np.abs(a).max() <= LIMITS.acceleration * (1 + 1e-9)


def test_two_samples_start_and_stop_within_the_acceleration_and_standing_still_takes_no_time(
) -> None:
    # one step d from rest to rest: its speed d/T reached over T takes half the acceleration
    # at each end, d / T^2 <= a / 2 (issue 11, finding 3: a jump to full speed was allowed)
    durations, _ = segment_timings([_move(4e-6, 2, 0, 0.0), _move(0.0, 2, 0, 0.0),
                                    _move(4e-3, 2, 0, 0.0)], LIMITS)
    assert durations[0] == pytest.approx(math.sqrt(2 * 4e-6 / LIMITS.acceleration))
    assert durations[1] == 0.0
    assert durations[2] == pytest.approx(4e-3 / LIMITS.velocity)  # long: the speed binds


def test_planned_samples_respect_the_stage_limits_at_every_join() -> None:
    """The discrete speed and acceleration (change of speed over the mean step) of the
    planner's samples stay within [stages], also without substrate adhesion, where the pull
    before the lift is a step of nanometres or nothing (it left a duplicate sample time)."""
    sc = paper220()
    for adhesion in (10e3, 1.0, 1e-3, 0.0):
        p = plan(dataclasses.replace(sc, substrate=dataclasses.replace(sc.substrate,
                                                                       adhesion=adhesion)))
        t, q = p.samples.t, p.samples.base.reshape(len(p.samples.t), -1)
        dt = np.diff(t)
        assert np.all(dt > 0)
        v = np.diff(q, axis=0) / dt[:, None]
        a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
        assert np.abs(v).max() <= sc.stages.velocity * (1 + 1e-6)
        assert np.abs(a).max() <= sc.stages.acceleration * (1 + 1e-6)
