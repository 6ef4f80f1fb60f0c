"""The fifth inputs audit: plan files edited by hand or of another version, calibrations of
another finger count, replay folders whose positions.json lies, input files far larger
than any (bounded time and memory), and outputs that are the command's own input. Each bad
input ends with one line naming the field, the value and the rule (exit code 2), before
anything moves or any file is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hostile_inputs import assert_bad_input, invoke, plan_doc

from microdex.calibration.synthetic_rig import SyntheticRig
from microdex.errors import InputError
from microdex.io import calibration_to_dict, load_calibration, save_calibration
from microdex.io.calib_replay import calibrate_from_folder, record_folder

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
    # JSON true equals 1 in Python
    ("version true", {**plan_doc(), "version": True}, ("plan.version: True", "must be 1")),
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


# -- replay folders whose positions.json lies ----------------------------------------------


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rig = SyntheticRig(seed=0)
    root = tmp_path_factory.mktemp("replay") / "rep"
    return record_folder(root, rig, rig.camera, rig.grids((3, 3)), rig.camera_model)


def _copy(folder: Path, to: Path) -> Path:
    to.mkdir()
    for p in folder.iterdir():
        (to / p.name).write_bytes(p.read_bytes())
    return to


def _edit_positions(root: Path, edit: object) -> None:
    doc = json.loads((root / "positions.json").read_text())
    edit(doc["fingers"])  # type: ignore[operator]
    (root / "positions.json").write_text(json.dumps(doc))


def test_images_positions_json_does_not_list_are_refused(folder: Path, tmp_path: Path) -> None:
    """positions.json listing 8 of finger 1's 9 images calibrated on the 8, silently."""
    rep = _copy(folder, tmp_path / "rep")
    _edit_positions(rep, lambda f: f[0].pop())
    with pytest.raises(InputError, match=r"finger1_008\.png") as err:
        calibrate_from_folder(rep)
    assert err.value.field == "positions.json fingers[0]" and "8 positions" in str(err.value)


def test_positions_far_beyond_any_stage_travel_are_refused(folder: Path,
                                                           tmp_path: Path) -> None:
    """Positions written in µm instead of m (×1e6) calibrated, with axes 1e6 times the work
    frame's speed ("plan with stages.velocity = 0 mm/s")."""
    rep = _copy(folder, tmp_path / "rep")
    _edit_positions(rep, lambda f: f.__setitem__(1, [[x * 1e6, y * 1e6] for x, y in f[1]]))
    res, s = invoke("calibrate", "--camera", f"replay:{rep}", "-o", str(tmp_path / "c.json"))
    assert_bad_input(res, s, "positions.json fingers[1]", "travel")
    assert not (tmp_path / "c.json").exists()


def test_a_smaller_recording_over_a_larger_one_calibrates(folder: Path,
                                                          tmp_path: Path) -> None:
    """Recording a 2×2 grid into a 3×3 folder left its images 4 to 8 behind."""
    rep = _copy(folder, tmp_path / "rep")
    rig = SyntheticRig(seed=1)
    record_folder(rep, rig, rig.camera, rig.grids((2, 2)), rig.camera_model)
    assert sorted(p.name for p in rep.glob("finger1_*.png")) == [
        f"finger1_00{k}.png" for k in range(4)]
    cal = calibrate_from_folder(rep)
    assert all(len(f.inliers) == 4 for f in cal.fingers)


# -- huge plan files: the sample budget bounds the parse, not only what it returns ---------


def test_a_plan_with_more_elements_than_the_budget_is_refused_before_parsing(
        tmp_path: Path) -> None:
    """A 180 MB file of 20 million times took 28 s and 3.2 GB to parse before the samples
    budget refused it. The budget now bounds its commas before any parsing: this
    file is not even JSON at its end, and the budget, not the syntax, is what is named."""
    path = tmp_path / "p.json"
    path.write_text('{"format": "microdex.plan", "samples": {"t": [' + "0," * 300_000 + "oops")
    res, s = invoke("--budget", "samples=1000", "run", str(path), "--dry-run")
    assert_bad_input(res, s, "budget samples exceeded", "300001 commas")


