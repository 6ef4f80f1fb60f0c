"""The fifth inputs audit: plan files edited by hand or of another version, calibrations of
another finger count, and replay folders whose positions.json lies. Each bad input ends
with one line naming the field, the value and the rule (exit code 2), before anything
moves or any file is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hostile_inputs import assert_bad_input, invoke, plan_doc

from microdex.calibration.synthetic_rig import SyntheticRig
from microdex.errors import InputError
from microdex.io import calibration_to_dict, load_calibration, save_calibration

# -- plan files: a full plan is never run as a bare trajectory -----------------------------


def _plan(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    return path


def _without(doc: dict, *keys: str) -> dict:
    for k in keys:
        doc.pop(k)
    return doc


def _slow_scene(doc: dict) -> dict:
    """The plan with its scene's stages slowed far below the plan's own speed."""
    doc["scene"]["stages"]["velocity"] = "0.001 mm/s"
    return doc


@pytest.mark.parametrize(("name", "doc", "words"), [
    # version 2 with no scene ran as a bare trajectory: "plan valid for sim"
    ("another version, no scene", {**_without(plan_doc(), "scene"), "version": 2},
     ("plan.version: 2", "must be 1")),
    ("another version, bare", {"format": "microdex.plan", "version": 2,
                               "samples": plan_doc()["samples"]},
     ("plan.version: 2", "must be 1")),
    # a scene without its version: the scene (slow stages) was ignored, the plan ran bare
    ("a scene without version", _without(_slow_scene(plan_doc()), "version"),
     ("plan.version", "must be 1")),
    # phases, task and checks of a full plan, its scene deleted: ran bare, unchecked
    ("a full plan without its scene", _without(plan_doc(), "scene"),
     ("scene", "is required")),
])
def test_a_damaged_full_plan_is_not_run_as_a_bare_trajectory(
        tmp_path: Path, name: str, doc: dict, words: tuple[str, ...]) -> None:
    path = _plan(tmp_path, doc)
    for cmd in (["run", "--dry-run"], ["run"], ["simulate"]):
        res, s = invoke(*cmd, str(path))
        assert_bad_input(res, s, *words)


def test_a_bare_plan_still_runs(tmp_path: Path) -> None:
    d = plan_doc()
    for doc in ({"format": "microdex.plan", "samples": d["samples"]},
                {"format": "microdex.plan", "version": 1, "samples": d["samples"]}):
        res, _ = invoke("run", str(_plan(tmp_path, doc)), "--dry-run")
        assert res.exit_code == 0 and "plan valid" in res.stdout, res.stderr


@pytest.mark.parametrize(("edit", "field"), [
    (lambda g: g.update(pickup=[2, 2]), "gait.pickup"),
    (lambda g: g["regrasps"][0].update(new=3, replaces=3), "gait.regrasps[0].new"),
])
def test_a_gait_naming_one_finger_twice_is_refused(tmp_path: Path, edit: object,
                                                    field: str) -> None:
    """A pick-up by fingers 2 and 2 was read, and reported as such."""
    doc = plan_doc()
    edit(doc["gait"])  # type: ignore[operator]
    res, s = invoke("simulate", str(_plan(tmp_path, doc)))
    assert_bad_input(res, s, field, "different")


# -- calibration files of another finger count ---------------------------------------------


@pytest.mark.parametrize("count", [1, 2, 4])
def test_a_calibration_of_another_finger_count_is_refused_on_load(
        tmp_path: Path, count: int) -> None:
    """`calibrate --check` called a 2-finger file "valid calibration of 2 fingers"; only
    `run` refused it, after the check had passed it."""
    doc = calibration_to_dict(SyntheticRig().true_calibration())
    doc["fingers"] = [dict(doc["fingers"][k % 3], finger=k + 1) for k in range(count)]
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        load_calibration(path)
    assert err.value.field == "fingers" and f"{count} fingers" in str(err.value)
    res, s = invoke("calibrate", "--check", str(path))
    assert_bad_input(res, s, "fingers", "must calibrate the station's 3 fingers")


def test_a_calibration_of_three_fingers_still_loads(tmp_path: Path) -> None:
    cal = SyntheticRig().true_calibration()
    assert len(load_calibration(save_calibration(cal, tmp_path / "c.json")).fingers) == 3
