"""The planner against the paper's equations, recomputed here independently."""

import dataclasses
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.errors import InputError, PlanningError
from microdex.io import load_plan, plan_from_json
from microdex.mechanics import polygons_overlap, stiffness
from microdex.mechanics.supports import support_gaps, support_templates
from microdex.model import Scene
from microdex.planning import Plan, plan

UM, UN = 1e-6, 1e-6


def _phase_mask(p: Plan, name: str) -> np.ndarray:
    m = np.zeros(len(p.samples.t), dtype=bool)
    for ph in p.phases:
        if ph.name == name:
            m |= (p.samples.t > ph.t_start) & (p.samples.t < ph.t_end)
    return m


def test_phase_order_and_paper_gait(paper_220_plan: Plan) -> None:
    assert [ph.name for ph in paper_220_plan.phases] == [
        "approach", "grasp", "lift", "rotate", "regrasp", "rotate", "place", "release",
        "retract"]
    assert paper_220_plan.gait.pickup in ((3, 2), (2, 3))
    assert set(paper_220_plan.phases[1].fingers) == {2, 3}
    (swap,) = paper_220_plan.gait.regrasps
    assert (swap.new, swap.replaces) == (1, 3)
    assert set(paper_220_plan.phases[5].fingers) == {1, 2}
    assert paper_220_plan.target_pose[2] == pytest.approx(math.pi)


def test_rotate_bases_match_eq_10(paper_220_plan: Plan, paper_220: Scene) -> None:
    """Recompute (10a)/(10b) + (11) from the plan's own pose and contacts."""
    L, R = 220 * UM, 3.5 * UM
    k = 3 * 400e9 * (math.pi * R**4 / 4) / (250 * UM) ** 3
    eps = 225 * UN / k
    s = paper_220_plan.samples
    rot = _phase_mask(paper_220_plan, "rotate")
    worst = 0.0
    for n in np.flatnonzero(rot):
        x, y, th = s.object_pose[n]
        c, sn = math.cos(th), math.sin(th)
        fingers = [i for i in range(3) if np.isfinite(s.contact_point[n, i, 0])]
        assert len(fingers) == 2
        obj = {}
        for i in fingers:
            dx, dy = s.contact_point[n, i] - (x, y)
            obj[i] = (c * dx + sn * dy, -sn * dx + c * dy)
        left = min(fingers, key=lambda i: obj[i][0])
        right = max(fingers, key=lambda i: obj[i][0])
        y1, y2 = obj[left][1], obj[right][1]
        r = (y2 - y1) / L
        norm = math.sqrt(1 + r * r)
        b1 = (-R - L / 2 + eps / norm, y1 + eps * r / norm)  # (10a)
        b2 = (R + L / 2 - eps / norm, y2 - eps * r / norm)  # (10b)
        for i, (bx, by) in ((left, b1), (right, b2)):
            wx, wy = c * bx - sn * by + x, sn * bx + c * by + y  # (11)
            worst = max(worst, math.hypot(wx - s.base[n, i, 0], wy - s.base[n, i, 1]))
    assert worst < 0.01 * UM


def test_contact_drift_is_rd_dtheta(paper_220_plan: Plan) -> None:
    s = paper_220_plan.samples
    for ph in (p for p in paper_220_plan.phases if p.name == "rotate"):
        i0 = int(np.searchsorted(s.t, ph.t_start))
        i1 = int(np.searchsorted(s.t, ph.t_end))
        dth = s.object_pose[i1, 2] - s.object_pose[i0, 2]
        for f in ph.fingers:
            drift = []
            for n in (i0, i1):
                x, y, th = s.object_pose[n]
                d = s.contact_point[n, f - 1] - (x, y)
                drift.append(-math.sin(th) * d[0] + math.cos(th) * d[1])
            assert abs(drift[1] - drift[0]) == pytest.approx(3.5 * UM * abs(dth), rel=1e-6)


def test_intended_forces(paper_220_plan: Plan) -> None:
    s = paper_220_plan.samples
    mag = np.hypot(s.force[..., 0], s.force[..., 1])
    grasp_end = int(np.searchsorted(s.t, paper_220_plan.phases[1].t_end))
    touching = np.isfinite(s.contact_point[grasp_end, :, 0])
    assert mag[grasp_end, touching] == pytest.approx([450 * UN] * 2, rel=1e-9)
    rot = _phase_mask(paper_220_plan, "rotate")
    on = np.isfinite(s.contact_point[rot, :, 0])
    assert mag[rot][on] == pytest.approx(np.full(on.sum(), 225 * UN), rel=1e-9)


