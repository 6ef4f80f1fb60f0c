"""Robust planning (issue 14, campaign/robust.py): candidates on common random numbers, only
plans that pass every check, the plan file's record, its prediction confirmed by an
independent campaign, and the chosen plan on the simulated station."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microdex.campaign import run_campaign, trial
from microdex.campaign.robust import default_space, least_grasp_force, robust_plan
from microdex.campaign.source import load_campaign
from microdex.campaign.worker import Payload, run_trial
from microdex.cli import app
from microdex.errors import InputError
from microdex.io import load_plan
from microdex.planning import plan
from microdex.planning.margins import demanded_grasp_force

SPEC = "campaign_paper_220.toml"


@pytest.fixture(scope="module")
def spec_path(examples_dir: Path) -> Path:
    return examples_dir / SPEC


@pytest.fixture(scope="module")
def least_grasp(paper_220) -> float:
    """The least grasp force every check allows (the stage-error warning of (2))."""
    return demanded_grasp_force(paper_220) * 1.001


@pytest.fixture(scope="module")
def small(paper_220, spec_path: Path, least_grasp: float):
    """A small search on the paper's uncertainty: 4 candidates, 4 then 24 trials, inline."""
    return robust_plan(paper_220, spec_path, workers=1, rungs=(4, 24), space={
        "grasp_force": (least_grasp, 450e-6), "rotation_force": (180e-6, 225e-6)})


def test_least_grasp_covers_three_sigma(paper_220) -> None:
    """(2) with errors at 3 sigma, from paper_220's numbers: F_ad / (2 mu) + k e (1 / (2 mu)
    + 1 / 2), F_ad = 10 kPa x 220 um x 100 um, k = 3 E I / H^3, e = 3 sqrt(2) x 1.5 um / 4."""
    mu, pull_off = 0.25, 10e3 * 220e-6 * 100e-6
    k = 3 * 400e9 * (math.pi * 3.5e-6**4 / 4) / 250e-6**3
    e = 3 * math.sqrt(2) * 1.5e-6 / 4
    want = pull_off / (2 * mu) + k * e * (1 / (2 * mu) + 0.5)
    assert least_grasp_force(paper_220) == pytest.approx(1.001 * want, rel=1e-9)
    assert least_grasp_force(paper_220) > demanded_grasp_force(paper_220)  # the check: 2 sigma
    assert default_space(paper_220)["grasp_force"][0] == least_grasp_force(paper_220)


def test_candidates_share_the_draws(paper_220, spec_path: Path) -> None:
    """Index j * T + k is trial k on candidate j: the drawn physics is trial k's for every
    candidate, and the same plan given twice has the same verdict (common random numbers)."""
    spec = replace(load_campaign(spec_path).spec, trials=3)
    p = plan(paper_220)
    payload = Payload(p, spec, (p,))
    for k in range(3):
        a, b = run_trial(payload, k), run_trial(payload, 3 + k)
        assert (a["trial"], a["candidate"], b["trial"], b["candidate"]) == (k, 0, k, 1)
        drawn = trial(spec, k).values
        assert {n: a[n] for n in drawn} == drawn == {n: b[n] for n in drawn}
        assert a["success"] == b["success"] and a["cause"] == b["cause"]


def test_only_plans_passing_every_check(small, least_grasp: float) -> None:
    """450 uN is below what (2) demands with the stages' relative error: excluded."""
    by = {(c["grasp_force"], c["rotation_force"]): c for c in small.candidates}
    assert by[(450e-6, 180e-6)]["excluded"] == "fails grasp force with stage error"
    assert "excluded" not in by[(least_grasp, 180e-6)]
    assert all(c.ok for c in small.plan.checks)
    assert small.parameters["grasp_force"] == least_grasp
    # successive halving: both kept candidates ran 4 trials, the better one 24
    assert sorted(c.get("trials", 0) for c in small.candidates) == [0, 0, 4, 24]


def test_refused_below_the_grasp_law(paper_220, spec_path: Path) -> None:
    """(2): f_ad S / (2 mu) = 10 kPa x 220 um x 100 um / 0.5 = 440 uN; 400 uN is refused."""
    with pytest.raises(InputError, match="none passes every plan check"):
        robust_plan(paper_220, spec_path, workers=1, rungs=(1,),
                    space={"grasp_force": (400e-6,)})


