"""Failure events and input checks of the simulator: travel, supports, corners, bad input."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from test_sim_sequences import Sequence, paper220, smooth, to_world, two_finger_bases

import microdex
from microdex.errors import InputError
from microdex.mechanics.supports import support_templates, support_triangles
from microdex.model import Pose
from microdex.planning import plan
from microdex.sim import (
    EVENT_KINDS,
    Perturbation,
    simulate_bases,
    simulate_plan,
)
from microdex.sim.checks import (
    STAGE_CACHE,
    _cached_stage_limits,
    _rising_columns,
    segment_distance,
    stage_limit_events,
)

SCENE = paper220()
L = 220e-6
RD = 3.5e-6
K = 3 * SCENE.finger.young_modulus * (math.pi * RD**4 / 4) / SCENE.finger.length**3


def far() -> np.ndarray:
    p0 = SCENE.initial_pose
    return np.array([[p0.x - 400e-6, p0.y + 400e-6], [p0.x - 400e-6, p0.y],
                     [p0.x + 400e-6, p0.y]])


def test_free_fingers_leave_the_object_alone() -> None:
    seq = Sequence(far(), 1e-2)
    seq.move("wander", 1.0, {0: (-300e-6, 500e-6), 1: (-500e-6, 100e-6)})
    t, base = seq.arrays()
    tr = simulate_bases(t, base, SCENE, target_pose=SCENE.initial_pose)
    assert tr.events == ()
    assert tr.outcome.success
    assert np.all(tr.obj_pose == tr.obj_pose[0])
    assert np.all(tr.mode == "free") and np.all(tr.substrate == "stuck")
    assert np.array_equal(tr.tip, tr.base)
    assert np.all(np.isnan(tr.contact))


def test_travel_exceeded_at_the_first_sample_beyond_half_the_travel() -> None:
    travel = SCENE.stages.travel
    t = np.linspace(0, 20, 101)  # 0.54 mm/s: within the stages' speed
    base = np.repeat(far()[None], len(t), axis=0)
    base[:, 0, 0] += np.linspace(0, 0.6 * travel, len(t))
    tr = simulate_bases(t, base, SCENE)
    ev = tr.events_of("travel_exceeded")
    assert len(ev) == 1 and ev[0].finger == 1 and ev[0].values["axis"] == "x"
    first = t[np.argmax(np.abs(base[:, 0, 0] - base[0, 0, 0]) > travel / 2)]
    assert ev[0].t == first
    assert tr.outcome.cause == "travel_exceeded"


def test_finger_on_substrate_when_a_free_fibre_comes_within_its_radius() -> None:
    t = np.linspace(0, 1, 101)
    base = np.repeat(far()[None], len(t), axis=0)
    level = SCENE.substrate.level
    base[:, 2, 1] = np.linspace(level + 40e-6, level - 10e-6, len(t))  # finger 3 goes down
    tr = simulate_bases(t, base, SCENE)
    ev = tr.events_of("finger_on_substrate")
    assert len(ev) == 1 and ev[0].finger == 3
    j = int(np.argmax(base[:, 2, 1] - RD < level - 1e-9))  # its circle crosses y = level
    assert ev[0].t == t[j]
    assert ev[0].values["depth"] == pytest.approx(level - (base[j, 2, 1] - RD), abs=1e-12)
    assert tr.outcome.cause == "finger_on_substrate"


def test_support_collision_when_two_supports_overlap() -> None:
    square = np.array([[-20e-6, -20e-6], [20e-6, -20e-6], [20e-6, 20e-6], [-20e-6, 20e-6]])
    t = np.linspace(0, 1, 101)
    base = np.repeat(far()[None], len(t), axis=0)
    # finger 1 comes down onto finger 2's support (both squares 40 um wide)
    start, end = np.array([-400e-6, 400e-6]), np.array([-400e-6, 0.0 + 110e-6])
    base[:, 0] = start + np.linspace(0, 1, len(t))[:, None] * (end - start)
    tr = simulate_bases(t, base, SCENE, supports=[square, square, square])
    ev = tr.events_of("support_collision")
    assert len(ev) == 1 and (ev[0].finger, ev[0].values["other"]) == (1, 2)
    gap = base[:, 0, 1] - base[:, 1, 1]  # vertical distance of the two centres
    assert ev[0].t == t[np.argmax(gap < 40e-6)]
    assert simulate_bases(t, base, SCENE).events_of("support_collision") == []


def test_station_supports_are_triangles_at_the_bases() -> None:
    tri = support_templates(SCENE.station)
    assert len(tri) == 3
    for poly, d in zip(tri, SCENE.station.support_directions, strict=True):
        assert np.allclose(poly[0], 0)
        mid = (poly[1] + poly[2]) / 2
        assert np.allclose(mid, SCENE.station.support_length * np.array([np.cos(d), np.sin(d)]))


def test_corner_on_substrate_when_a_low_held_object_turns() -> None:
    """Lifted by 30 um only, a 220 um square turned by 45 deg digs a corner into the substrate."""
    lift = 30e-6
    p0 = SCENE.initial_pose
    half = L / 2 + RD
    eg, er = 450e-6 / K, 225e-6 / K
    seq = Sequence(far(), 5e-3)
    seq.move("approach", 0.5, {1: (p0.x - half - 2e-6, p0.y), 2: (p0.x + half + 2e-6, p0.y)})
    seq.move("grasp", 0.5, {1: (p0.x - half + eg, p0.y), 2: (p0.x + half - eg, p0.y)})
    seq.move("lift", 0.5, {1: (p0.x - half + eg, p0.y + lift),
                           2: (p0.x + half - eg, p0.y + lift)})
    centre = Pose(p0.x, p0.y + lift, 0.0)
    b1, b2 = two_finger_bases(L, RD, er, 0.0, 0.0, 0.0)
    seq.move("relax", 0.5, {1: to_world(centre, b1), 2: to_world(centre, b2)})
    now = seq.now

    def rot(u: float) -> np.ndarray:
        d = math.radians(45) * smooth(u)
        c1, c2 = two_finger_bases(L, RD, er, 0.0, 0.0, d)
        pose = Pose(centre.x, centre.y, d)
        out = now.copy()
        out[1], out[2] = to_world(pose, c1), to_world(pose, c2)
        return out

    seq.path("rotate", 1.0, rot)
    t, base = seq.arrays()
    tr = simulate_bases(t, base, SCENE)
    touch = tr.events_of("corner_contact")
    assert len(touch) == 1
    # the lowest corner, at L/sqrt(2) from the centre, reaches y = 0 when
    # centre_y - (L/sqrt(2)) cos(45 deg - theta) = 0
    th_hit = math.radians(45) - math.acos(centre.y / (L / math.sqrt(2)))
    j = np.argmin(np.abs(tr.t - touch[0].t))
    assert tr.obj_pose[j, 2] == pytest.approx(th_hit, abs=1e-4)
    # the fingers keep turning the object about its centre: the corner, stuck on the
    # substrate, cannot follow; pushed out of its cone it slides, which fails the touch
    ev = tr.events_of("corner_on_substrate")
    assert len(ev) == 1 and ev[0].t >= touch[0].t
    assert ev[0].values["reason"] == "slip"
    assert tr.outcome.cause == "corner_on_substrate"


def test_stage_limit_when_a_plan_is_faster_than_the_stages() -> None:
    """Issue 11, finding 6: the planner's plan is timed at the limits and trips nothing; the
    same bases 100x faster fail with `stage_limit`, speed first (the acceleration follows)."""
    p = plan(SCENE)
    ok = simulate_plan(p)
    assert not ok.events_of("stage_limit") and ok.outcome.success
    fast = simulate_plan(dataclasses.replace(
        p, samples=dataclasses.replace(p.samples, t=p.samples.t / 100)))
    ev = fast.events_of("stage_limit")
    assert fast.outcome.cause == "stage_limit"
    assert {e.values["quantity"] for e in ev} == {"velocity", "acceleration"}
    first = fast.outcome.failure
    assert first is not None and first.values["value"] > first.values["limit"]
    v = np.abs(np.diff(p.samples.base, axis=0)).max() / np.diff(p.samples.t / 100).min()
    assert v > 50 * SCENE.stages.velocity
    # one axis just over the speed limit: the event names it, at the step's start
    t = np.linspace(0, 1, 11)
    base = np.repeat(far()[None], len(t), axis=0)
    base[5:, 2, 1] += 1.02e-3 * 0.1 * np.arange(6)  # 1.02 mm/s from t = 0.5 s
    slow = simulate_bases(t, base, SCENE, check_stage_limits=True)
    assert not simulate_bases(t, base, SCENE).events_of("stage_limit")  # measured: unchecked
    (e,) = [x for x in slow.events_of("stage_limit") if x.values["quantity"] == "velocity"]
    assert (e.t, e.finger, e.values["axis"]) == (pytest.approx(0.5), 3, "y")
    assert e.values["value"] == pytest.approx(1.02e-3)


def test_fibre_collision_when_a_fibre_is_driven_onto_another() -> None:
    """Issue 11, finding 4: finger 2's base driven through finger 1's. Their supports touch
    only at their apexes (no support_collision), but the fibres pass through each other."""
    t = np.linspace(0.0, 2.0, 401)
    p0 = SCENE.initial_pose
    start = np.array([[p0.x + 400e-6, p0.y], [p0.x, p0.y], [p0.x - 600e-6, p0.y]])
    base = np.repeat(start[None], len(t), axis=0)
    b1 = base[0, 0].copy()
    base[:, 1, 0] = b1[0] - 100e-6 + 200e-6 * t / 2.0
    base[:, 1, 1] = b1[1]
    tr = simulate_bases(t, base, SCENE, target_pose=SCENE.initial_pose, supports="station")
    assert not tr.events_of("support_collision")
    (ev,) = tr.events_of("fibre_collision")
    assert (ev.finger, ev.values["other"]) == (1, 2)
    assert ev.t == pytest.approx((100e-6 - 2 * RD) / 200e-6 * 2.0, abs=0.006)  # 5 ms samples
    assert tr.outcome.cause == "fibre_collision"
    # the projected fibres are segments: apart, and crossing
    a0, a1 = np.array([[0.0, 0.0]]), np.array([[50e-6, 0.0]])
    assert segment_distance(a0, a1, np.array([[25e-6, 5e-6]]), np.array([[25e-6, 40e-6]]))[0] \
        == pytest.approx(5e-6)
    assert segment_distance(a0, a1, np.array([[25e-6, -5e-6]]), np.array([[25e-6, 40e-6]]))[0] \
        == 0.0


def test_event_kinds_are_the_documented_vocabulary() -> None:
    assert set(EVENT_KINDS) == {
        "slip_start", "slip_end", "contact_made", "contact_lost", "substrate_detach",
        "substrate_attach", "dropped", "overload", "over_bending", "support_collision",
        "corner_on_substrate", "travel_exceeded",  # the vocabulary, and ours:
        "finger_on_substrate", "stage_limit", "fibre_collision",
        "corner_contact", "corner_lift"}


@pytest.mark.parametrize("t, base, field", [
    (np.zeros((3, 1)), np.zeros((3, 3, 2)), "t"),
    (np.arange(3.0), np.zeros((3, 2, 2)), "base"),
    (np.arange(3.0), np.zeros((4, 3, 2)), "base"),
    (np.array([0.0, 1.0, 1.0]), np.zeros((3, 3, 2)), "t"),
    (np.array([0.0, np.nan, 2.0]), np.zeros((3, 3, 2)), "t"),
])
def test_bad_arrays_are_input_errors(t: np.ndarray, base: np.ndarray, field: str) -> None:
    with pytest.raises(InputError) as e:
        simulate_bases(t, base, SCENE)
    assert e.value.field == field


def test_nan_base_names_the_sample_and_finger() -> None:
    base = np.repeat(far()[None], 4, axis=0)
    base[2, 1, 0] = np.nan
    with pytest.raises(InputError) as e:
        simulate_bases(np.arange(4.0), base, SCENE)
    assert e.value.field == "base[2, 1]"


def test_bad_options_are_input_errors() -> None:
    t, base = np.arange(2.0), np.repeat(far()[None], 2, axis=0)
    with pytest.raises(InputError):
        simulate_bases(t, base, SCENE, position_tol=-1.0)
    with pytest.raises(InputError):
        simulate_bases(t, base, SCENE, supports="nope")
    with pytest.raises(InputError):
        simulate_bases(t, base, SCENE, supports=[np.zeros((2, 2))] * 3)
    with pytest.raises(InputError):
        Perturbation(base_offset=((0.0, 0.0),))  # type: ignore[arg-type]
    with pytest.raises(InputError):
        Perturbation(stage_noise=-1e-6)
    with pytest.raises(InputError):
        Perturbation(finger_pull_off=(1e-6, 2e-6))  # type: ignore[arg-type]


def test_one_support_triangle_for_planner_simulator_and_renderer() -> None:
    """Issue 11, finding 7: the planner put the far corners at L (1.956 mm high), the
    simulator and the renderer at L / cos(half-angle) (2.000 mm high). Issue 16: one
    definition, which planner, simulator, renderer, animation and twin import."""
    layout = SCENE.station
    bases = np.array([[1e-3, 0.0], [0.0, 2e-3], [-1e-3, -1e-3]])
    placed = support_triangles(layout, bases)
    for i, phi in enumerate(layout.support_directions):
        tri = support_templates(layout)[i]
        assert placed[i] == pytest.approx(tri + bases[i], abs=1e-15)
        assert tri[0] == pytest.approx([0.0, 0.0], abs=1e-15)  # apex at the base
        axis = np.array([math.cos(phi), math.sin(phi)])
        height = tri[1:] @ axis
        assert height == pytest.approx([layout.support_length] * 2, rel=1e-12)  # 2.000 mm
        width = np.hypot(*(tri[2] - tri[1]))
        assert width == pytest.approx(2 * layout.support_length
                                      * math.tan(layout.support_half_angle), rel=1e-12)
    src = Path(microdex.__file__).parent
    readers = sorted(p.relative_to(src).as_posix() for p in src.rglob("*.py")
                     if ".support_triangle(" in p.read_text(encoding="utf-8"))
    assert readers == ["mechanics/supports.py"]


@pytest.mark.parametrize("shape", [(40, 3), (9, 3, 2), (1, 4), (0, 3), (2, 1)])
def test_rising_edges_of_every_column_at_once(shape: tuple[int, ...]) -> None:
    """Each column's episodes start where a flag is set and the sample before was not
    (or at the first sample): counted plainly, sample by sample."""
    rng = np.random.default_rng(len(shape) * 100 + shape[0])
    for p in (0.0, 0.1, 0.5, 1.0):
        flag = rng.random(shape) < p
        cols = flag.reshape(shape[0], math.prod(shape[1:]))
        got = _rising_columns(flag)
        assert len(got) == cols.shape[1]
        for c in range(cols.shape[1]):
            want = [j for j in range(shape[0]) if cols[j, c] and (j == 0 or not cols[j - 1, c])]
            assert list(got[c]) == want


def test_stage_limits_of_a_run_cut_short_are_those_of_its_samples() -> None:
    """`upto` (a run stopped early) gives the events of the first samples alone, also when
    the arrays change between calls (the whole arrays' events are kept for the last)."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 60))
    walks = [np.cumsum(rng.normal(0.0, 1e-6, (60, 3, 2)), axis=0) for _ in range(2)]
    for _ in range(2):
        for base in walks:
            for upto in (0, 1, 2, 3, 10, 37, 59, 60):
                got = stage_limit_events(t, base, 1e-3, 2.0, upto=upto)
                assert got == stage_limit_events(t[:upto], base[:upto], 1e-3, 2.0)
            assert stage_limit_events(t, base, 1e-3, 2.0, upto=60)  # the limits are reached


def test_stage_limits_kept_for_a_few_trajectories_follow_their_arrays() -> None:
    """The kept events are those of the arrays as they are now: an array changed in place
    after a call gives its new events (the cache keeps copies, even where the change
    leaves the arrays' sum as it was), and no more than `STAGE_CACHE` trajectories are
    kept."""
    rng = np.random.default_rng(11)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 40))
    base = np.zeros((40, 3, 2))
    step = 2.0**-20  # m (about 1 µm): the sums below are exact
    base[20:, 1, 0] = step * np.arange(20)  # finger 2 moves at about 1 mm/s from sample 20
    base[30:, 1, 0] += 64 * step  # and jumps at sample 30
    got = stage_limit_events(t, base, 1e-3, 2.0, upto=40)
    assert got == stage_limit_events(t, base, 1e-3, 2.0) and got
    assert {e["finger"] for e in got} == {2}
    base[:, [1, 2]] = base[:, [2, 1]]  # now finger 3 moves so: the same sum
    got = stage_limit_events(t, base, 1e-3, 2.0, upto=40)
    assert got == stage_limit_events(t, base, 1e-3, 2.0) and got
    assert {e["finger"] for e in got} == {3}
    for k in range(2 * STAGE_CACHE):
        stage_limit_events(t, base + k * step, 1e-3, 2.0, upto=40)
    assert _cached_stage_limits.cache_info().currsize <= STAGE_CACHE
