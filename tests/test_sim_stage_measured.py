"""Stage limits on measured bases (issue 11, finding 6, the twin's side): readings carry
the stages' positioning error, so a rate is reported only when it exceeds the limit by more
than that error can explain. Checked on a path built here at known speeds plus noise."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.sim import simulate_bases, simulate_plan
from microdex.sim.checks import READING_SIGMAS, measured_stage_limit_events

SCENE = paper220()
ST = SCENE.stages


def path(speed: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Finger 3 moves 0.4 mm along y at `speed` with trapezoidal ramps at the stages'
    acceleration, sampled at 200 Hz, read with Gaussian noise of the stages' sigma; the
    other fingers stand still far from the object (noise too)."""
    acc, dist = ST.acceleration, 0.4e-3
    t_acc = speed / acc
    t_end = 2 * t_acc + (dist - speed * t_acc) / speed
    t = np.arange(0.0, t_end + 0.2, 0.005)
    u = np.clip(t - 0.1, 0, None)
    y = np.where(u < t_acc, 0.5 * acc * u**2,
                 np.where(u < t_end - t_acc, 0.5 * acc * t_acc**2 + speed * (u - t_acc),
                          dist - 0.5 * acc * np.clip(t_end - u, 0, None) ** 2))
    base = np.zeros((len(t), 3, 2))
    base[:, 0] = (0.0, 1.2e-3)
    base[:, 1] = (-1.2e-3, 0.6e-3)
    base[:, 2, 0] = 1.2e-3
    base[:, 2, 1] = 0.6e-3 + y
    rng = np.random.default_rng(seed)
    return t, base + rng.normal(0.0, ST.sigma, base.shape)


def test_noise_alone_trips_nothing_but_the_commanded_check_would() -> None:
    for seed in range(5):
        t, base = path(ST.velocity, seed)  # at the limits exactly
        assert measured_stage_limit_events(t, base, ST.velocity, ST.acceleration,
                                           ST.sigma) == []
    # read as commanded, the same noise is an acceleration of ~ sqrt(6) sigma / dt^2
    assert math.sqrt(6) * ST.sigma / 0.005**2 > 3 * ST.acceleration
    tr = simulate_bases(t, base, SCENE, check_stage_limits=True)
    assert tr.events_of("stage_limit")


def test_a_path_too_fast_is_reported_with_a_certain_rate() -> None:
    t, base = path(2 * ST.velocity, 0)  # twice the speed, ramps at the limit
    ev = measured_stage_limit_events(t, base, ST.velocity, ST.acceleration, ST.sigma)
    (v,) = [e for e in ev if e["quantity"] == "velocity"]
    assert (v["finger"], v["axis"], v["measured"]) == (3, "y", True)
    # a lower bound on the true speed: above the limit, below the path's 2 mm/s
    assert ST.velocity < v["value"] <= 2 * ST.velocity * 1.001
    assert READING_SIGMAS * ST.sigma > 3 * ST.sigma


def test_the_twin_s_measured_bases_are_checked_as_measured() -> None:
    t, base = path(2 * ST.velocity, 1)
    meas = SimpleNamespace(scene=SCENE, samples=SimpleNamespace(t=t, base=base), phases=())
    tr = simulate_plan(meas, check_stage_limits="measured", target_pose=None, supports=None,
                       require_resting=False)
    ev = tr.events_of("stage_limit")
    assert ev and all(e.values["measured"] for e in ev)
    assert tr.outcome.cause == "stage_limit"
    slow = path(ST.velocity, 1)
    ok = simulate_plan(SimpleNamespace(scene=SCENE, samples=SimpleNamespace(
        t=slow[0], base=slow[1]), phases=()), check_stage_limits="measured",
        target_pose=None, require_resting=False)
    assert not ok.events_of("stage_limit")


def test_any_plan_is_checked_as_commanded_by_default() -> None:
    """Not only the planner's Plans: any plan-like's bases are commands unless said
    otherwise (bases 2x too fast, without noise)."""
    t, base = path(2 * ST.velocity, 2)
    clean = base - np.random.default_rng(2).normal(0.0, ST.sigma, base.shape)
    tr = simulate_plan(SimpleNamespace(scene=SCENE, samples=SimpleNamespace(t=t, base=clean),
                                       phases=()), target_pose=None, supports=None,
                       require_resting=False)
    (v,) = [e for e in tr.events_of("stage_limit") if e.values["quantity"] == "velocity"]
    assert (v.finger, v.values["axis"]) == (3, "y") and "measured" not in v.values
    # the first step over the limit, on the ramp: t_ramp_start + limit / acceleration
    assert v.t == pytest.approx(0.1 + ST.velocity / ST.acceleration, abs=0.006)
