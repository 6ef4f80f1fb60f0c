"""The planner's moves and clearances against closed forms and independent computations:
a grip at fixed contacts, (10a)/(10b) via (11); a hand-over's lead fibre and equilibrium,
(20); the free fibres of a free move; bases refused at the substrate stay refused."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.model import FINGER_COUNT
from microdex.planning.clearance import Clearance
from microdex.planning.grasp import grasp_direction, landing_contact, two_finger_bases
from microdex.planning.moves import (
    Geometry,
    Grip,
    State,
    compliant,
    compliant_moves,
    free_path,
    grasp_samples,
    linear_bases,
)
from microdex.planning.segments import Segment

SCENE = paper220()
G = Geometry.of(SCENE)


def _world(pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Object-frame points (n, 2) to the work frame at poses (n, 3), eq. (11), in floats."""
    out = []
    for (x, y, th), (px, py) in zip(pose.tolist(), p.tolist(), strict=True):
        c, s = math.cos(th), math.sin(th)
        out.append((c * px - s * py + x, s * px + c * py + y))
    return np.array(out)


def _grip_arrays(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros((n, FINGER_COUNT, 2)), np.full((n, FINGER_COUNT, 2), np.nan), \
        np.zeros((n, FINGER_COUNT, 2))


def test_a_grip_at_fixed_contacts_is_the_closed_form_at_every_sample() -> None:
    """Contacts given once (floats) as the planner's held, squeeze and lift moves give them:
    bases (10a)/(10b) turned and moved by (11), contacts on the edges, opposite forces of
    the fibre law along C1C2 (4); to the bit what the same contacts given per sample give."""
    n = 7
    pose = np.column_stack([np.linspace(0, 3e-5, n), np.linspace(1e-4, 2e-4, n),
                            np.linspace(-0.3, 1.2, n)])
    bending = np.linspace(-2e-6, 4e-6, n)  # the first samples short of the edges
    yl, yr = 2.5e-5, -1.5e-5
    grip = Grip(2, 0, yl, yr, 0.0)
    base, contact, force = _grip_arrays(n)
    grasp_samples(G, pose, grip, yl, yr, bending, base, contact, force)
    left, right = two_finger_bases(G.width, G.radius, np.full(n, yl), np.full(n, yr), bending)
    np.testing.assert_allclose(base[:, 2], _world(pose, left), rtol=0, atol=1e-18)
    np.testing.assert_allclose(base[:, 0], _world(pose, right), rtol=0, atol=1e-18)
    on = bending >= 0
    edge = np.column_stack([np.full(n, -G.width / 2), np.full(n, yl)])
    np.testing.assert_allclose(contact[on, 2], _world(pose, edge)[on], rtol=0, atol=1e-18)
    assert np.isnan(contact[~on][:, [0, 2]]).all() and np.isnan(contact[:, 1]).all()
    u = grasp_direction(G.width, yl, yr)
    mag = G.law.force(np.maximum(bending, 0.0))
    turned = _world(np.column_stack([np.zeros((n, 2)), pose[:, 2]]), mag[:, None] * u)
    np.testing.assert_allclose(force[:, 2], turned, rtol=1e-15, atol=1e-24)
    np.testing.assert_array_equal(force[:, 0], -force[:, 2])
    assert not force[:, 1].any()
    each = _grip_arrays(n)
    grasp_samples(G, pose, grip, np.full(n, yl), np.full(n, yr), bending, *each)
    for a, b in zip((base, contact, force), each, strict=True):
        assert a.tobytes() == b.tobytes()


def _hand_over() -> tuple[State, dict[int, tuple[int, float]], tuple[np.ndarray, np.ndarray]]:
    """Fingers 1 and 2 gripping a turned, lifted object, finger 3 pushed onto the left edge
    from a micrometre short of it to three past it."""
    c = Clearance(SCENE)
    pose = np.array([1e-5, 1.3e-4, 0.4])
    refs = {0: (-1, 2e-5), 1: (1, 1e-5), 2: (-1, -4e-5)}
    eps = 2e-6
    start = np.array([c.edge_base(pose, True, 2e-5, 1e-5, eps),
                      c.edge_base(pose, False, 1e-5, 2e-5, eps),
                      c.edge_base(pose, True, -4e-5, 1e-5, -1e-6)])
    state = State(pose, start, None)
    return state, refs, linear_bases(state, {2: c.edge_base(pose, True, -4e-5, 1e-5, 3e-6)})


@pytest.mark.parametrize("law", ["linear", "elastica"])
@pytest.mark.parametrize("bending", [3.5e-6, -1e-6])
def test_a_grip_held_at_rest_through_a_free_move_is_its_grasp_to_the_bit(
        law: str, bending: float) -> None:
    """A free move from a state whose grip is not yet at rest (no `hold`) writes the grip at
    the state's pose into every sample: bit for bit what `grasp_samples` of that one pose
    gives (the vector path, itself the closed form above); short of the edges, no contact."""
    scene = dataclasses.replace(SCENE, model=dataclasses.replace(SCENE.model, fibre=law))
    g = Geometry.of(scene)
    pose = np.array([3.1e-5, 1.7e-4, 0.83])
    grip = Grip(1, 2, 2.25e-5, -1.25e-5, bending)
    start = np.array([[4e-4, 3e-4], [-1e-4, 1e-4], [1e-4, 1e-4]])
    seg, _ = free_path(g, "regrasp", State(pose, start, grip), 0, np.array([[5e-4, 2e-4]]))
    base, contact, force = (start[None].copy(), np.full((1, FINGER_COUNT, 2), np.nan),
                            np.zeros((1, FINGER_COUNT, 2)))
    grasp_samples(g, pose[None], grip, grip.y_left, grip.y_right, np.array([bending]), base,
                  contact, force)
    for i in (1, 2):
        for got, want in ((seg.base, base), (seg.contact, contact), (seg.force, force)):
            np.testing.assert_array_equal(got[:, i], np.broadcast_to(want[0, i], (len(seg.s), 2)))
    assert np.isnan(seg.contact[:, 1:]).all() == (bending < 0)
    assert seg.fingers == (() if bending < 0 else (2, 3))
    assert (seg.force[:, 1] != 0).all() == (bending > 0)


def test_the_lead_fibre_touches_once_its_base_is_past_its_tip() -> None:
    """The lead fibre is in contact exactly at the samples where its base has passed its
    tip's position at rest on the edge (along the edge's inward normal), computed here from
    the object-frame tip in floats."""
    state, refs, bases = _hand_over()
    seg = compliant(G, "regrasp", state, refs, bases, lead=2, detaching=False)
    th = float(state.pose[2])
    tip = _world(state.pose[None], np.array([[-G.width / 2 - G.radius, -4e-5]]))[0]
    inward = np.array([math.cos(th), math.sin(th)])  # the left edge's outward normal is -x
    past = (bases[1][:, 2] - tip) @ inward > 0
    assert past.any() and not past.all()
    np.testing.assert_array_equal(np.isfinite(seg.contact[:, 2, 0]), past)
    assert np.isfinite(seg.contact[:, :2]).all()
    assert not seg.force[~past, 2].any()


def test_a_hand_over_keeps_the_object_in_equilibrium() -> None:
    """The springs' forces on the object balance, and their torques about its centre, at
    every sample (eq. (20) is linearised: to second order in its small motion)."""
    state, refs, bases = _hand_over()
    seg = compliant(G, "regrasp", state, refs, bases, lead=2, detaching=False)
    scale = np.abs(seg.force).max()
    assert np.abs(seg.force.sum(axis=1)).max() < 1e-3 * scale
    arm = np.nan_to_num(seg.contact - seg.pose[:, None, :2])
    torque = (arm[..., 0] * seg.force[..., 1] - arm[..., 1] * seg.force[..., 0]).sum(axis=1)
    assert np.abs(torque).max() < 1e-3 * scale * G.width
    assert np.abs(seg.pose[:, :2] - state.pose[:2]).max() > 0  # the object did move


def test_a_hand_over_s_moves_at_once_are_each_move_alone_to_the_bit() -> None:
    """The equilibria of several moves on the same contacts in one pass (the planner's
    landing then unloading) are those of each move alone: poses, contacts, forces, the
    fibres in contact, the one pulled off; with the lead fibre off at some samples of the
    landing and of the unloading, and on at every sample of a further push."""
    state, refs, land = _hand_over()
    c = Clearance(SCENE)
    pose = state.pose
    # the later moves from where the landing left the object: rest values of their own
    landed = compliant(G, "regrasp", state, refs, land, lead=2, detaching=False).pose[-1]
    mid = State(landed.copy(), land[1][-1].copy(), None)
    assert (landed != pose).all()
    push = linear_bases(mid, {2: c.edge_base(pose, True, -4e-5, 1e-5, 5e-6)})
    off = linear_bases(mid, {0: c.edge_base(pose, True, 2e-5, 1e-5, -1e-6)})
    moves = [(state, land, 2, False), (mid, push, 2, False), (mid, off, 0, True)]
    together = compliant_moves(G, "regrasp", refs, moves)
    alone = [compliant(G, "regrasp", st, refs, b, lead=lead, detaching=d)
             for st, b, lead, d in moves]
    for got, want in zip(together, alone, strict=True):
        for key in ("s", "pose", "base", "contact", "force"):
            assert getattr(got, key).tobytes() == getattr(want, key).tobytes(), key
        assert (got.fingers, got.detaching) == (want.fingers, want.detaching)
    on = [np.isfinite(seg.contact[:, lead, 0]) for seg, (_, _, lead, _) in zip(
        together, moves, strict=True)]
    assert not on[0].all() and on[0].any() and on[1].all() and not on[2].all()
    assert together[2].detaching == (1,)


def _free_move(c: Clearance, free_x: float, grip_on: bool = True) -> Segment:
    """Three samples of the object still; fingers 1 and 2 gripping its side edges (their
    bases within a fibre radius of the edges), finger 3 free at x = free_x."""
    pose = np.array([0.0, 1.2e-4, 0.0])
    n = 3
    base = np.zeros((n, FINGER_COUNT, 2))
    contact = np.full((n, FINGER_COUNT, 2), np.nan)
    for i, side in ((0, -1), (1, 1)):
        base[:, i] = (side * (G.width / 2 + 0.5 * G.radius), pose[1])
        if grip_on:
            contact[:, i] = (side * G.width / 2, pose[1])
    base[:, 2, 0] = np.linspace(free_x, free_x + 1e-6, n)
    base[:, 2, 1] = pose[1]
    return Segment("regrasp", np.linspace(0, 1, n), np.repeat(pose[None], n, 0), base,
                   contact, np.zeros((n, FINGER_COUNT, 2)), (1, 2) if grip_on else ())


def test_only_the_free_fibres_of_a_free_move_must_miss_the_object(kernels_path: str) -> None:
    c = Clearance(SCENE)
    away = G.width / 2 + 5 * G.radius
    assert c.misses_object(_free_move(c, -away))  # the gripping fibres, at the edges, pass
    assert not c.misses_object(_free_move(c, 0.0))  # a free fibre through the object
    assert not c.misses_object(_free_move(c, -away, grip_on=False))  # then at the edges


def test_the_compiled_clearance_of_free_fibres_is_numpys_number() -> None:
    """fast_clearance.least_clearance (misses_object where numba is loaded): for each base
    the distance out of the edge it is farthest out of, the least over the bases, as numpy
    computes it from the edges' normals and offsets; NaN for a NaN base."""
    from microdex.planning.fast_clearance import least_clearance

    c = Clearance(SCENE)
    rng = np.random.default_rng(7)
    pose = np.array([SCENE.initial_pose.x, SCENE.initial_pose.y, 0.4])
    nx, ny, offset, edges = c._edges(pose)
    for free in ([2], [0, 2], [0, 1, 2]):
        base = pose[:2] + rng.normal(0.0, 150e-6, (40, FINGER_COUNT, 2))
        rows = base[:, free].reshape(-1, 2)
        want = float((nx * rows[:, 0] + ny * rows[:, 1] - offset).max(axis=0).min())
        assert least_clearance(base, np.array(free), edges) == want
        base[3, free[-1], 0] = np.nan
        assert math.isnan(least_clearance(base, np.array(free), edges))


def test_bases_refused_at_the_substrate_are_refused_in_their_segment() -> None:
    """`clear` skips the substrate test only for bases `bases_clear` passed."""
    c = Clearance(SCENE)
    seg = _free_move(c, -(G.width / 2 + 5 * G.radius))
    seg.base[:, 2, 1] = c.g.level + 0.5 * c.g.radius  # the free fibre dips into the substrate
    assert not c.bases_clear(seg.base)
    assert not c.clear([seg])
    ok = _free_move(c, -(G.width / 2 + 5 * G.radius))
    assert c.bases_clear(ok.base) and c.clear([ok])


def test_a_landing_contact_from_numpy_numbers_is_the_one_from_floats() -> None:
    """(12): the free fibre aims at y_partner -/+ R_d dtheta and lands at least min_gap
    from the replaced contact on the chosen side; numpy numbers (a measured held state,
    planning/held.py) give the same as floats."""
    r, dth, gap = 3.5e-6, math.pi / 2, 12e-6
    for partner, replaced, on_left, far in ((1e-5, -2e-5, True, False),
                                            (1e-5, 0.5e-5, True, False),
                                            (-3e-5, 2e-5, False, True)):
        ideal = partner - r * dth if on_left else partner + r * dth
        got = landing_contact(partner, replaced, r, dth, on_left, gap, far)
        assert got == landing_contact(np.float64(partner), np.float64(replaced), r, dth,
                                      on_left, gap, far)
        side = 1.0 if (ideal >= replaced) != far else -1.0
        if abs(ideal - replaced) >= gap and (ideal - replaced) * side > 0:
            assert got == ideal
        else:
            assert got == replaced + side * gap