def test_lift_peak_is_half_the_pull_off(paper_220_plan: Plan) -> None:
    s = paper_220_plan.samples
    lift = _phase_mask(paper_220_plan, "lift")
    peak = s.force[lift, :, 1].max()
    assert peak == pytest.approx(110 * UN, rel=0.03)


def test_timing_within_limits(paper_220_plan: Plan, paper_220: Scene) -> None:
    s = paper_220_plan.samples
    dt = np.diff(s.t)
    moving = dt > 1e-9
    v = np.abs(np.diff(s.base, axis=0))[moving] / dt[moving, None, None]
    assert v.max() <= paper_220.stages.velocity * 1.001
    assert paper_220_plan.execution_time_lower_bound_s <= paper_220_plan.execution_time_s
    assert paper_220_plan.execution_time_s == pytest.approx(float(s.t[-1]))


def test_supports_never_overlap(paper_220_plan: Plan, paper_220: Scene) -> None:
    tmpl = support_templates(paper_220.station)
    for n in range(0, len(paper_220_plan.samples.t), 7):
        tri = [tmpl[i] + paper_220_plan.samples.base[n, i] for i in range(3)]
        for a, b in ((0, 1), (0, 2), (1, 2)):
            assert not polygons_overlap(tri[a], tri[b]), (n, a, b)


def test_object_stays_off_substrate_while_turning(paper_220_plan: Plan, paper_220: Scene) -> None:
    s = paper_220_plan.samples
    for name in ("rotate", "regrasp"):
        m = _phase_mask(paper_220_plan, name)
        for _x, y, th in s.object_pose[m][::5]:
            corners = [y + math.sin(th) * vx + math.cos(th) * vy
                       for vx, vy in paper_220.body.vertices]
            assert min(corners) > 0


@pytest.mark.parametrize("name", ["paper_220um", "su8_400um"])
@pytest.mark.parametrize("degrees,release", [(-270, False), (360, True), (450, False),
                                             (-180, True)])
def test_long_rotations_pass_checks(examples_dir, name: str, degrees: float,
                                    release: bool) -> None:
    from microdex.io import load_scene

    scene = load_scene(examples_dir / f"{name}.toml")
    task = dataclasses.replace(scene.task, rotation=math.radians(degrees),
                               translation=(100 * UM, 0.0), release=release)
    p = plan(scene, task)
    assert all(c.ok or c.warning for c in p.checks)  # 450 µN: a warning
    assert p.target_pose[2] == pytest.approx(math.radians(degrees))
    assert p.target_pose[0] == pytest.approx(100 * UM)
    steps = math.ceil(abs(degrees) / 90)
    assert len([ph for ph in p.phases if ph.name == "rotate"]) == steps


@pytest.mark.parametrize("name,degrees", [("paper_220um", -720), ("su8_400um", 720),
                                          ("su8_400um", -720)])
def test_two_turns_slide_every_fibre_down_to_the_same_height(examples_dir, name: str,
                                                             degrees: float) -> None:
    # after two turns rolling has moved the contacts off mid-height, unequally: each fibre
    # slides from its own contact until its tip is one clearance above the substrate
    from microdex.io import load_scene

    scene = load_scene(examples_dir / f"{name}.toml")
    p = plan(scene, dataclasses.replace(scene.task, rotation=math.radians(degrees)))
    assert all(c.ok or c.warning for c in p.checks)
    assert p.target_pose[2] == pytest.approx(math.radians(degrees))
    release = _phase_mask(p, "release")
    contact_y = p.samples.contact_point[release, :, 1]
    held_at_release = [i for i in range(3) if np.isfinite(contact_y[:, i]).any()]
    assert len(held_at_release) == 2
    start = [contact_y[0, i] for i in held_at_release]
    assert abs(start[0] - start[1]) > 1 * UM  # the contacts did start at unequal heights
    lowest = scene.substrate.level + scene.finger.radius + scene.station.clearance
    normal = np.abs(p.samples.force[release, :, 0])
    n_slide = min(scene.task.release_force, scene.task.rotation_force)
    for i in held_at_release:
        sliding = np.abs(normal[:, i] - n_slide) < 1e-6 * n_slide  # not opening yet
        assert contact_y[sliding, i].min() == pytest.approx(lowest, abs=1e-12)
    assert (p.samples.base[..., 1] - scene.finger.radius).min() >= scene.substrate.level


