"""`--resume` reads only this campaign's trials: a folder of another scene, parts of another
campaign, edited rows (trial ids, duplicates, draws, NaN, out-of-range metrics) are refused
in one line naming the file, the column and the rule; a part cut short by a crash of the
machine is set aside and its trials run again (to the uninterrupted table)."""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from microdex.campaign import CampaignFolder, run_campaign, spec_from_table, tables_equal
from microdex.campaign.design import trial
from microdex.campaign.folder import PARTS
from microdex.cli.campaign import campaign
from microdex.errors import InputError

SPEC = {"trials": 6, "seed": 3, "vary": {
    "friction": {"dist": "uniform", "low": 0.25, "high": 0.4}, "stage_noise": "0.05 um"}}


@pytest.fixture(scope="module")
def spec():
    return spec_from_table(SPEC)


@pytest.fixture(scope="module")
def reference(paper_220, paper_220_plan):
    return run_campaign(paper_220, SPEC, workers=1, plan=paper_220_plan, progress=False)


@pytest.fixture(scope="module")
def killed(paper_220, paper_220_plan, spec, tmp_path_factory) -> Path:
    """A folder of the campaign killed with its 6 trials in parts (one per trial inline)."""
    d = tmp_path_factory.mktemp("killed") / "c"
    with CampaignFolder.open(d, spec, nominal=paper_220) as f:
        run_campaign(paper_220, spec, workers=1, plan=paper_220_plan, progress=False,
                     on_rows=f.append)
    assert len(_parts(d)) == 6
    return d


def _parts(d: Path) -> list[Path]:
    return sorted((d / PARTS).glob("part-*.parquet"))


def _copy(killed: Path, tmp_path: Path) -> Path:
    d = tmp_path / "c"
    shutil.copytree(killed, d)
    return d


def _edit(part: Path, change: Callable[[list[dict[str, Any]]], None]) -> None:
    """Rewrite a part with its rows changed, keeping its schema (and metadata)."""
    t = pq.read_table(part)
    rows = t.to_pylist()
    change(rows)
    pq.write_table(pa.Table.from_pylist(rows, schema=t.schema), part)


def _refused(d: Path, spec, *match: str, nominal=None) -> str:
    with pytest.raises(InputError) as e:
        CampaignFolder.open(d, spec, resume=True, nominal=nominal)
    text = str(e.value)
    assert "\n" not in text
    for m in match:
        assert m in text, text
    return text


def _set(column: str, value: Any, row: int = 0) -> Callable[[list[dict[str, Any]]], None]:
    def change(rows: list[dict[str, Any]]) -> None:
        rows[row][column] = value
    return change


@pytest.mark.parametrize(("column", "value", "rule"), [
    ("trial", 99, "is not a trial of this campaign (0 to 5)"),
    ("trial", -1, "is not a trial of this campaign (0 to 5)"),
    ("cell", 1, "must be 0, the sweep cell of trial 0"),
    ("friction", 0.5, "is not the value this campaign draws for trial 0"),
    ("friction", math.nan, "is not the value this campaign draws for trial 0"),
    ("success", None, "must be true or false"),
    ("peak_force1_uN", -3.0, "must be >= 0 or NaN"),
    ("peak_force2_uN", math.inf, "must be >= 0 or NaN"),
    ("pose_error_um", math.inf, "must be >= 0 or NaN"),
    ("angle_error_deg", 400.0, "must lie in [-180, 180] or be NaN"),
    ("min_friction_margin_uN", -math.inf, "must be finite or NaN"),
    ("events", -2, "must be >= 0"),
    ("failure_finger", 7, "must be 1, 2, 3 or empty"),
])
def test_an_edited_row_is_refused_naming_the_file_and_column(
        killed: Path, spec, tmp_path: Path, column: str, value: Any, rule: str) -> None:
    d = _copy(killed, tmp_path)
    part = _parts(d)[0]
    _edit(part, _set(column, value))
    _refused(d, spec, str(part), column, rule)


def test_a_success_with_a_cause_and_a_failure_without_one_are_refused(
        killed: Path, spec, tmp_path: Path) -> None:
    d = _copy(killed, tmp_path)
    part = _parts(d)[0]
    row = pq.read_table(part).to_pylist()[0]
    _edit(part, _set("cause", None if not row["success"] else "dropped"))
    _refused(d, spec, str(part), "cause", "success" if row["success"] else "failure")