def test_a_plan_at_its_samples_budget_still_runs(tmp_path: Path) -> None:
    """The bound is exact for the samples (22 elements each at most) and leaves room for the
    rest of a full plan: a plan of N samples runs under a budget of N."""
    doc = plan_doc()
    n = len(doc["samples"]["t"])
    res, _ = invoke("--budget", f"samples={n}", "run", str(_plan(tmp_path, doc)), "--dry-run")
    assert res.exit_code == 0 and "plan valid" in res.stdout, res.stderr


# -- huge text files: bounded memory, and scene files of a scene's size ---------------------


def _reference_depth(text: str, syntax: str) -> int:
    """nesting_depth computed character by character (strings and comments removed by the
    same rule): the deepest bracket, or in TOML the most parts of a dotted key."""
    from microdex.io.text_input import _STRINGS

    bare = _STRINGS[syntax].sub("", text)
    depth = deepest = 0
    dots = most_dots = 0
    key = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_- \t.")
    for ch in bare:
        depth += (ch in "[{") - (ch in "]}")
        deepest = max(deepest, depth)
        dots = dots + (ch == ".") if ch in key else 0
        most_dots = max(most_dots, dots)
    return max(deepest, most_dots + 1) if syntax == "toml" else deepest


@pytest.mark.parametrize("syntax", ["json", "toml"])
def test_nesting_depth_read_in_chunks_is_the_characterwise_count(syntax: str) -> None:
    """Chunks of 1 to 7 bytes split brackets and dotted keys everywhere: the depth is the
    one counted character by character."""
    import random

    from microdex.io.text_input import nesting_depth

    rng = random.Random(5)
    for _ in range(300):
        text = "".join(rng.choice('[]{}a.b. =#"\'\n1,') for _ in range(rng.randrange(40)))
        want = _reference_depth(text, syntax)
        for chunk in (1, 2, 3, 7, 1 << 20):
            assert nesting_depth(text, syntax, chunk=chunk) == want, (text, chunk)


def test_the_nesting_check_of_a_large_file_takes_memory_of_its_size() -> None:
    """A plan file of 200 MB of spaces took 3.5 GB to check (int64 arrays of every byte)
    and a scene file of 200 MB 5.3 GB; the check now holds a copy of the text and fixed
    chunks."""
    import tracemalloc

    from microdex.io.text_input import nesting_depth

    text = "[" + " " * (16 << 20) + "]"
    for syntax in ("json", "toml"):
        tracemalloc.start()
        try:
            assert nesting_depth(text, syntax) == 1
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 3 * len(text) + (64 << 20), (syntax, peak / 2**20)


def test_a_scene_file_larger_than_any_scene_is_refused_before_parsing(tmp_path: Path) -> None:
    """A 200 MB scene file (a scene and a sea of spaces) took 22 s and 5.3 GB, then
    designed; a scene is kilobytes (20,000 vertices: 0.7 MB)."""
    from hostile_inputs import EXAMPLE

    from microdex.io.text_input import MAX_TOML_BYTES

    path = tmp_path / "s.toml"
    path.write_text(EXAMPLE.read_text() + "\n" + " " * MAX_TOML_BYTES + "\n")
    res, s = invoke("design", str(path))
    assert_bad_input(res, s, "s.toml", f"larger than {MAX_TOML_BYTES >> 20} MiB")


def test_a_bare_plan_far_beyond_the_travel_is_one_short_line(tmp_path: Path) -> None:
    """Bases at 1e300 m: the station's refusal printed the position in full, 305 digits."""
    doc = {"format": "microdex.plan", "samples": {"t": [0.0, 1.0],
                                                  "base": [[[1e300, 0.0]] * 3] * 2}}
    res, s = invoke("run", str(_plan(tmp_path, doc)), "--dry-run")
    line = assert_bad_input(res, s, "finger 1 x", "position 1e+303 mm beyond travel 9.000000")
    assert len(line) < 200, line


