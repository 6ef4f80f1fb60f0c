"""Convex polygons (planning/polygon.py): a regular hexagon of 120 um side and an irregular
convex pentagon (examples/), each gripped on a pair of parallel edges, turned, and placed on
a chosen resting edge (`[task] rest_edge`), or refused with the rule and its numbers; the
geometry the polygon changes (grip width, stability, antipodal pairs) checked in closed form."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.errors import InputError, PlanningError
from microdex.io import load_scene
from microdex.io.scene_file import scene_from_dict, scene_to_dict
from microdex.model import Body
from microdex.planning import Plan, plan
from microdex.sim import simulate_plan

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
HEXAGON = load_scene(EXAMPLES / "hexagon_120um.toml")
PENTAGON = load_scene(EXAMPLES / "pentagon_house.toml")
A = 120e-6  # the hexagon's side
APOTHEM = A * math.sqrt(3) / 2  # centre to edge: its height at rest on any edge
MU = 0.25
SHIFT = 100e-6  # the examples' translation


def on_edge(scene, k: int) -> Plan:
    return plan(scene, dataclasses.replace(scene.task, rest_edge=k, rotation=0.0))


def assert_placed(p: Plan, target: tuple[float, float, float]) -> None:
    """The plan ends at `target` and the simulator ends within 1 um and 0.1° of it."""
    assert p.target_pose == pytest.approx(list(target), abs=1e-11)
    tr = simulate_plan(p, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    err = tr.outcome.pose_error
    assert err is not None
    assert math.hypot(err[0], err[1]) < 1e-6 and abs(err[2]) < math.radians(0.1)


@pytest.mark.parametrize("k", range(6))
def test_every_hexagon_edge_is_placed_and_simulated_to_success(k: int) -> None:
    """Edge k of the hexagon faces -90° + 60° k at rest: it comes down after a turn of
    -60° k (wrapped to (-180°, 180°]); the centre ends an apothem, a sqrt(3)/2, up."""
    turn = math.remainder(-k * math.pi / 3, 2 * math.pi)
    if abs(turn + math.pi) < 1e-9:
        turn = math.pi
    p = on_edge(HEXAGON, k)
    assert p.task.rotation == pytest.approx(turn, abs=1e-12)
    assert_placed(p, (HEXAGON.initial_pose.x + SHIFT, APOTHEM, turn))
    # the gripped pair holds neither the edge it rested on (0) nor the one it rests on (k)
    edges = p.gait.grip_pair.edges
    assert not {0, k} & set(edges) and abs(edges[0] - edges[1]) == 3
    assert p.gait.grip_pair.angle_deg == pytest.approx(180.0)


def test_the_example_task_is_the_60_degree_turn_placed() -> None:
    """The hexagon's own task, rest_edge = 5, is a +60° turn, placed 100 um on."""
    p = plan(HEXAGON)
    assert p.task.rest_edge == 5 and math.degrees(p.task.rotation) == pytest.approx(60.0)
    assert [ph.name for ph in p.phases] == ["approach", "grasp", "lift", "rotate",
                                            "translate", "place", "release", "retract"]


def test_hexagon_grip_width_is_the_distance_between_parallel_edges() -> None:
    """At the end of the squeeze the two contacts lie on edges 1 and 4, whose normals are
    -30° and 150°: their separation along that normal is sqrt(3) a = 207.85 um, and the two
    forces lie on the line between them (4)."""
    p = on_edge(HEXAGON, 0)
    assert p.gait.grip_pair.edges == (1, 4)
    grasp = next(ph for ph in p.phases if ph.name == "grasp")
    i = int((p.samples.t <= grasp.t_end).nonzero()[0][-1])
    a, b = (p.gait.pickup[0] - 1, p.gait.pickup[1] - 1)
    ca, cb = p.samples.contact_point[i, a], p.samples.contact_point[i, b]
    n = (math.cos(math.radians(-30)), math.sin(math.radians(-30)))
    gap = (cb[0] - ca[0]) * n[0] + (cb[1] - ca[1]) * n[1]
    assert abs(gap) == pytest.approx(math.sqrt(3) * A, rel=1e-9)
    assert abs(gap) == pytest.approx(207.846e-6, rel=1e-5)
    f = p.samples.force[i, a]
    d = cb - ca
    assert abs(f[0] * d[1] - f[1] * d[0]) < 1e-9 * math.hypot(*f) * math.hypot(*d)


def _house_centroid() -> tuple[float, float]:
    """The pentagon's centroid from its parts: a 200 x 140 um rectangle (centroid 70 um up)
    and a 200 x 60 um roof triangle (centroid 140 + 20 um up)."""
    ar, at = 200e-6 * 140e-6, 200e-6 * 60e-6 / 2
    return 0.0, (ar * 70e-6 + at * 160e-6) / (ar + at)


