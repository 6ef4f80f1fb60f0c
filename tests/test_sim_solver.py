"""The solver's analytic Jacobian against finite differences, for every kind of unknown and
both fibre laws (the elastica's tangent stiffness included)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sim_sequences import paper220

from microdex.model import ModelOptions
from microdex.sim.geometry import SimGeometry, geometry_of
from microdex.sim.solver import _eval_stick3, evaluate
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
def test_fast_path_equals_general_path(th: float, x: float, y: float, g: SimGeometry) -> None:
    modes = modes_for(LIFTED, (STICK, STICK, STICK))
    base = [0.0, 250e-6, -120e-6, 120e-6, 120e-6, 110e-6]
    s1, r1, j1 = evaluate(g, modes, base, x, y, th, [], True)
    s2, r2, j2 = _eval_stick3(g, modes, base, x, y, th, True)
    assert r2 == pytest.approx(r1, rel=1e-12, abs=1e-20)
    assert np.asarray(j2) == pytest.approx(np.asarray(j1), rel=1e-12, abs=1e-12)
    assert s2.fx == pytest.approx(s1.fx)
    assert list(s2.N) == pytest.approx(list(s1.N))
    assert math.isfinite(s2.T[0])
