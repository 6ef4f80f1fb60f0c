"""The margin checks know the stages: (2) and the grip cones (5) against 2 sigma of the two
gripping stages' relative positioning error, reported as warnings before anything moves."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.errors import InputError
from microdex.io import load_plan, load_scene
from microdex.model import Scene
from microdex.planning import Plan, plan

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
WARNED = "grasp force with stage error"

# paper_220 from its scene file's numbers, independently of the code
MU = 0.25
PULL_OFF = 10e3 * 220e-6 * 100e-6  # f_ad S, (14): 220 uN
K = 3 * 400e9 * (math.pi * 3.5e-6**4 / 4) / 250e-6**3  # 3 E I / H^3, (1)
ERROR = 2 * math.sqrt(2) * 1.5e-6 / 4  # 2 sigma of the difference of two stages, R = 4 sigma
A = 20e-6  # finger pull-off


def _lift_holds(n: float) -> bool:
    """Both fingers inside their cones at the lift for every corner of the error box: a
    relative error dy along the edges loads them with F_ad/2 +- k dy/2, one dx along the
    squeeze changes both normals by k dx/2 (two fibres in series)."""
    for dx in (-ERROR, ERROR):
        for dy in (-ERROR, ERROR):
            normal = n + K * dx / 2
            if any(abs(t) > MU * normal for t in (PULL_OFF / 2 + K * dy / 2,
                                                  PULL_OFF / 2 - K * dy / 2)):
                return False
    return True


def _least_lifting_force() -> float:
    lo, hi = 0.0, 1e-3
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if _lift_holds(mid) else (mid, hi)
    return hi


def _check(p: Plan, rule: str):
    return next(c for c in p.checks if c.rule == rule)


def _with_grasp(scene: Scene, force: float | None) -> Scene:
    return dataclasses.replace(scene, task=dataclasses.replace(scene.task, grasp_force=force))


def test_demanded_margins_against_closed_forms(paper_220_plan: Plan) -> None:
    p = paper_220_plan
    need = _least_lifting_force()
    assert need == pytest.approx(464.0e-6, rel=1e-3)  # 440 uN of (2) + 24 uN
    c = _check(p, WARNED)
    assert (c.equation, c.warning, c.upper) == ("(2)", True, False)
    assert c.value == pytest.approx(450e-6) and c.limit == pytest.approx(need, rel=1e-9)
    # the grip while turning: |T| + k e/2 <= mu (N - k e/2) at the worst corner
    demand = K * ERROR * (1 + MU) / 2
    rot = _check(p, "rotation cone margin with stage error")
    assert rot.warning and rot.limit == pytest.approx(demand, rel=1e-9)
    ratio = _check(p, "rotation friction cone").value  # worst |T| / N while turning
    assert rot.value == pytest.approx(225e-6 * (MU - ratio), rel=2e-3)
    reg = _check(p, "regrasp margin with stage error")
    assert reg.limit == pytest.approx(MU * A + demand, rel=1e-9) and reg.ok


def test_450_un_warns_and_auto_does_not(paper_220: Scene, paper_220_plan: Plan) -> None:
    assert [c.rule for c in paper_220_plan.checks if not c.ok] == [WARNED]
    auto = plan(_with_grasp(paper_220, None))
    assert all(c.ok for c in auto.checks)
    assert _check(auto, WARNED).value == pytest.approx(1.1 * PULL_OFF / (2 * MU)
                                                       + K * ERROR * (1 + MU) / (2 * MU))
    need = _check(auto, WARNED).limit
    assert _check(plan(_with_grasp(paper_220, 1.001 * need)), WARNED).ok
    assert not _check(plan(_with_grasp(paper_220, 0.999 * need)), WARNED).ok


def test_warning_kept_by_the_plan_file(paper_220_plan: Plan, tmp_path: Path) -> None:
    out = paper_220_plan.save(tmp_path / "p.json")
    back = _check(load_plan(out), WARNED)
    assert back.warning and not back.ok
    doc = json.loads(out.read_text())
    i = next(i for i, c in enumerate(doc["checks"]) if c["rule"] == WARNED)
    doc["checks"][i]["warning"] = "yes"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=rf"checks\[{i}\]\.warning.*true or false"):
        load_plan(tmp_path / "bad.json")


def _planned(tmp_path: Path, force: str) -> Path:
    text = EXAMPLE.read_text().replace('grasp_force = "450 uN"', f'grasp_force = "{force}"')
    scene = tmp_path / f"scene_{force.replace(' ', '')}.toml"
    scene.write_text(text)
    out = tmp_path / f"plan_{force.replace(' ', '')}.json"
    res = CliRunner().invoke(app, ["plan", str(scene), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert ("WARNING" in res.stdout) == (force != "auto")
    return out


@pytest.fixture(scope="module")
def plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("margins")
    return {f: _planned(tmp, f) for f in ("450 uN", "auto")}


def test_dry_run_prints_the_warning_before_anything(plans: dict[str, Path]) -> None:
    res = CliRunner().invoke(app, ["run", str(plans["450 uN"]), "--dry-run"])
    assert res.exit_code == 0, res.output
    warning = "warning: grasp force with stage error (2): 450 µN is below the limit 464 µN"
    assert warning in res.stderr
    assert res.output.index(warning) < res.output.index("plan valid for sim")
    res = CliRunner().invoke(app, ["run", str(plans["auto"]), "--dry-run"])
    assert res.exit_code == 0 and "warning" not in res.output, res.output


def test_both_plans_hold_on_the_simulated_station(plans: dict[str, Path]) -> None:
    """`microdex run --station sim --seed S`, S = 0..9: the auto plan and the warned 450 uN
    plan both end on target. The warning is a 3σ bound on the two stages' relative error;
    the 450 uN plan slipped at the lift (seeds 0 and 8) only while the host's feed-forward
    settled a resting axis near twice its stage error (station/streaming.py)."""
    runs = {f: [CliRunner().invoke(app, ["run", str(p), "--station", "sim", "--seed",
                                         str(seed)]) for seed in range(10)]
            for f, p in plans.items()}
    codes = {f: [r.exit_code for r in rs] for f, rs in runs.items()}
    assert codes == {"450 uN": [0] * 10, "auto": [0] * 10}, codes


def test_supports_closer_than_the_stages_relative_error_are_a_warning(tmp_path: Path) -> None:
    """The hexagon resting on its edge 4 has one gait, whose tip holders pass 0.746 µm apart:
    more than the planner's 0 (the plan is made) but less than two sigma of two stages'
    relative error, 2 sqrt(2) x 1.5 µm / 4 = 1.06 µm, which `run --dry-run` says first."""
    hexagon = load_scene(EXAMPLE.parent / "hexagon_120um.toml")
    p = plan(hexagon, dataclasses.replace(hexagon.task, rest_edge=4, rotation=0.0))
    gap = next(c for c in p.checks if c.rule == "support clearance with stage error")
    assert gap.warning and not gap.ok
    assert gap.limit == pytest.approx(2 * math.sqrt(2) * 1.5e-6 / 4)
    assert gap.value == next(c.value for c in p.checks if c.rule == "support clearance")
    path = p.save(tmp_path / "hexagon_edge4.json")
    res = CliRunner().invoke(app, ["run", str(path), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert ("warning: support clearance with stage error: 0.7463 µm is below the limit "
            "1.061 µm") in res.stderr
    ok = next(c for c in plan(hexagon).checks if c.rule == "support clearance with stage error")
    assert ok.ok and ok.value > 1.06e-6
