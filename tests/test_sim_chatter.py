"""Issue 11, finding 8: random 20 um base walks on paper_220 used to end `unresolved` (38 of
200): a tip slipping onto a corner found its slip equilibrium on the vertex behind it (the
unstable branch once N > k R_d - mu T) and the modes cycled edge -> vertex -> edge at one
instant. The tip now snaps round the corner (`sim/corner_snap.py`). Checked here: no walk is
left unresolved, and every recorded state keeps f = k (B - F), the cones with adhesion and
equilibrium (`check_invariants`, written independently of the simulator)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import test_sim_paper220 as ref
from numpy.typing import NDArray
from test_sim_sequences import paper220

from microdex.mechanics.contact import CORNER_WIDTH
from microdex.sim import Perturbation, simulate_bases

SCENE = paper220()
WALKS = 100  # seeds 0..99: 19 of them ended unresolved before the fix


def walk(seed: int) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Times, bases (n, 3, 2) and finger pull-off of one random 20 um walk around the object
    resting on the substrate (the distribution of test_sim_fuzz at scale 20 um)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 81))
    squeeze, pull = rng.uniform(0, 3), rng.uniform(0, 50e-6)
    start = np.array([[0, 400e-6], [-150e-6, 110e-6], [150e-6, 110e-6]])
    start = start + rng.normal(0, 20e-6, (3, 2))
    drift = squeeze * np.array([[0, -3e-6], [4e-6, 1e-6], [-4e-6, 1e-6]])
    base = start + np.cumsum(rng.normal(0, 20e-6, (n, 3, 2)) + drift, axis=0)
    return np.arange(n) * 0.01, base, pull


@pytest.fixture(scope="module")
def traces() -> list[tuple[float, object]]:
    out = []
    for seed in range(WALKS):
        t, base, pull = walk(seed)
        out.append((pull, simulate_bases(t, base, SCENE,
                                         perturb=Perturbation(finger_pull_off=pull))))
    return out


def test_random_walks_end_resolved(traces: list) -> None:
    unresolved = [seed for seed, (_, tr) in enumerate(traces) if tr.unresolved]
    assert unresolved == []


def test_resolved_states_keep_the_invariants(traces: list) -> None:
    saved = ref.A_FO
    try:
        for pull, tr in traces:
            ref.A_FO = pull
            ref.check_invariants(tr)
            for e in tr.events_of("contact_lost"):  # let go by the pull-off, not pressing
                if e.values["reason"] != "snap":  # (the mode search's last resort)
                    assert e.values["normal"] <= -pull + 1e-12
    finally:
        ref.A_FO = saved


def test_states_on_a_corner_balance_on_it(traces: list) -> None:
    """Since the merge of issue 12 a walk may tip the square onto a corner, a support with
    friction mu_s and pull-off A_c = f_ad h w_c. Checked from the recorded forces, contacts
    and pose alone: the lowest vertex lies on the substrate, the fingers' moment about it
    vanishes (the massless square turns on it), and its reaction R = -sum f lies in the cone
    R_y >= -A_c, |R_x| <= mu_s (R_y + A_c), on its boundary while the corner slides. The
    force tolerance is the simulator's on a sum of forces, 1e-9 k r_circ + 1e-6 sum |f|.
    Failed after the merge: a corner pushed out of its cone whose slide is unstable cycled
    stuck -> sliding at one instant and was left out of its cone; it now slides on at once
    (`corner.slide_snap`: slip_start and its end at the same instant, exercised here)."""
    mu_s, level = SCENE.substrate.friction, SCENE.substrate.level
    a_c = SCENE.substrate.adhesion * SCENE.body.thickness * CORNER_WIDTH
    half = ref.L / 2
    square = half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    seen = snaps = 0
    for _, tr in traces:
        ev = tr.events
        snaps += sum(1 for e, nxt in itertools.pairwise(ev)
                     if e.kind == "slip_start" and e.values.get("contact") == "corner"
                     and nxt.t == e.t and nxt.kind in ("corner_on_substrate", "slip_end",
                                                       "corner_lift"))
        for j in np.flatnonzero(np.isin(tr.substrate, ("corner", "corner_sliding"))):
            x, y, th = tr.obj_pose[j]
            c, s = math.cos(th), math.sin(th)
            world = square @ np.array([[c, s], [-s, c]]) + (x, y)
            v = world[np.argmin(world[:, 1])]
            assert v[1] == pytest.approx(level, abs=1e-12)
            on = tr.mode[j] != "free"
            f, r = tr.force[j][on], tr.contact[j][on] - v
            scale = 1e-9 * ref.K * math.sqrt(2) * half + 1e-6 * np.abs(f).sum()
            assert abs((r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum()) <= scale * half
            rx, ry = -f.sum(axis=0)
            assert ry >= -a_c - scale
            if tr.substrate[j] == "corner":
                assert abs(rx) <= mu_s * (ry + a_c) + scale
            else:
                assert abs(rx) == pytest.approx(mu_s * (ry + a_c), abs=scale)
            seen += 1
    assert seen > 100 and snaps > 0


def test_walks_reach_corners(traces: list) -> None:
    """The walks exercise what was broken: tips resting on a vertex with a normal force
    above k R_d - mu T, where slipping round the vertex is unstable (computed here from the
    recorded forces and tips)."""
    k, rd, mu, half = ref.K, SCENE.finger.radius, ref.MU, ref.L / 2
    hits = 0
    for _, tr in traces:
        for j in range(len(tr.t)):
            x, y, th = tr.obj_pose[j]
            c, s = math.cos(th), math.sin(th)
            for i in np.flatnonzero(tr.mode[j] != "free"):
                p = tr.contact[j, i] - (x, y)
                q = (c * p[0] + s * p[1], -s * p[0] + c * p[1])
                if abs(abs(q[0]) - half) > 1e-12 or abs(abs(q[1]) - half) > 1e-12:
                    continue  # not on a corner
                nw = (tr.tip[j, i] - tr.contact[j, i]) / rd
                f = tr.force[j, i]
                n_, t_ = -f @ nw, f @ np.array([-nw[1], nw[0]])
                hits += n_ > k * rd - mu * abs(t_)
    assert hits > 0


def test_a_fibre_dragged_over_a_corner_goes_round_it() -> None:
    """A fibre pressing 100 uN (> k R_d = 31.7 uN) on the top face of the resting square,
    its base dragged in +x over the top-right corner. Closed form at the corner (base B
    fixed, tip at V + R_d n(phi), f = k (B - tip)): |T| > mu (N + A_fo) for every phi of the
    vertex's cone, so the tip cannot stop on the corner: it goes round onto the right face
    and slides down it at the friction limit until the pull-off lets go (N = -A_fo). Before
    the corner snap the modes cycled at the corner and the mode search dropped the contact
    while it still pressed 100 uN."""
    k, mu, a, rd = ref.K, ref.MU, ref.A_FO, SCENE.finger.radius
    top, n0 = 220e-6, 100e-6
    xs = np.concatenate([np.linspace(-60e-6, 60e-6, 50), np.arange(60e-6, 160e-6, 0.02e-6)])
    base = np.zeros((20 + len(xs), 3, 2))
    base[:, 1], base[:, 2] = (-1.2e-3, 0.6e-3), (1.2e-3, 0.6e-3)  # far from the object
    base[:20, 0, 1] = np.linspace(top + 30e-6, top + rd - n0 / k, 20)  # press down
    base[20:, 0] = np.stack([xs, np.full_like(xs, top + rd - n0 / k)], axis=1)
    tr = simulate_bases(np.arange(len(base)) * 0.01, base, SCENE, supports=None)
    assert tr.unresolved == ()
    lost = tr.events_of("contact_lost")
    assert lost and all(e.values["normal"] <= -a + 1e-9 for e in lost)
    corner = np.array([110e-6, 220e-6])
    (j,) = [j for j in range(len(tr.t)) if tr.mode[j][0] != "free"
            and np.allclose(tr.contact[j, 0], corner, atol=1e-12)]
    b = tr.base[j, 0]
    for phi in np.linspace(0, math.pi / 2, 901):  # from the right face's normal to the top's
        n = np.array([math.cos(phi), math.sin(phi)])
        f = k * (b - corner - rd * n)
        normal, tang = -f @ n, f @ np.array([-n[1], n[0]])
        if phi < math.pi / 2:
            assert abs(tang) > mu * (normal + a)
        else:  # where it arrived: at the limit, still sliding along the top face
            assert abs(tang) == pytest.approx(mu * (normal + a), rel=1e-6)
    nxt = tr.contact[j + 1, 0]
    assert nxt[0] == pytest.approx(110e-6, abs=1e-12) and nxt[1] < 220e-6  # the right face
    assert tr.mode[j + 1][0] == "slip"
    f = tr.force[j + 1, 0]
    assert abs(f[1]) == pytest.approx(mu * (-f[0] + a), rel=1e-9)  # n = +x, t = +y
    ref.check_invariants(tr)
