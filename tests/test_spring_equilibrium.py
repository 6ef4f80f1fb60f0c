"""The held object's small motion under sticking springs, eq. (20) (grasp.spring_equilibrium),
with some fibres touching at some samples only (the hand-over's lead fibre, moves.compliant)."""

from __future__ import annotations

import numpy as np

from microdex.planning.grasp import spring_equilibrium

K = 113.0  # N/m, about paper_220's fibre


def test_equal_offsets_carry_the_object_unturned() -> None:
    """Every touching base offset by the same d from its tip: the object follows by d and
    does not turn (the springs then relax), whatever an off fibre's base does."""
    tip = np.array([[[-1.1e-4, 2e-5], [1.1e-4, -1e-5], [0.0, 1.2e-4]]])
    contact = tip + np.array([[[3.5e-6, 0.0], [-3.5e-6, 0.0], [0.0, -3.5e-6]]])
    d = np.array([3e-7, -2e-7])
    base = np.repeat(tip + d, 3, axis=0)
    base[1, 2] += [5e-6, -4e-6]  # finger 3 is off at sample 1: its base goes anywhere
    base[2, 0] -= [2e-6, 0.0]  # and finger 1 at sample 2
    on = np.array([[True, True, True], [True, True, False], [False, True, True]])
    p = spring_equilibrium(base, tip, contact, np.array([[1e-6, -2e-6]]), K, on)
    np.testing.assert_allclose(p[:, :2], np.broadcast_to(d, (3, 2)), rtol=1e-9)
    assert np.abs(p[:, 2]).max() < 1e-12


def test_a_fibre_off_is_the_others_alone_bit_for_bit() -> None:
    """Where a fibre is off, the equilibrium is that of the touching fibres alone, to the
    bit (the planner's plans must not change: tests/test_plan_identity.py); where all touch,
    that of all of them."""
    rng = np.random.default_rng(7)
    for k in (2, 3):
        tip = rng.normal(size=(1, k, 2)) * 1e-4
        contact = tip + rng.normal(size=(1, k, 2)) * 1e-6
        centre = rng.normal(size=(1, 2)) * 1e-5
        base = tip + rng.normal(size=(40, k, 2)) * 1e-6
        for off in range(k):
            on = np.ones((40, k), dtype=bool)
            on[::3, off] = False
            got = spring_equilibrium(base, tip, contact, centre, K, on)
            keep = [j for j in range(k) if j != off]
            alone = spring_equilibrium(base[::3][:, keep], tip[:, keep], contact[:, keep],
                                       centre, K)
            every = spring_equilibrium(base, tip, contact, centre, K)
            np.testing.assert_array_equal(got[::3], alone)
            np.testing.assert_array_equal(got[on.all(axis=1)], every[on.all(axis=1)])
            assert not np.array_equal(alone, every[::3])  # the off fibre did matter