def test_plan_file_records_the_prediction(small, spec_path: Path, tmp_path: Path) -> None:
    path = small.plan.save(tmp_path / "robust.json")
    rec = json.loads(path.read_text())["robust"]
    assert rec["trials"] == 24 and rec["successes"] == small.successes
    assert rec["success_rate"] == pytest.approx(small.successes / 24)
    lo, hi = rec["interval95"]
    assert lo < rec["success_rate"] < hi
    assert rec["spec"]["path"] == str(spec_path) and len(rec["spec"]["sha256"]) == 64
    assert rec["parameters"] == small.parameters
    assert load_plan(path).robust == rec  # read back as written


def test_plan_file_rejects_a_bad_record(small, tmp_path: Path) -> None:
    doc = small.plan.to_json()
    doc["robust"]["interval95"] = [0.9, 0.95]  # a copy: the plan keeps its record
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"robust\.interval95.*low <= success_rate"):
        load_plan(path)
    assert small.plan.robust["interval95"] == list(small.interval)


def test_prediction_confirmed_by_another_seed(small, spec_path: Path) -> None:
    """An independent campaign (seed + 1: other draws) lands in the stored interval."""
    spec = load_campaign(spec_path).spec
    again = run_campaign(small.plan.scene, replace(spec, trials=24, seed=spec.seed + 1),
                         plan=small.plan, workers=1, progress=False)
    lo, hi = small.plan.robust["interval95"]
    assert lo <= again.success_rate <= hi, (again.success_rate, lo, hi)


@pytest.mark.parametrize("seed", range(10))
def test_robust_plan_runs_on_the_station(small, seed: int) -> None:
    """`microdex run` of the plan on the default simulated station (its digital twin)."""
    from microdex.station.clock import ManualClock
    from microdex.station.station import station_from_url
    from microdex.station.twin import DigitalTwin

    st = station_from_url("sim", clock=ManualClock(), seed=seed)
    run = DigitalTwin(small.plan.scene, st, refresh=0).run(small.plan, period=0.01)
    assert run.trace.outcome.success, run.trace.describe()


@pytest.fixture(scope="module")
def chosen(paper_220):
    """The default search's choice on paper_220 (docs/campaign.md): the least grasp, the
    first F_r and release force of the default space (the task's release force), press."""
    axes = default_space(paper_220)
    task = replace(paper_220.task, grasp_force=axes["grasp_force"][0],
                   rotation_force=axes["rotation_force"][0],
                   release_force=axes["release_force"][0], release_strategy="press")
    assert axes["release_force"][0] == paper_220.task.release_force
    return plan(paper_220, task)


@pytest.mark.parametrize("seed", [10, 17, 42, 55, 63, 70])
def test_chosen_plan_on_the_station_seeds_that_failed(chosen, seed: int) -> None:
    """Seeds where the robust plan failed on the default station (a slip of finger 3 or a
    corner in the release): the host's feed-forward doubled a resting axis's stage error
    and led the place's braking by ~1.6 um (station/streaming.py), and 30 uN of release
    left finger 3 too narrow a cone for a face seating from a tilt."""
    from microdex.station.clock import ManualClock
    from microdex.station.station import station_from_url
    from microdex.station.twin import DigitalTwin

    st = station_from_url("sim", clock=ManualClock(), seed=seed)
    run = DigitalTwin(chosen.scene, st, refresh=0).run(chosen, period=0.01)
    assert run.trace.outcome.success, run.trace.describe()


def test_cli_spec_needs_robust(examples_dir: Path, spec_path: Path) -> None:
    res = CliRunner().invoke(app, ["plan", str(examples_dir / "paper_220um.toml"),
                                   str(spec_path)])
    assert res.exit_code == 2 and "is read only with --robust" in res.output


def test_cli_robust_refuses_a_sweep(examples_dir: Path, tmp_path: Path) -> None:
    f = tmp_path / "sweep.toml"
    f.write_text(f'scene = "{examples_dir / "paper_220um.toml"}"\n[campaign.sweep]\n'
                 'friction = [0.25, 0.3]\n')
    res = CliRunner().invoke(app, ["plan", str(examples_dir / "paper_220um.toml"),
                                   "--robust", str(f)])
    assert res.exit_code == 2 and "campaign.sweep" in res.output
