"""The compiled time law (fast_timing.py) gives the numpy reference's bits
(timing_numpy.py): on every stretch the planner times for paper_220 (with and without
the fast plans' options, whose candidates `timing.durations` times) and on random paths of
straight and curved stretches, at one share, a share per stretch and one per stretch and
axis. numba is imported here, so that timing.stretch_times takes the compiled law (it does
in a process that has loaded numba). The law itself is tested against closed forms in
test_planning_timing.py."""

from __future__ import annotations

import dataclasses
import math
import sys

import numba  # noqa: F401  (timing.stretch_times: compiled)
import numpy as np
import pytest
from test_sim_sequences import paper220

import microdex.planning.timing as timing
from microdex import kernels
from microdex.model import StageLimits
from microdex.planning import fast_timing, plan, timing_numpy

LIMITS = StageLimits(velocity=1e-3, acceleration=9e-3)
OPTIONS = ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
           "blend_lift_and_place")


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_the_compiled_law_is_taken_once_numba_is_loaded(
        monkeypatch: pytest.MonkeyPatch) -> None:
    assert "numba" in sys.modules
    calls: list[int] = []
    compiled = fast_timing.stretch_times
    monkeypatch.setattr(kernels, "_loaded", {})
    monkeypatch.setattr(fast_timing, "stretch_times",
                        lambda q, *rest: calls.append(len(q)) or compiled(q, *rest))
    q, bounds = _random_path(np.random.default_rng(0), 3)
    timing.stretch_times(q, bounds, LIMITS)
    assert calls == [len(q)]


@pytest.mark.parametrize("options", [False, True])
def test_every_stretch_of_a_plan_is_timed_to_the_same_bits(
        monkeypatch: pytest.MonkeyPatch, options: bool) -> None:
    scene = paper220()
    task = dataclasses.replace(scene.task, rotation=math.radians(360),
                               **dict.fromkeys(OPTIONS, options))
    compiled = timing.stretch_times
    seen: list[bool] = []

    def both(q: np.ndarray, bounds: np.ndarray, limits: StageLimits,
             turning: float | np.ndarray = 1.0) -> np.ndarray:
        t = compiled(q, bounds, limits, turning)
        seen.append(_same_bits(t, timing_numpy.stretch_times(q, bounds, limits, turning)))
        return t

    monkeypatch.setattr(timing, "stretch_times", both)
    plan(scene, task)
    assert len(seen) >= (10 if options else 1)
    assert all(seen)


def _random_path(rng: np.random.Generator, stretches: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples (n, 6) of stretches between rest points: straight lines, arcs (a turning
    path: curved), arcs with an axis at rest, and stretches of two samples; the bounds."""
    pieces = [np.zeros((1, 6))]
    for _ in range(stretches):
        n = int(rng.integers(2, 60))
        s = np.sort(rng.random(n - 1))
        s[-1] = 1.0
        start = pieces[-1][-1]
        kind = rng.integers(3)
        if kind == 0:
            move = start + s[:, None] * rng.normal(0, 50e-6, 6)
        else:
            angle = rng.uniform(-2, 2) * s[:, None]
            radius = rng.uniform(10e-6, 200e-6, 6)
            move = start + radius * np.where(np.arange(6) % 2, np.sin(angle),
                                             1 - np.cos(angle))
            if kind == 2:
                move[:, 5] = start[5]  # an axis at rest
        pieces.append(move)
    counts = [len(p) for p in pieces[1:]]
    return np.concatenate(pieces), np.concatenate([[0], np.cumsum(counts)])


@pytest.mark.parametrize("seed", range(12))
def test_random_paths_are_timed_to_the_same_bits(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, bounds = _random_path(rng, int(rng.integers(1, 8)))
    stretches = len(bounds) - 1
    for turning in (1.0, rng.uniform(0.5, 1.2, stretches), rng.uniform(0.5, 1.2, (stretches, 6))):
        t = timing.stretch_times(q, bounds, LIMITS, turning)
        assert _same_bits(t, timing_numpy.stretch_times(q, bounds, LIMITS, turning))
        assert np.all(np.diff(t) >= 0)