def _refused(scene: Scene, **task) -> PlanningError:
    with pytest.raises(PlanningError) as e:
        plan(scene, dataclasses.replace(scene.task, **task))
    return e.value


def test_refusals_name_rule_and_numbers(paper_220: Scene) -> None:
    e = _refused(paper_220, rotation=math.radians(45))
    assert "release" in str(e) and "no edge" in str(e)
    e = _refused(paper_220, translation=(20e-3, 0.0))
    assert "workspace" in str(e)
    e = _refused(paper_220, grasp_force=1500 * UN)
    assert "(13a)" in str(e) and "GPa" in str(e)
    fat = dataclasses.replace(paper_220, finger=dataclasses.replace(paper_220.finger,
                                                                    radius=20 * UM))
    e = _refused(fat, rotation=math.pi)
    assert "(17)" in str(e) and "17.51 µm" in str(e)


def test_grasp_force_auto_follows_eq_2(su8_400: Scene, paper_design: Scene) -> None:
    p = plan(su8_400)
    pull_off = 5e3 * 400 * UM * 100 * UM
    k = 3 * 400e9 * (math.pi * (3.5 * UM) ** 4 / 4) / (250 * UM) ** 3
    error = 2 * math.sqrt(2) * 1.5 * UM / 4  # two sigma of the relative stage error (R = 4 s)
    expected = 1.1 * pull_off / (2 * 0.25) + k * error * (1 / (2 * 0.25) + 0.5)
    assert p.gait.grasp_force == pytest.approx(expected)
    assert p.to_json()["gait"]["grasp_force_N"] == pytest.approx(expected)  # the file's key
    # the 500 um square at 10 kPa needs 1100 uN: Euler-Bernoulli puts the fibre past R_e
    e = _refused(paper_design)
    assert "(13a)" in str(e)


def test_plan_file_round_trip(paper_220_plan: Plan, tmp_path) -> None:
    path = paper_220_plan.save(tmp_path / "plan.json")
    d = json.loads(path.read_text())
    assert d["format"] == "microdex.plan" and d["version"] == 1
    for key in ("scene", "task", "phases", "samples", "execution_time_s",
                "execution_time_lower_bound_s", "checks"):
        assert key in d
    assert {"name", "t_start", "t_end", "fingers"} <= set(d["phases"][0])
    assert {"rule", "equation", "ok", "value", "limit"} <= set(d["checks"][0])
    assert d["samples"]["contact_point"][0][0] is None
    assert set(d["gait"]) == {"pickup", "regrasps", "rotation_steps_deg", "grasp_force_N"}
    assert set(d["gait"]["regrasps"][0]) == {"new", "replaces", "edge", "theta_deg"}
    assert d["gait"]["grasp_force_N"] == pytest.approx(450 * UN)  # examples/paper_220um.toml
    assert sum(d["gait"]["rotation_steps_deg"]) == pytest.approx(180.0)
    q = load_plan(path)
    assert q.gait == paper_220_plan.gait
    assert np.array_equal(q.samples.base, paper_220_plan.samples.base)
    assert np.array_equal(np.isnan(q.samples.contact_point),
                          np.isnan(paper_220_plan.samples.contact_point))
    assert q.scene == paper_220_plan.scene


def test_plan_file_gait_entries_are_checked(paper_220_plan: Plan) -> None:
    """A regrasp without its fingers, or with an edge that is not text, is refused by name."""
    d = paper_220_plan.to_json()
    del d["gait"]["regrasps"][0]["new"]
    with pytest.raises(InputError, match=r"gait\.regrasps\[0\]\.new"):
        plan_from_json(d)
    d = paper_220_plan.to_json()
    d["gait"]["regrasps"][0]["edge"] = 5
    with pytest.raises(InputError, match=r"gait\.regrasps\[0\]\.edge"):
        plan_from_json(d)
    d = paper_220_plan.to_json()
    del d["gait"]["grasp_force_N"], d["gait"]["regrasps"][0]["theta_deg"]
    again = plan_from_json(d)  # optional keys stay absent when written again
    assert again.gait.grasp_force is None and "grasp_force_N" not in again.to_json()["gait"]
    assert set(again.to_json()["gait"]["regrasps"][0]) == {"new", "replaces", "edge"}


