"""The compiled kernels' copies of the numpy code's constants (numba freezes a global when
it compiles, so each kernel module keeps its own): each the same as the one it copies, so
that an edit of one without the other fails here rather than as a rare difference of bits."""

from __future__ import annotations

import numba  # noqa: F401  (the kernels' modules import it)

from microdex.mechanics import fast_supports, supports
from microdex.planning import curved, fast_timing, timing


def test_the_time_laws_constants_are_the_numpy_codes() -> None:
    assert fast_timing.STRAIGHT == timing.STRAIGHT
    assert fast_timing.ROUNDS == curved.ROUNDS
    assert fast_timing.TINY == curved.TINY
    assert fast_timing.SETTLED == curved.SETTLED


def test_the_support_pairs_are_the_numpy_codes() -> None:
    assert fast_supports.PAIRS == supports.PAIRS