def _foot(p0: tuple[float, float], p1: tuple[float, float], c: tuple[float, float]) -> float:
    """Where the projection of c on the line p0 -> p1 falls, as a fraction of p0p1."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    return ((c[0] - p0[0]) * dx + (c[1] - p0[1]) * dy) / (dx * dx + dy * dy)


HOUSE = [(-100e-6, 0.0), (100e-6, 0.0), (100e-6, 140e-6), (0.0, 200e-6), (-100e-6, 140e-6)]


def test_pentagon_stability_computed_independently() -> None:
    """Each edge of the house is stable: the centroid (85.9 um up) projects inside it; the
    roof edges' feet fall at 0.4965 and 0.5035 of their length (closed form)."""
    c = _house_centroid()
    assert c[1] == pytest.approx(85.882e-6, rel=1e-4)
    feet = [_foot(HOUSE[i], HOUSE[(i + 1) % 5], c) for i in range(5)]
    assert all(0 < t < 1 for t in feet)
    assert feet[2] == pytest.approx((100e-6**2 - 60e-6 * (140e-6 - c[1]))
                                    / (100e-6**2 + 60e-6**2))
    assert feet[2] == pytest.approx(0.4965, abs=1e-4) and feet[3] == pytest.approx(1 - feet[2])
    assert all(PENTAGON.body.is_stable_on(k) for k in range(5))


@pytest.mark.parametrize("k", [0, 2, 3])
def test_pentagon_base_and_roof_are_placed_and_simulated(k: int) -> None:
    """The house is gripped on its walls (edges 1 and 4, the one parallel pair) and set on
    its base or a roof edge: the roof's normal faces 90° - atan(60/100) from x, so the turn is
    -(180° - atan(60/100)) for edge 2, its mirror for edge 3; the centre ends at the
    centroid's distance from that edge."""
    c = _house_centroid()
    roof = math.atan2(60e-6, 100e-6)
    turn = {0: 0.0, 2: -(math.pi - roof), 3: math.pi - roof}[k]
    p0, p1 = HOUSE[k], HOUSE[(k + 1) % 5]
    t = _foot(p0, p1, c)
    foot = (p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1]))
    height = math.hypot(c[0] - foot[0], c[1] - foot[1])
    p = on_edge(PENTAGON, k)
    assert p.gait.grip_pair.edges == (1, 4)
    assert_placed(p, (PENTAGON.initial_pose.x + SHIFT, height, turn))


@pytest.mark.parametrize("k", [1, 4])
def test_pentagon_walls_are_refused_with_the_grip_pair_rule(k: int) -> None:
    """Resting on a wall leaves no parallel pair to hold: the only one holds that wall."""
    with pytest.raises(PlanningError) as e:
        on_edge(PENTAGON, k)
    assert e.value.rule == "grip pair"
    assert f"pair (1, 4): holds edge {k}" in str(e.value)


def _scene_with(vertices: list[tuple[float, float]], rest_edge: int | None = None):
    """The hexagon's fibres, contacts and task on another polygon, resting on edge 0."""
    body = Body.polygon(vertices, 100e-6, "silicon")
    return dataclasses.replace(HEXAGON, body=body, task=dataclasses.replace(
        HEXAGON.task, rest_edge=rest_edge, rotation=0.0))


def test_an_unstable_edge_is_refused_with_where_the_centroid_falls() -> None:
    """An obtuse triangle: on its short edge 2, from (-150, 50) to (0, 0) um, the centroid
    (16.7, 16.7) um projects beyond the edge's end (closed form), so that is refused."""
    tri = [(0.0, 0.0), (200e-6, 0.0), (-150e-6, 50e-6)]
    c = (50e-6 / 3, 50e-6 / 3)
    t = _foot(tri[2], tri[0], c)
    assert t > 1
    sc = _scene_with(tri, rest_edge=2)
    assert not sc.body.is_stable_on(2) and sc.body.is_stable_on(0)
    with pytest.raises(PlanningError) as e:
        plan(sc)
    assert e.value.rule == "resting edge stability"
    assert f"at {t:.3g} of its length" in str(e.value)


def test_a_pair_outside_the_cone_is_refused_with_the_numbers() -> None:
    """A triangle has no two edges antipodal within 2 atan mu = 28.07°; an isosceles
    trapezoid whose walls lean 5° has its walls 10° from antipodal (within the cone, not
    parallel) and its parallel pair holds the resting base: both refused with numbers."""
    tri = _scene_with([(0.0, 0.0), (200e-6, 0.0), (100e-6, 150e-6)])
    with pytest.raises(PlanningError) as e:
        plan(tri)
    cone = math.degrees(2 * math.atan(MU))
    assert f"{cone:.4g}°" in str(e.value) and "28.07°" in str(e.value)
    # the best pair (a tie): the base (normal -90°) and a side (normal at atan(100/150) from x,
    # either side): atan(150/100) = 56.31° from antipodal
    best = math.degrees(math.atan2(150e-6, 100e-6))
    assert re.search(rf"best: pair \((1, 0|0, 2)\) at {best:.4g}°", str(e.value))
    assert f"{best:.4g}°" == "56.31°"
    h, d = 140e-6, 140e-6 * math.tan(math.radians(5))
    trap = _scene_with([(-100e-6, 0.0), (100e-6, 0.0), (100e-6 - d, h), (-100e-6 + d, h)])
    with pytest.raises(PlanningError) as e:
        plan(trap)
    assert e.value.rule == "grip pair"
    assert "pair (1, 3): 10° from antipodal" in str(e.value)
    assert "pair (0, 2): holds edge 0" in str(e.value)


