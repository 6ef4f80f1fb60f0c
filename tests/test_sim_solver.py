"""The solver's analytic Jacobian against finite differences, for every kind of unknown and
both fibre laws (the elastica's tangent stiffness included)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sim_sequences import paper220

from microdex.model import ModelOptions
from microdex.sim.fast import _residual
from microdex.sim.fast_solve import _evaluate, arrays, finger_rows, spring
from microdex.sim.geometry import SimGeometry, geometry_of
from microdex.sim.record import N_QUANTITIES
from microdex.sim.solver import evaluate
from microdex.sim.state import LIFTED, SLIDING, SLIP, STICK, STUCK, FingerMode, Modes

G = geometry_of(paper220())
G_ELASTICA = geometry_of(dataclasses.replace(paper220(), model=ModelOptions("elastica")))
L = 220e-6


def modes_for(sub: int, kinds: tuple[int, int, int]) -> Modes:
    # finger 1 on the top edge, 2 on the left, 3 on the right (edges 2, 3, 1)
    edges = (2, 3, 1)
    fms = tuple(FingerMode(k, e, 100e-6 + 7e-6 * i, 0.1, 1.0 if i % 2 else -1.0)
                if k != 0 else FingerMode() for i, (k, e) in enumerate(zip(kinds, edges,
                                                                            strict=True)))
    return Modes(fms, sub, -1.0, 1e-6, 120e-6, 0.05, 0)


@settings(max_examples=30, deadline=None)
@given(sub=st.sampled_from([LIFTED, SLIDING, STUCK]),
       kinds=st.tuples(*[st.sampled_from([0, STICK, SLIP])] * 3),
       th=st.floats(-0.5, 0.5), jitter=st.lists(st.floats(-20e-6, 20e-6), min_size=6,
                                                max_size=6),
       g=st.sampled_from([G, G_ELASTICA]))
def test_jacobian_matches_finite_differences(sub: int, kinds: tuple[int, int, int], th: float,
                                             jitter: list[float], g: SimGeometry) -> None:
    modes = modes_for(sub, kinds)
    base = [0.0, 250e-6, -120e-6, 120e-6, 120e-6, 110e-6]
    base = [b + j for b, j in zip(base, jitter, strict=True)]
    slip = [i for i, k in enumerate(kinds) if k == SLIP]
    npose = 3 if sub == LIFTED else (1 if sub == SLIDING else 0)
    z0 = [2e-6, 118e-6, th][:npose] + [90e-6 + 5e-6 * i for i in slip]
    if not z0:
        return

    def res(z: list[float]) -> np.ndarray:
        x, y, t = modes.ax, modes.ay, modes.ath
        if npose == 3:
            x, y, t = z[0], z[1], z[2]
        elif npose == 1:
            x = z[0]
        _, r, _ = evaluate(g, modes, base, x, y, t, list(z[npose:]), False)
        return np.asarray(r)

    x, y, t = modes.ax, modes.ay, modes.ath
    if npose == 3:
        x, y, t = z0[0], z0[1], z0[2]
    elif npose == 1:
        x = z0[0]
    _, r0, jm = evaluate(g, modes, base, x, y, t, list(z0[npose:]), True)
    if not r0:
        return
    jac = np.asarray(jm)
    for col in range(len(z0)):
        h = 1e-9 if not (npose == 3 and col == 2) else 1e-7
        zp, zm = list(z0), list(z0)
        zp[col] += h
        zm[col] -= h
        fd = (res(zp) - res(zm)) / (2 * h)
        if npose == 3 and col == 2:
            fd = fd / G.lref  # the angle column is scaled by the circumradius
        assert jac[:, col] == pytest.approx(fd, rel=1e-5, abs=1e-9 * G.k)


@settings(max_examples=20, deadline=None)
@given(th=st.floats(-1.0, 1.0), x=st.floats(-10e-6, 10e-6), y=st.floats(100e-6, 140e-6),
       g=st.sampled_from([G, G_ELASTICA]))
def test_compiled_stick_evaluation_equals_evaluate(th: float, x: float, y: float,
                                                   g: SimGeometry) -> None:
    """The compiled residual of a sticking grasp (`fast._residual`, both fibre laws, its sums
    in another order) is `evaluate`'s to rounding."""
    modes = modes_for(LIFTED, (STICK, STICK, STICK))
    base = [0.0, 250e-6, -120e-6, 120e-6, 120e-6, 110e-6]
    s1, r1, j1 = evaluate(g, modes, base, x, y, th, [], True)
    poly, _, consts = arrays(g)
    out = np.empty(3 + N_QUANTITIES * 3)
    r0, r1_, r2, a, b, c, e, f, i = _residual(poly, consts, finger_rows(modes), np.array(base),
                                              x, y, th, out, True)
    assert [r0, r1_, r2] == pytest.approx(r1, rel=1e-12, abs=1e-20)
    assert np.array([[a, b, c], [b, e, f], [c, f, i]]) == pytest.approx(np.array(j1), rel=1e-12,
                                                                        abs=1e-12)
    assert list(out[6:9]) == list(s1.fx) and list(out[24:27]) == list(s1.N)


@settings(max_examples=30, deadline=None)
@given(sub=st.sampled_from([LIFTED, SLIDING, STUCK]),
       kinds=st.tuples(*[st.sampled_from([STICK, SLIP])] * 3),
       th=st.floats(-0.5, 0.5), g=st.sampled_from([G, G_ELASTICA]))
def test_compiled_general_evaluation_equals_evaluate(sub: int, kinds: tuple[int, int, int],
                                                     th: float, g: SimGeometry) -> None:
    """The compiled general evaluation (`fast_solve._evaluate`, both fibre laws, every kind of
    unknown) gives `evaluate`'s residuals and Jacobian bit for bit."""
    modes = modes_for(sub, kinds)
    base = [0.0, 250e-6, -120e-6, 120e-6, 120e-6, 110e-6]
    s_slip = [100e-6 + 3e-6 * i for i, k in enumerate(kinds) if k == SLIP]
    _, res, jm = evaluate(g, modes, base, 1e-6, 120e-6, th, s_slip, True)
    poly, pull_off, consts = arrays(g)
    out, r, j = np.empty(3 + N_QUANTITIES * 3), np.empty(6), np.zeros((6, 6))
    n = _evaluate(poly, pull_off, consts, finger_rows(modes), sub, modes.sigma_s, g.mu_s,
                  g.sub_pull_off(modes.sub_edge) if sub == SLIDING else 0.0, np.array(base),
                  1e-6, 120e-6, th, np.array(s_slip), True, out, r, j)
    assert n == len(res)
    assert list(r[:n]) == res
    assert j[:n, :n].tolist() == jm


@pytest.mark.parametrize("g", [G, G_ELASTICA], ids=["linear", "elastica"])
def test_compiled_spring_is_the_laws_spring_beyond_its_table_too(g: SimGeometry) -> None:
    """`fast_solve.spring` gives `FibreLaw.spring`'s force and tangent stiffness bit for bit
    from no bending to 1.2 H, past the elastica table's last piece (|d| = 0.81 H), where
    both go on along its last tangent; the grasps of the tests above bend 20 um at most."""
    _, _, consts = arrays(g)
    h = g.law.length
    for size in np.linspace(0.0, 1.2 * h, 241):
        for angle in (0.3, 2.0, -1.1):
            d = (size * np.cos(angle), size * np.sin(angle))
            assert spring(consts, *d) == g.law.spring(*d), (size / h, angle)
