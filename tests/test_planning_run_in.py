"""The squeeze that begins moving (planning/run_in.py) and the last stroke run into the place
(blend.py's `settled` turn), both of `[task] blend_lift_and_place`: judged on the assembled
plan's samples by plain geometry and kinematics here (finite differences, the object's
polygon, closed-form rest-to-rest times), and the time law's rest rule on made-up pieces."""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np
import pytest
from test_planning_blend import between, polygon_gaps
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.planning import plan
from microdex.planning.plan import Plan
from microdex.planning.segments import Segment
from microdex.planning.timing import TRACKING_SHARE, rest_points

CASES = [("paper_220um", 180), ("paper_220um", 720), ("su8_400um", 180)]
FOUR = ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
        "blend_lift_and_place")


@lru_cache(maxsize=8)
def planned(name: str, degrees: int, four: bool = True) -> Plan:
    scene = load_scene(EXAMPLES / f"{name}.toml")
    options = dict.fromkeys(FOUR if four else ("blend_lift_and_place",), True)
    return plan(scene, dataclasses.replace(scene.task, rotation=math.radians(degrees),
                                           **options))


def first_sample(p: Plan, name: str, which: int = 0) -> int:
    ph = [ph for ph in p.phases if ph.name == name][which]
    return int(np.searchsorted(p.samples.t, ph.t_start - 1e-12))


def velocities(p: Plan) -> np.ndarray:
    """Finite-difference velocity of every base over each step (n - 1, 3, 2)."""
    return np.diff(p.samples.base, axis=0) / np.diff(p.samples.t)[:, None, None]


def run_in_leg(p: Plan) -> tuple[list[int], int, int]:
    """The grasping pair (finger indices), and the first and last sample of the straight leg
    of both into the grasp: walked back from the grasp's first sample while both move."""
    i0 = first_sample(p, "grasp")
    j = int(np.searchsorted(p.samples.t, next(ph for ph in p.phases
                                          if ph.name == "grasp").t_end - 1e-12))
    pair = [int(f) for f in np.flatnonzero(np.isfinite(p.samples.contact_point[j, :, 0]))]
    step = np.hypot(*np.moveaxis(np.diff(p.samples.base, axis=0), -1, 0))  # (n - 1, 3)
    k = i0
    while k > 0 and (step[k - 1, pair] > 0).all():
        k -= 1
    return pair, k, i0


@pytest.mark.parametrize("name,degrees", CASES)
@pytest.mark.parametrize("four", [False, True])
def test_the_pair_runs_in_together_along_its_normals(name: str, degrees: int,
                                                     four: bool) -> None:
    """Before the grasp both grasping bases move together, the third still, in one straight
    leg along their edges' outward normals, by the same distance each and at the same speed
    at every step; at 65 instants of every step each tip stays at least R_d + clearance
    from the object's polygon (it ends one clearance short of the edge) and the two tips
    further apart than the object is wide."""
    p = planned(name, degrees, four)
    pair, k, i0 = run_in_leg(p)
    s, scene = p.samples, p.scene
    assert len(pair) == 2 and i0 - k >= 10
    third = ({0, 1, 2} - set(pair)).pop()
    assert (s.base[k:i0 + 1, third] == s.base[k, third]).all()
    theta = s.object_pose[k, 2]
    axis = np.array([math.cos(theta), math.sin(theta)])  # the object's x: the grasp line
    runs = []
    for f in pair:
        rel = s.base[k:i0 + 1, f] - s.base[i0, f]
        assert np.abs(rel[:, 0] * axis[1] - rel[:, 1] * axis[0]).max() < 1e-12  # on the line
        runs.append(float(np.hypot(*rel[0])))
    assert runs[0] == pytest.approx(runs[1], rel=1e-9) and runs[0] > 10e-6
    v = velocities(p)[k:i0]
    speed = np.hypot(*np.moveaxis(v[:, pair], -1, 0))
    np.testing.assert_allclose(speed[:, 0], speed[:, 1], rtol=1e-9)
    steps = np.arange(k, i0)
    radius, clearance = scene.finger.radius, scene.station.clearance
    pose = between(s.object_pose, steps).reshape(-1, 3)
    tips = [between(s.base[:, f], steps).reshape(-1, 2) for f in pair]
    body = np.asarray(scene.body.points)
    for tip in tips:
        assert polygon_gaps(tip, pose, body).min() >= (radius + clearance) * (1 - 1e-9)
    width = float(np.ptp(body @ axis))
    assert np.hypot(*(tips[0] - tips[1]).T).min() > width + 2 * radius


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_grasp_begins_moving_and_takes_less_than_from_rest(name: str, degrees: int
                                                               ) -> None:
    """The bases are moving, at over a third of the stages' speed, as the grasp begins: the
    join is no rest; the grasp then takes less than the plain squeeze's rest-to-rest time
    over clearance + F_g/k (eq. (1)) alone, and the fibres first touch inside the grasp."""
    p = planned(name, degrees)
    pair, _, i0 = run_in_leg(p)
    v = velocities(p)
    speed = np.hypot(*np.moveaxis(v[i0 - 1, pair], -1, 0))
    assert (speed > p.scene.stages.velocity / 3).all()
    assert (np.hypot(*np.moveaxis(v[i0, pair], -1, 0)) > 0).all()
    f = p.scene.finger
    k = 3 * f.young_modulus * (math.pi * f.radius**4 / 4) / f.length**3
    assert p.gait.grasp_force is not None
    d = p.scene.station.clearance + p.gait.grasp_force / k
    rest_to_rest = 2 * math.sqrt(d / (TRACKING_SHARE * p.scene.stages.acceleration))
    grasp = next(ph for ph in p.phases if ph.name == "grasp")
    assert grasp.t_end - grasp.t_start < rest_to_rest
    touching = np.isfinite(p.samples.contact_point[:, pair, 0])
    first = int(np.flatnonzero(touching.all(axis=1))[0])
    assert not touching[:i0 + 1].any() and p.samples.t[first] > grasp.t_start