def test_a_trial_given_twice_is_refused_unless_both_rows_agree(
        killed: Path, spec, tmp_path: Path) -> None:
    d = _copy(killed, tmp_path)
    first, second = _parts(d)[:2]
    _edit(first, lambda rows: rows.append(dict(rows[0])))  # twice in one file
    _refused(d, spec, str(first), "trial", "is given twice")

    d = _copy(killed, tmp_path / "b")
    first, second = _parts(d)[:2]
    row0 = pq.read_table(first).to_pylist()[0]
    # the same trial in two files, its metrics differing: rows of two different runs
    _edit(second, lambda rows: rows.__setitem__(0, {**row0, "events": row0["events"] + 1}))
    _refused(d, spec, str(second), "trial", "differs from its row in")

    d = _copy(killed, tmp_path / "c")
    first, second = _parts(d)[:2]
    row0 = pq.read_table(first).to_pylist()[0]
    _edit(second, lambda rows: rows.append(dict(row0)))  # a kill between the final table
    with CampaignFolder.open(d, spec, resume=True, nominal=None) as f:  # and the parts' removal
        assert f.previous is not None and f.previous.num_rows == 6


def test_a_part_of_more_rows_than_the_campaign_has_trials_is_refused_before_its_rows_are_read(
        killed: Path, spec, tmp_path: Path) -> None:
    d = _copy(killed, tmp_path)
    part = _parts(d)[0]
    _edit(part, lambda rows: rows.extend([dict(rows[0])] * 10))
    _refused(d, spec, str(part), "holds 11 rows", "6 trials")


def test_a_part_of_another_campaign_is_refused(paper_220, paper_220_plan, killed: Path,
                                               spec, tmp_path: Path) -> None:
    """Draws that do not depend on the seed (a fixed stage noise) look alike in two
    campaigns of different seeds: each part names the campaign it belongs to."""
    fixed = {"trials": 2, "seed": 3, "vary": {"stage_noise": "0.05 um"}}
    a, b = tmp_path / "a", tmp_path / "b"
    for d, seed in ((a, 3), (b, 4)):
        s = spec_from_table({**fixed, "seed": seed})
        with CampaignFolder.open(d, s, nominal=paper_220) as f:
            run_campaign(paper_220, s, workers=1, plan=paper_220_plan, progress=False,
                         on_rows=f.append)
    foreign = _parts(b)[0]
    shutil.copy(foreign, _parts(a)[0])
    _refused(a, spec_from_table(fixed), _parts(a)[0].name, "of another campaign",
             nominal=paper_220)


@pytest.mark.parametrize(("change", "words"), [
    ({"trials": 7}, "trials 6 there, 7 here"),
    ({"seed": 4}, "seed 3 there, 4 here"),
    ({"vary": {"friction": 0.3}}, "vary {'friction': {'dist': 'uniform'"),
])
def test_another_spec_is_named_by_its_first_difference(
        killed: Path, tmp_path: Path, change: dict[str, Any], words: str) -> None:
    """A resume with another --trials was "holds a campaign with another spec", no more."""
    d = _copy(killed, tmp_path)
    text = _refused(d, spec_from_table({**SPEC, **change}), "another spec", words)
    assert "resume with the same spec" in text


def test_another_scene_is_refused_on_resume(paper_220, su8_400, killed: Path, spec,
                                            tmp_path: Path) -> None:
    d = _copy(killed, tmp_path)
    _refused(d, spec, "campaign.json", "another scene", nominal=su8_400)
    with CampaignFolder.open(d, spec, resume=True, nominal=paper_220) as f:
        assert f.previous is not None and f.previous.num_rows == 6


def test_the_cli_refuses_to_resume_with_an_edited_scene(examples_dir, tmp_path: Path) -> None:
    """The scene file edited between the runs: the resumed folder mixed two scenes' trials."""
    scene = tmp_path / "scene.toml"
    text = (examples_dir / "paper_220um.toml").read_text(encoding="utf-8")
    scene.write_text(text, encoding="utf-8")
    app = typer.Typer()
    app.command()(campaign)
    out = tmp_path / "c"
    args = [str(scene), "--trials", "1", "--workers", "1", "-o", str(out)]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    assert "friction = 0.25" in text
    scene.write_text(text.replace("friction = 0.25", "friction = 0.3", 1), encoding="utf-8")
    res = CliRunner().invoke(app, [*args, "--resume"])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and lines[-1].startswith("error: --resume"), lines
    assert "another scene" in lines[-1]