def test_malformed_plan_file(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something"}')
    with pytest.raises(InputError, match="format"):
        load_plan(bad)
    bad.write_text("not json")
    with pytest.raises(InputError, match="JSON"):
        load_plan(bad)


def test_cli_plan(examples_dir, tmp_path) -> None:
    out = tmp_path / "p.json"
    res = CliRunner().invoke(app, ["plan", str(examples_dir / "su8_400um.toml"), "--rotate",
                                   "-180deg", "--translate", "100um,0um", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "rotate" in res.stdout and out.exists()
    res = CliRunner().invoke(app, ["plan", str(examples_dir / "paper_220um.toml"), "--rotate",
                                   "45deg"])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "release" in res.stderr


def test_cli_odd_quarter_turn_ends_held(examples_dir, tmp_path) -> None:
    args = ["plan", str(examples_dir / "paper_220um.toml"), "--rotate", "-270deg",
            "--translate", "100um,0um"]
    res = CliRunner().invoke(app, [*args, "-o", str(tmp_path / "tumbled.json")])
    assert res.exit_code == 0, res.output  # placed by a tumble over a corner (tumble.py)
    assert "tumble" in [ph.name for ph in load_plan(tmp_path / "tumbled.json").phases]
    refused = ["plan", str(examples_dir / "paper_220um.toml"), "--rotate", "-30deg"]
    res = CliRunner().invoke(app, refused)
    assert res.exit_code == 2 and "release" in res.stderr and "-30°" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    out = tmp_path / "held.json"
    res = CliRunner().invoke(app, [*args, "--no-release", "-o", str(out)])
    assert res.exit_code == 0, res.output
    p = load_plan(out)
    assert p.phases[-1].name == "translate" and not p.task.release
    assert p.target_pose[2] == pytest.approx(math.radians(-270))
    assert all(c.ok or c.warning for c in p.checks)


def test_stiffness_used_is_the_beam_formula(paper_220_plan: Plan, paper_220: Scene) -> None:
    k = stiffness(paper_220.finger)
    s = paper_220_plan.samples
    n = int(np.searchsorted(s.t, paper_220_plan.phases[1].t_end))
    i = next(i for i in range(3) if np.isfinite(s.contact_point[n, i, 0]))
    tip_x = s.contact_point[n, i, 0] + (3.5 * UM if s.contact_point[n, i, 0] > 0 else -3.5 * UM)
    assert abs(k * (s.base[n, i, 0] - tip_x)) == pytest.approx(450 * UN, rel=1e-9)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.hypot(*(p - (a + t * (b - a)))))


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
    return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))


def _crosses(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    return (_orient(a, b, c) * _orient(a, b, d) < 0) and (_orient(c, d, a) * _orient(c, d, b) < 0)


def _inside(p: np.ndarray, tri: np.ndarray) -> bool:
    signs = [_orient(tri[k], tri[(k + 1) % 3], p) for k in range(3)]
    return all(s > 0 for s in signs) or all(s < 0 for s in signs)


def test_support_gaps_against_brute_force_geometry(paper_220: Scene) -> None:
    # positive exactly when the triangles are apart, and never more than their distance
    layout = paper_220.station
    tmpl = support_templates(layout)
    rng = np.random.default_rng(7)
    base = rng.uniform(-1.5e-3, 1.5e-3, size=(400, 3, 2))
    gaps = support_gaps(layout, base)
    apart_seen = overlap_seen = 0
    for n in range(len(base)):
        tri = [tmpl[i] + base[n, i] for i in range(3)]
        for col, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
            ta, tb = tri[a], tri[b]
            edges = [(ta[k], ta[(k + 1) % 3]) for k in range(3)]
            other = [(tb[k], tb[(k + 1) % 3]) for k in range(3)]
            overlap = (any(_crosses(*e, *f) for e in edges for f in other)
                       or any(_inside(p, tb) for p in ta) or any(_inside(p, ta) for p in tb))
            if overlap:
                overlap_seen += 1
                assert gaps[n, col] <= 1e-12, (n, a, b)
            else:
                apart_seen += 1
                distance = min([_segment_distance(p, *f) for p in ta for f in other]
                               + [_segment_distance(p, *e) for p in tb for e in edges])
                assert 0 < gaps[n, col] <= distance + 1e-12, (n, a, b)
    assert apart_seen > 100 and overlap_seen > 100


def test_support_clearance_check_covers_every_sample(paper_220_plan: Plan,
                                                     paper_220: Scene) -> None:
    (check,) = [c for c in paper_220_plan.checks if c.rule == "support clearance"]
    whole = support_gaps(paper_220.station, paper_220_plan.samples.base).min()
    assert check.value == pytest.approx(whole, rel=1e-12)
    assert check.value > 0
