"""A setpoint interval coarse against the plan's curves is refused before anything moves."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from station_contract import smooth_plan
from test_station_command import invoke, write_plan

from microdex.budgets import Budgets, using
from microdex.station import Executor, ManualClock, SimController, SimStage, Station
from microdex.station.chords import CHORD_TOLERANCE, chord_deviation
from microdex.station.errors import RequestRefused
from microdex.station.trajectory import ActuatorTrajectory

RADIUS = 50e-6
TURN = 1.0  # s for a full circle of every finger


def circle_plan(n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """Each finger's base once round a circle of RADIUS at a constant angular speed."""
    t = np.linspace(0.0, TURN, n)
    phi = 2 * math.pi * t / TURN
    base = np.zeros((n, 3, 2))
    for f in range(3):
        base[:, f, 0] = (f - 1) * 300e-6 + RADIUS * np.cos(phi)
        base[:, f, 1] = 100e-6 + RADIUS * np.sin(phi)
    return t, base


def actuator(t: np.ndarray, base: np.ndarray) -> ActuatorTrajectory:
    return ActuatorTrajectory(t=t, q=base.reshape(t.size, 6), labels=tuple("abcdef"))


@pytest.mark.parametrize("ticks", [20, 50, 100])
def test_the_deviation_is_the_sagitta_of_the_chord(ticks: int) -> None:
    # a chord over the angle 2π/ticks of a circle passes R (1 - cos(π/ticks)) from its
    # midpoint; in the six axes the three fingers' sagittas add in squares
    off, _ = chord_deviation(actuator(*circle_plan()), TURN / ticks)
    sagitta = RADIUS * (1 - math.cos(math.pi / ticks))
    assert off == pytest.approx(math.sqrt(3) * sagitta, rel=1e-3)


def test_a_straight_path_has_none_whatever_its_timing() -> None:
    t, base = smooth_plan(1.0, 201)  # a straight line in the six axes, cosine-timed
    assert chord_deviation(actuator(t, base), 1.0)[0] < 1e-15


def test_a_move_out_and_back_within_one_interval_is_seen() -> None:
    t = np.linspace(0.0, 1.0, 101)
    base = np.zeros((101, 3, 2))
    base[:, 0, 0] = 20e-6 * np.sin(math.pi * t)  # out 20 µm and back, start = end
    assert chord_deviation(actuator(t, base), 1.0)[0] == pytest.approx(20e-6)


def sim_station() -> tuple[Station, SimController]:
    ctrl = SimController(6, clock=ManualClock(), seed=5, referenced=True)
    return Station([(SimStage(ctrl), c) for c in range(6)]), ctrl


def test_the_executor_refuses_a_coarse_period_and_names_a_fine_enough_one() -> None:
    st, ctrl = sim_station()
    t, base = circle_plan()
    before = [ctrl.physical_position(ch) for ch in range(6)]
    with pytest.raises(RequestRefused) as e:
        Executor(st, period=0.05).prepare(t, base)
    finer = finer_interval(str(e.value))
    assert Executor(st, period=finer).prepare(t, base).t.size == t.size
    assert [ctrl.physical_position(ch) for ch in range(6)] == before


def finer_interval(message: str) -> float:
    """The interval the refusal names, checked against the closed form of the sagitta."""
    assert "\n" not in message and "the plan's path by" in message, message
    finer = finer_interval_of(message)
    assert math.sqrt(3) * RADIUS * (1 - math.cos(math.pi * finer / TURN)) <= CHORD_TOLERANCE
    return finer


def test_run_with_a_period_longer_than_the_plan_stops_before_motion(tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "circle.json", *circle_plan(401))
    for args in (["--dry-run"], []):
        code, _, err = invoke(str(plan), "--period", "2", *args)
        assert code == 2 and err.count("\n") == 1, err
        assert err.startswith("error: control period 2 s: the straight moves")


def corner_plan() -> tuple[np.ndarray, np.ndarray]:
    """A corner passed at speed (no rest) at t = 0.5 s: a chord across it cuts it."""
    t = np.array([0.0, 0.5, 1.0])
    base = np.zeros((3, 3, 2))
    base[1, 0, 0] = base[2, 0, 0] = 100e-6
    base[2, 0, 1] = 100e-6
    return t, base


def test_no_hint_beyond_the_samples_budget() -> None:
    # 20 setpoints: the finest interval 1/19 s cuts the corner by 100 µm / 19 / √2 = 3.7 µm
    st, _ = sim_station()
    with using(Budgets(samples=20)), pytest.raises(RequestRefused) as e:
        Executor(st, period=0.3).prepare(*corner_plan())
    assert str(e.value).endswith("setpoints every 0.0526316 s, the finest of the 20 the "
                                 "budget allows, leave it too")
    assert 100e-6 / 19 / math.sqrt(2) > CHORD_TOLERANCE


def test_the_budgets_finest_interval_is_tried_past_the_halvings() -> None:
    # 21 setpoints: 1/20 s puts a setpoint on the corner (no cut), where the halvings of
    # 0.3 s (0.15, 0.075 s cut it; 0.0375 s is 28 setpoints) found none and said so
    st, _ = sim_station()
    with using(Budgets(samples=21)):
        with pytest.raises(RequestRefused) as e:
            Executor(st, period=0.3).prepare(*corner_plan())
        assert finer_interval_of(str(e.value)) == 0.05
        assert Executor(st, period=0.05).prepare(*corner_plan())


def finer_interval_of(message: str) -> float:
    return float(message.split("use setpoints every ")[1].split(" s")[0])