def test_rest_edge_input_rules() -> None:
    """rest_edge beyond the edges, or with a rotation that puts another edge down, is an
    input error naming the field; a consistent rotation (whole turns added) is kept; the key
    round-trips through the scene file."""
    with pytest.raises(InputError, match=r"task\.rest_edge"):
        on_edge(HEXAGON, 6)
    with pytest.raises(InputError, match="does not bring edge 5 down"):
        plan(HEXAGON, dataclasses.replace(HEXAGON.task, rotation=math.radians(120)))
    with pytest.raises(InputError, match=r"task\.rest_edge"):
        scene_from_dict({**scene_to_dict(HEXAGON),
                         "task": {**scene_to_dict(HEXAGON)["task"], "rest_edge": -1}})
    assert scene_from_dict(scene_to_dict(HEXAGON)).task.rest_edge == 5


def test_polygon_plan_file_round_trips(tmp_path: Path) -> None:
    """The plan file of a polygon (its scene's vertices, rest_edge, the grip pair) loads
    back; the centroid's rounding error is no coordinate of 1e-21 m."""
    from microdex.io import load_plan

    p = plan(HEXAGON)
    assert all(x == 0.0 or abs(x) > 1e-9 for v in HEXAGON.body.vertices for x in v)
    back = load_plan(p.save(tmp_path / "hexagon.json"))
    assert back.task.rest_edge == 5 and back.gait.grip_pair.edges == (1, 4)
    assert back.target_pose == pytest.approx(list(p.target_pose), abs=1e-15)


def test_rest_edge_on_a_square_is_its_quarter_turn() -> None:
    """On the paper's square edge 1 (normal +x) comes down after -90°, or 270°."""
    paper = load_scene(EXAMPLES / "paper_220um.toml")
    from microdex.planning.polygon import resolved

    assert resolved(paper, dataclasses.replace(paper.task, rest_edge=1, rotation=0.0)
                    ).rotation == pytest.approx(-math.pi / 2)
    assert resolved(paper, dataclasses.replace(paper.task, rest_edge=1,
                                               rotation=math.radians(270))
                    ).rotation == pytest.approx(math.radians(270))


def test_cli_lists_every_resting_orientation() -> None:
    """`microdex plan SCENE --orientations`: one line per edge with its turn, stability and
    plan time or refusal; --rotate with it is a bad input (exit 2)."""
    res = CliRunner().invoke(app, ["plan", str(EXAMPLES / "pentagon_house.toml"),
                                   "--orientations"])
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("edge 0: turn 0°, stable, planned in ")
    assert lines[1].startswith("edge 1: turn -90°, stable, refused: grip pair")
    assert lines[2].startswith("edge 2: turn -149.036°, stable, planned in ")
    res = CliRunner().invoke(app, ["plan", str(EXAMPLES / "hexagon_120um.toml"),
                                   "--orientations", "--rotate", "30deg"])
    assert res.exit_code == 2


def test_the_60_degree_turn_succeeds_on_the_noisy_simulated_station(tmp_path: Path) -> None:
    """`microdex run --station sim --seed S` (stage noise, sigma = 0.375 um), S = 0..4: the
    hexagon's 60° placement succeeds for every seed (0..9 measured: 10 of 10)."""
    path = plan(HEXAGON).save(tmp_path / "hexagon.json")
    for seed in range(5):
        res = CliRunner().invoke(app, ["run", str(path), "--station", "sim", "--seed",
                                       str(seed)])
        assert res.exit_code == 0, (seed, res.output)
        assert "simulated object: success" in res.output


def test_a_pair_with_the_centroid_off_midway_is_refused_with_its_distances() -> None:
    """Walls 200 um apart under a roof whose ridge is 60 um right of the middle: the
    centroid moves right by the roof triangle's share, (60/3 um) x A_t / A (closed form),
    so the walls are 100 um -/+ that from it; the grasp (10a)/(10b) needs it midway."""
    pent = [(-100e-6, 0.0), (100e-6, 0.0), (100e-6, 140e-6), (60e-6, 200e-6),
            (-100e-6, 140e-6)]
    ar, at = 200e-6 * 140e-6, 200e-6 * 60e-6 / 2
    shift = (60e-6 / 3) * at / (ar + at)
    with pytest.raises(PlanningError) as e:
        plan(_scene_with(pent))
    assert e.value.rule == "grip pair"
    assert (f"{(100e-6 - shift) * 1e6:.4g} µm and {(100e-6 + shift) * 1e6:.4g} µm from the "
            "centroid") in str(e.value)
