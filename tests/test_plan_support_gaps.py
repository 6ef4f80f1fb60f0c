"""The supports' separating-axis gaps (mechanics/supports.py), which decide the planner's
gait search and give the plan's "support clearance" check, are the same numbers as a
straightforward per-sample, per-pair, per-axis evaluation kept here: the vectorised form
may change how it is computed (issue 15), never a bit of what it gives: in numpy, and
compiled (mechanics/fast_supports.py) as a process that has loaded numba computes them."""

from __future__ import annotations

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex import kernels
from microdex.mechanics import fast_supports  # imports numba
from microdex.mechanics.geometry import outward_normals
from microdex.mechanics.supports import (
    PAIRS,
    least_support_gap,
    least_support_gaps,
    support_gaps,
)
from microdex.model import FINGER_COUNT

SCENE = paper220()


def _reference(base: np.ndarray) -> np.ndarray:
    """Gap of each pair at each sample: the largest, over both triangles' edge normals n,
    of the separation along n (d = offset of j from i along n) and along -n."""
    shapes = [np.array(SCENE.station.support_triangle(i), dtype=float)
              for i in range(FINGER_COUNT)]
    out = np.empty((len(base), len(PAIRS)))
    for p, (i, j) in enumerate(PAIRS):
        axes = np.vstack([outward_normals(shapes[i]), outward_normals(shapes[j])])
        on_i, on_j = shapes[i] @ axes.T, shapes[j] @ axes.T  # vertices' projections
        ij = on_j.min(axis=0) - on_i.max(axis=0)
        ji = on_i.min(axis=0) - on_j.max(axis=0)
        for k, b in enumerate(base):
            rx, ry = float(b[j, 0] - b[i, 0]), float(b[j, 1] - b[i, 1])
            best = -np.inf
            for (ax, ay), a, c in zip(axes.tolist(), ij.tolist(), ji.tolist(), strict=True):
                d = rx * ax + ry * ay
                best = max(best, d + a, c - d)
            out[k, p] = best
    return out


def test_support_gaps_are_the_per_sample_numbers_to_the_bit(kernels_path: str) -> None:
    rng = np.random.default_rng(15)
    centre = np.array([SCENE.initial_pose.x, SCENE.initial_pose.y])
    for n in (1, 2, 21, 164):
        # bases scattered over a few support sizes about the object: touching, overlapping
        # and apart
        base = centre + rng.normal(0.0, 400e-6, (n, FINGER_COUNT, 2))
        got = support_gaps(SCENE.station, base)
        want = _reference(base)
        assert got.shape == want.shape == (n, 3)
        assert got.tobytes() == want.tobytes()
        assert least_support_gap(SCENE.station, base) == want.min()  # the planner's number
        assert (got < 0).any() or n < 21  # some overlap: both branches are exercised


def test_the_least_gaps_of_several_sets_at_once_are_each_sets_own(kernels_path: str) -> None:
    """One pass over several segments' samples (the planner's clearance of a list of
    segments) gives each set's least gap of the per-sample numbers, to the bit."""
    rng = np.random.default_rng(16)
    centre = np.array([SCENE.initial_pose.x, SCENE.initial_pose.y])
    sets = [centre + rng.normal(0.0, 400e-6, (n, FINGER_COUNT, 2)) for n in (1, 164, 2, 21)]
    got = least_support_gaps(SCENE.station, sets)
    assert got == [float(_reference(b).min()) for b in sets]
    assert len(set(got)) == len(sets)  # each its own


def test_the_compiled_gaps_are_taken_once_numba_is_loaded(
        kernels_path: str, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    compiled = fast_supports.least_gaps
    monkeypatch.setattr(kernels, "_loaded", {})
    monkeypatch.setattr(fast_supports, "least_gaps", lambda base, projections: (
        calls.append(len(base)) or compiled(base, projections)))
    base = np.zeros((5, FINGER_COUNT, 2))
    least_support_gap(SCENE.station, base)
    assert calls == ([5] if kernels_path == "compiled" else [])
