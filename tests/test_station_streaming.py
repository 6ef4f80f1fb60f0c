"""Setpoint laws: turning points, feed-forward speeds; a planner's plan is tracked closely."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microdex.model.parts import StageLimits
from microdex.station import Executor, ManualClock, station_from_url
from microdex.station.streaming import MIN_SPEED, feedforward, ramped_speed, turning_points


def test_turning_points_mark_rest_and_reversal() -> None:
    x = np.array([0.0, 1.0, 2.0, 2.0, 1.0, 0.0, 0.0])[:, None] * 1e-6
    assert turning_points(x)[:, 0].tolist() == [2, 2, 3, 5, 5, 6]


def test_feedforward_speed_follows_plan_and_corrects_error() -> None:
    plan = np.linspace(0, 100e-6, 11)[:, None]  # 1 mm/s at 10 ms ticks
    turn = turning_points(plan)
    period, vmax = 0.01e0, np.array([2e-3])
    target, speed = feedforward(plan, turn, 3, plan[3], period, vmax)
    assert target[0] == pytest.approx(100e-6)
    assert speed[0] == pytest.approx(1e-3)
    _, behind = feedforward(plan, turn, 3, plan[3] - 4e-6, period, vmax)
    assert behind[0] == pytest.approx(1e-3 + 4e-6 / (4 * period))
    _, ahead = feedforward(plan, turn, 3, plan[3] + 50e-6, period, vmax)
    assert ahead[0] == MIN_SPEED  # wait for the plan
    _, capped = feedforward(plan * 10, turning_points(plan * 10), 3, plan[3] * 10, period,
                            vmax)
    assert capped[0] == 2e-3


@pytest.fixture(scope="module")
def paper_plan() -> object:
    planning = pytest.importorskip("microdex.planning")
    from microdex.io import load_scene

    examples = Path(__file__).resolve().parent.parent / "examples"
    return planning.plan(load_scene(examples / "paper_220um.toml"))


def test_paper_220_plan_tracked_within_microns(paper_plan: object, tmp_path: Path) -> None:
    station = station_from_url("sim", clock=ManualClock())
    result = Executor(station, log_path=tmp_path / "run.jsonl").run(paper_plan)
    assert result.status == "completed"
    sigma = StageLimits().sigma
    # the repeatability error is correlated along the travel: over one short run each axis
    # carries a nearly constant offset of ~N(0, sigma), so the worst of six axes is ~2 sigma
    assert max(a.rms for a in result.tracking) < 3 * sigma
    assert max(a.max for a in result.tracking) < 12e-6


def test_feedforward_beats_position_streaming_on_a_fast_plan(paper_plan: object) -> None:
    rms = {}
    for mode in ("feedforward", "position"):
        station = station_from_url("sim", clock=ManualClock(),
                                   limits=StageLimits(repeatability=0.0))
        result = Executor(station, mode=mode, following_error=1e-3).run(paper_plan)
        rms[mode] = max(a.rms for a in result.tracking)
    assert rms["feedforward"] < 1e-6 < 5e-6 < rms["position"]


def test_feedforward_target_bounded_ahead_of_the_axis() -> None:
    plan = np.linspace(0, 5e-3, 501)[:, None]  # 5 mm at 1 mm/s, one long run
    turn = turning_points(plan)
    period, vmax, amax = 0.01, np.array([1e-3]), np.array([10e-3])
    target, speed = feedforward(plan, turn, 100, plan[100], period, vmax, amax)
    v = speed[0]
    ahead = target[0] - plan[100, 0]
    braking = v * v / (2 * amax[0])
    assert v * period + braking < ahead <= 2 * v * period + braking + 1e-8
    near_end, _ = feedforward(plan, turn, 499, plan[499], period, vmax, amax)
    assert near_end[0] == pytest.approx(5e-3)  # the turning point itself when closer


def test_feedforward_holds_a_resting_axis_at_the_plan() -> None:
    # an axis at rest that reads e off the plan (its own positioning error) is sent the
    # plan itself: a target short of it, measured - e/2, would settle at plan + e/2 + e
    plan = np.full((11, 1), 50e-6)
    turn = turning_points(plan)
    period, vmax, amax = 0.01, np.array([1e-3]), np.array([10e-3])
    for e in (0.4e-6, -0.4e-6, 3e-6):
        target, _ = feedforward(plan, turn, 3, plan[3] + e, period, vmax, amax)
        assert target[0] == pytest.approx(50e-6, abs=1e-15)


def test_resting_axis_on_the_station_keeps_its_own_error() -> None:
    # axes holding still while another moves: during the run each reads its target plus
    # the stage's own settled error (the controller's draw), not twice it (the host
    # re-aiming at the measured position); the landing at the end would hide it
    limits = StageLimits(repeatability=1.5e-6)
    t = np.linspace(0.0, 1.0, 101)
    base = np.zeros((101, 3, 2))
    base[:, 0, 0] = 200e-6 * t  # finger 1 x moves; every other axis holds still
    for seed in range(8):
        station = station_from_url("sim", clock=ManualClock(), limits=limits, seed=seed)
        ticks: list[np.ndarray] = []
        result = Executor(station, on_measured=lambda _, q, got=ticks: got.append(q)).run(
            t, base)
        assert result.status == "completed"
        ctrl = station.axes[0].stage.controller
        for j in range(1, 6):
            error = ctrl._channels[station.axes[j].channel].e_target
            assert ticks[-1][j] == pytest.approx(error, abs=2e-9), (seed, j)


@pytest.mark.parametrize("v0, v_des", [(1e-3, 0.955e-3), (0.2e-3, 0.245e-3), (0.5e-3, 0.5e-3),
                                       (-0.02e-3, 0.01e-3), (0.0, 0.04e-3)])
def test_ramped_speed_covers_the_period_as_the_stage_ramps(v0: float, v_des: float) -> None:
    # the stage's own profile (station.profile): from speed v0, ramp at amax to the speed
    # limit v and hold it; over one period it must cover v_des * P, as a step would
    from microdex.station.profile import plan_profile

    period, amax = 0.01, 10e-3
    v = float(ramped_speed(np.array([v_des]), np.array([v0]), period, np.array([amax]))[0])
    far = 1.0 if v >= 0 else -1.0  # a target far beyond the period's reach
    segs = plan_profile(0.0, 0.0, v0, far, abs(v), amax)
    p = next(s.at(period)[0] for s in segs if s.t1 >= period)
    assert p == pytest.approx(v_des * period, rel=1e-9, abs=1e-15)


def test_feedforward_tracks_the_paper_plan_within_a_micron(paper_plan: object) -> None:
    # speed steps ramp at amax: commanding the plan's speed itself left (dv)^2 / (2 amax)
    # per tick of the plan's braking, 2.7 um at worst on this plan
    station = station_from_url("sim", clock=ManualClock(), limits=StageLimits(repeatability=0.0))
    result = Executor(station, following_error=1e-3).run(paper_plan)
    assert max(a.max for a in result.tracking) < 1.2e-6


def test_ramped_speed_beyond_reach_ramps_the_whole_period() -> None:
    # a change of more than amax P^2 / 2 in distance: the most the stage can do, v0 -+ amax P
    period, amax = 0.01, np.array([10e-3])
    v = ramped_speed(np.array([0.5e-3, 0.5e-3]), np.array([1e-3, 0.0]), period, amax)
    assert v.tolist() == pytest.approx([1e-3 - 1e-4, 1e-4])