@pytest.mark.parametrize("name,degrees", CASES)
def test_the_last_stroke_runs_into_the_place(name: str, degrees: int) -> None:
    """Where the last rotation ends the bases are moving straight down, the object's turn
    stopped (its angle the target's through the place), the idle finger still; the place
    takes less than the rest-to-rest time of its clearance/3 and ends at rest on the
    substrate level."""
    p = planned(name, degrees)
    i = first_sample(p, "place")
    v, s = velocities(p), p.samples
    pair = [int(f) for f in np.flatnonzero(np.isfinite(s.contact_point[i, :, 0]))]
    idle = ({0, 1, 2} - set(pair)).pop()
    for step in (i - 1, i):
        assert (v[step, pair, 1] < -1e-6).all()  # going down at over 1 µm/s
        assert np.abs(v[step, pair, 0]).max() < 1e-3 * np.abs(v[step, pair, 1]).min()
        assert np.abs(v[step, idle]).max() < 1e-3 * np.abs(v[step, pair, 1]).min()
    place = next(ph for ph in p.phases if ph.name == "place")
    j = int(np.searchsorted(s.t, place.t_end - 1e-12))
    assert (s.object_pose[i:j + 1, 2] == s.object_pose[j, 2]).all()
    turning = np.diff(s.object_pose[:i + 1, 2])[-40:] / np.diff(s.t[:i + 1])[-40:]
    assert abs(turning[-1]) < 1e-3 * np.abs(turning).max()
    drop = p.scene.station.clearance / 3
    assert place.t_end - place.t_start < 2 * math.sqrt(
        drop / (TRACKING_SHARE * p.scene.stages.acceleration))


def test_paper_220_grasp_to_place_within_a_second() -> None:
    """paper_220 at 180° with the four options: grasp to place 0.956 s (1.054 s before the
    run-in and the run into the place), within 0.99 s; the execution within 1.1 times its
    lower bound (issue 15)."""
    p = planned("paper_220um", 180)
    t0, t1 = p.manipulation_span()
    assert t1 - t0 < 0.99
    assert p.execution_time_s < 1.1 * p.execution_time_lower_bound_s
    assert all(c.ok or c.warning for c in p.checks)


def piece(base: np.ndarray, touching: bool, lands_moving: bool = False,
          force: float = 0.0) -> Segment:
    """A made-up piece of one finger moving along x through `base` (n,), its contact at its
    base where `touching` (from the middle sample on), pressing with `force`."""
    n = len(base)
    b = np.zeros((n, 3, 2))
    b[:, 0, 0] = base
    contact = np.full((n, 3, 2), np.nan)
    f = np.zeros((n, 3, 2))
    if touching:
        contact[n // 2:, 0] = b[n // 2:, 0]
        f[:, 0, 0] = force
    return Segment("grasp", np.linspace(0, 1, n), np.zeros((n, 3)), b, contact, f,
                   (1,) if touching else (), lands_moving=lands_moving)


def test_a_landing_piece_is_entered_without_a_stop_only_where_nothing_jumps() -> None:
    """The time law's rest rule: the join into a piece where the fibre touches is a rest,
    unless the piece `lands_moving`; then it runs through where the direction goes on
    (collinear) but still stops at a corner and where the force jumps across the join."""
    leg = piece(np.linspace(0.0, 1e-5, 5), False)
    on = np.linspace(1e-5, 3e-5, 9)
    assert rest_points([leg, piece(on, True)])[0]
    assert not rest_points([leg, piece(on, True, lands_moving=True)])[0]
    back = np.linspace(1e-5, -1e-5, 9)  # reverses at the join: a corner
    assert rest_points([leg, piece(back, True, lands_moving=True)])[0]
    jump = piece(on, True, lands_moving=True, force=1e-4)  # a force at its first sample
    assert rest_points([leg, jump])[0]


@pytest.mark.parametrize("name,degrees", [*CASES, ("rect_300x150um", 90), ("hexagon_120um", 0)])
def test_the_run_in_is_kept_only_where_the_detachment_comes_no_later(
        name: str, degrees: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Against the same plan with no run-in tried (the plain approach): the grasp ends (the
    object leaves the substrate) no later, and everything after it takes the same time, so
    the execution grows by nothing; on paper_220 at 180° it ends 0.07 s sooner."""
    import microdex.planning.planner as planner_module

    p = planned(name, degrees)
    monkeypatch.setattr(planner_module, "RUN_SHARES", ())
    planned.cache_clear()
    q = planned(name, degrees)
    planned.cache_clear()
    ends = [next(ph for ph in x.phases if ph.name == "grasp").t_end for x in (p, q)]
    assert ends[0] <= ends[1] + 1e-12
    tails = [x.execution_time_s - end for x, end in zip((p, q), ends, strict=True)]
    assert tails[0] == pytest.approx(tails[1], abs=1e-9)
    if (name, degrees) == ("paper_220um", 180):
        assert ends[1] - ends[0] > 0.05
