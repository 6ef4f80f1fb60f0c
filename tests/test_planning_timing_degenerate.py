"""The time law's degenerate inputs answered alike on both paths (numpy where numba is not
loaded, compiled where it is: conftest `kernels_path`): a path of one sample takes no time,
and rest points that do not increase (a stretch of no step) are refused, where numpy's
reduceat would time the step before them as taking no time."""

from __future__ import annotations

import numpy as np
import pytest

from microdex.model import StageLimits
from microdex.planning import timing

LIMITS = StageLimits(velocity=1e-3, acceleration=9e-3)


def test_one_sample_takes_no_time(kernels_path: str) -> None:
    t = timing.stretch_times(np.zeros((1, 6)), np.array([0, 0]), LIMITS)
    assert t.tobytes() == np.zeros(1).tobytes()


def test_rest_points_that_do_not_increase_are_refused(kernels_path: str) -> None:
    q = np.array([[0.0, 0.0], [1e-4, 0.0], [2e-4, 1e-4]])
    with pytest.raises(ValueError, match="not increasing"):
        timing.stretch_times(q, np.array([0, 1, 1, 2]), LIMITS)