def test_a_part_cut_short_by_a_crash_runs_its_trials_again(
        paper_220, paper_220_plan, killed: Path, spec, reference, tmp_path: Path) -> None:
    """Parts are renamed into place, never fsync()ed: a crash of the machine may leave the
    last ones cut short. Like the trials in flight of a kill, their trials run again."""
    d = _copy(killed, tmp_path)
    cut, empty = _parts(d)[-2:]
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    empty.write_bytes(b"")
    with CampaignFolder.open(d, spec, resume=True, nominal=paper_220) as f:
        assert f.cut_short == [cut, empty]
        assert f.previous is not None and f.previous.column("trial").to_pylist() == [0, 1, 2, 3]
        rest = run_campaign(paper_220, spec, workers=1, plan=paper_220_plan, progress=False,
                            resume=f.previous, on_rows=f.append)
        assert rest.ran == 2
        f.finish(rest, figures=False)
    assert tables_equal(pq.read_table(d / "results.parquet"), reference.table)


def test_a_part_that_is_no_regular_file_is_refused(killed: Path, spec, tmp_path: Path) -> None:
    d = _copy(killed, tmp_path)
    (d / PARTS / "part-000099.parquet").mkdir()
    _refused(d, spec, "part-000099.parquet", "is not a regular file")


def test_run_campaign_refuses_a_resume_table_of_other_draws(
        paper_220, paper_220_plan, spec, reference) -> None:
    other = run_campaign(paper_220, {**SPEC, "seed": 4, "trials": 2}, workers=1,
                         plan=paper_220_plan, progress=False)
    assert trial(spec, 0).values["friction"] != other.table.column("friction")[0].as_py()
    with pytest.raises(InputError, match=r"friction.*is not the value this campaign draws"):
        run_campaign(paper_220, spec, workers=1, plan=paper_220_plan, progress=False,
                     resume=other.table)


def test_the_cli_checks_each_resumed_row_once(examples_dir, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """`campaign --resume` checked every row twice: when the folder was opened, and again
    in run_campaign (0.08 s per 1000 rows). Each is checked once, and still checked."""
    from microdex.campaign import resumed

    app = typer.Typer()
    app.command()(campaign)
    args = [str(examples_dir / "paper_220um.toml"), "--trials", "3", "--workers", "1",
            "-o", str(tmp_path / "c")]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    checked: list[int] = []
    check_row = resumed.check_row

    def counted(row: dict[str, Any], spec: Any, where: str) -> int:
        checked.append(row["trial"])
        return check_row(row, spec, where)

    monkeypatch.setattr(resumed, "check_row", counted)
    again = CliRunner().invoke(app, [*args, "--resume"])
    assert again.exit_code == 0, again.output
    assert sorted(checked) == [0, 1, 2], checked


def test_rows_checked_for_another_spec_are_refused(spec) -> None:
    from microdex.campaign.resumed import gathered_rows, kept_rows

    other = spec_from_table({**SPEC, "seed": 4})
    none_yet = gathered_rows(spec, [])
    assert kept_rows(none_yet, spec) == []
    with pytest.raises(InputError, match=r"^resume holds rows checked for another campaign "
                                         r"spec$"):
        kept_rows(none_yet, other)


def test_unchecked_rows_cannot_pass_as_checked(spec) -> None:
    """run_campaign takes a ResumedRows' rows as they are: a library caller cannot make one
    around rows no check has seen."""
    from microdex.campaign.resumed import ResumedRows

    with pytest.raises(TypeError, match=r"made by microdex\.campaign\.resumed\.gathered_rows"):
        ResumedRows(spec, {0: {"trial": 0}})


def test_a_replace_cannot_pass_other_rows_or_another_spec_as_checked(spec) -> None:
    """dataclasses.replace copies every field, the proof of the check too: rows or a spec
    put in by it were never checked together."""
    import copy
    import dataclasses
    import pickle

    from microdex.campaign.resumed import gathered_rows, kept_rows

    checked = gathered_rows(spec, [])
    other = spec_from_table({**SPEC, "seed": 4})
    with pytest.raises(TypeError, match=r"made by microdex\.campaign\.resumed\.gathered_rows"):
        dataclasses.replace(checked, spec=other)
    with pytest.raises(TypeError, match=r"made by microdex\.campaign\.resumed\.gathered_rows"):
        dataclasses.replace(checked, rows={0: {"trial": 0}})
    for same in (dataclasses.replace(checked), copy.deepcopy(checked),
                 pickle.loads(pickle.dumps(checked))):  # as a worker would receive it
        assert kept_rows(dataclasses.replace(same), spec) == []