def test_a_calibration_or_positions_file_of_version_true_is_refused(folder: Path,
                                                                   tmp_path: Path) -> None:
    """JSON's true equals 1 in Python: both files of version true were read as version 1."""
    doc = calibration_to_dict(SyntheticRig().true_calibration())
    path = tmp_path / "cal.json"
    path.write_text(json.dumps({**doc, "version": True}))
    with pytest.raises(InputError) as err:
        load_calibration(path)
    assert err.value.field == "version"
    rep = _copy(folder, tmp_path / "rep")
    positions = json.loads((rep / "positions.json").read_text())
    (rep / "positions.json").write_text(json.dumps({**positions, "version": True}))
    with pytest.raises(InputError) as err:
        calibrate_from_folder(rep)
    assert err.value.field == "positions.json version"


# -- an output that is the command's own input ----------------------------------------------


def test_a_plan_written_over_its_own_scene_file_is_refused(tmp_path: Path) -> None:
    """`plan s.toml -o s.toml` replaced the scene file with the plan."""
    from hostile_inputs import EXAMPLE

    scene = tmp_path / "s.toml"
    scene.write_text(EXAMPLE.read_text())
    (tmp_path / "link.toml").symlink_to(scene)
    for out in (scene, tmp_path / "link.toml"):
        res, s = invoke("plan", str(scene), "-o", str(out))
        assert_bad_input(res, s, "--output", "is the scene file")
        assert scene.read_text() == EXAMPLE.read_text()


@pytest.mark.parametrize("extra", [[], ["--closed-loop"]])
def test_a_run_log_written_over_the_plan_it_runs_is_refused(tmp_path: Path,
                                                             extra: list[str]) -> None:
    """`run p.json --log p.json` replaced the plan with the run log (the next run: "is not
    JSON")."""
    path = _plan(tmp_path, plan_doc())
    before = path.read_text()
    res, s = invoke("run", str(path), "--log", str(path), *extra)
    assert_bad_input(res, s, "--log", "is the plan file")
    assert path.read_text() == before


def test_a_run_log_written_over_the_calibration_is_refused(tmp_path: Path) -> None:
    cal = save_calibration(SyntheticRig().true_calibration(), tmp_path / "c.json")
    before = cal.read_text()
    res, s = invoke("run", str(_plan(tmp_path, plan_doc())), "--calibration", str(cal),
                    "--log", str(cal))
    assert_bad_input(res, s, "--log", "is the calibration file")
    assert cal.read_text() == before


def test_a_calibration_written_over_its_replay_folders_positions_is_refused(
        folder: Path, tmp_path: Path) -> None:
    """`calibrate --camera replay:DIR -o DIR/positions.json` replaced the recording's
    positions with the calibration: the folder calibrated no more."""
    rep = _copy(folder, tmp_path / "rep")
    before = (rep / "positions.json").read_text()
    res, s = invoke("calibrate", "--camera", f"replay:{rep}", "-o", str(rep / "positions.json"))
    assert_bad_input(res, s, "--output", "is the replay positions file")
    assert (rep / "positions.json").read_text() == before


def test_a_calibration_or_positions_file_larger_than_any_is_refused_before_parsing(
        folder: Path, tmp_path: Path) -> None:
    """Both were read up to 256 MiB (a 200 MB calibration file: seconds and gigabytes to
    parse); a calibration of 3 fingers x 10,000 points is 3 MB."""
    from microdex.io.text_input import MAX_SMALL_JSON_BYTES

    pad = " " * (MAX_SMALL_JSON_BYTES + 1)
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(calibration_to_dict(SyntheticRig().true_calibration())) + pad)
    with pytest.raises(InputError, match=f"larger than {MAX_SMALL_JSON_BYTES >> 20} MiB"):
        load_calibration(path)
    rep = _copy(folder, tmp_path / "rep")
    (rep / "positions.json").write_text((rep / "positions.json").read_text() + pad)
    with pytest.raises(InputError, match=r"positions\.json.*larger than"):
        calibrate_from_folder(rep)
