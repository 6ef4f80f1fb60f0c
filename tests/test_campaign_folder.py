"""The campaign's output folder: parts written as trials finish, resume from them, the lock,
the refusals (a folder in use, an earlier campaign, another spec), stale files."""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from microdex.campaign import CampaignFolder, run_campaign, spec_from_table, tables_equal
from microdex.campaign.folder import PARTS
from microdex.cli.campaign import campaign
from microdex.errors import InputError

SPEC = {"trials": 6, "seed": 3, "vary": {
    "friction": {"dist": "uniform", "low": 0.25, "high": 0.4}, "stage_noise": "0.05 um"}}


def _cli(args: list[str]) -> tuple[int, list[str]]:
    app = typer.Typer()
    app.command()(campaign)
    res = CliRunner().invoke(app, args)
    return res.exit_code, [ln for ln in res.output.splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def spec():
    return spec_from_table(SPEC)


@pytest.fixture(scope="module")
def reference(paper_220, paper_220_plan):
    return run_campaign(paper_220, SPEC, workers=1, plan=paper_220_plan, progress=False)


def test_parts_are_written_as_trials_finish_and_resume_reads_them(
        paper_220, paper_220_plan, spec, reference, tmp_path: Path) -> None:
    d = tmp_path / "c"
    seen: list[int] = []

    def stop(done: int, total: int) -> None:
        # the part of each finished trial is on disk before the progress callback
        seen.append(len(list((d / PARTS).glob("part-*.parquet"))))
        if done == 4:
            raise KeyboardInterrupt

    with CampaignFolder.open(d, spec) as f:  # closed without `finish`: as if killed
        part = run_campaign(paper_220, SPEC, workers=1, plan=paper_220_plan, progress=False,
                            on_rows=f.append, on_progress=stop)
    assert part.interrupted and seen == [1, 2, 3, 4]
    assert not (d / "results.parquet").exists()
    (d / PARTS / ".part-000005.x1y2.parquet").write_bytes(b"PAR1 cut short by a kill")
    with CampaignFolder.open(d, spec, resume=True) as f:
        assert f.previous is not None and f.previous.column("trial").to_pylist() == [0, 1, 2, 3]
        assert not list((d / PARTS).glob(".part-*"))  # the dead writer's temporary is gone
        rest = run_campaign(paper_220, SPEC, workers=1, plan=paper_220_plan, progress=False,
                            resume=f.previous, on_rows=f.append)
        assert rest.plan_info["resumed_trials"] == 4 and rest.ran == 2
        f.finish(rest, figures=False)
    assert tables_equal(pq.read_table(d / "results.parquet"), reference.table)
    assert not (d / PARTS).exists()  # the parts are in the final table now
    with CampaignFolder.open(d, spec, resume=True) as f:  # resuming a finished campaign
        assert f.previous is not None and tables_equal(f.previous, reference.table)


def test_a_folder_in_use_is_refused_with_one_line(spec, tmp_path: Path, examples_dir) -> None:
    d = tmp_path / "c"
    with CampaignFolder.open(d, spec):
        with pytest.raises(InputError, match=f"in use by another campaign \\(pid {os.getpid()}"):
            CampaignFolder.open(d, spec, resume=True)
        code, lines = _cli([str(examples_dir / "paper_220um.toml"), "--trials", "2",
                            "-o", str(d)])
        assert code == 2 and len(lines) == 2, lines  # the "campaign: ..." line, the error
        assert lines[1].startswith("error: -o") and "in use by another campaign" in lines[1]
    CampaignFolder.open(d, spec).close()  # free again once the holder is gone


def test_an_earlier_campaign_is_kept_unless_resumed(paper_220, paper_220_plan, spec,
                                                    reference, tmp_path: Path) -> None:
    d = tmp_path / "c"
    with CampaignFolder.open(d, spec) as f:
        f.finish(reference, figures=False)
    with pytest.raises(InputError, match="already holds a campaign"):
        CampaignFolder.open(d, spec)
    other = spec_from_table({**SPEC, "seed": 4})
    with pytest.raises(InputError, match="another spec"):
        CampaignFolder.open(d, other, resume=True)
    with pytest.raises(InputError, match="holds no campaign to resume"):
        CampaignFolder.open(tmp_path / "none", spec, resume=True)
    assert not (tmp_path / "none").exists()


def test_an_earlier_campaigns_figures_are_removed(
        paper_220, paper_220_plan, spec, reference, tmp_path: Path) -> None:
    d = tmp_path / "c"
    d.mkdir()
    (d / "success_vs_radius.png").write_bytes(b"an earlier campaign's figure")
    with CampaignFolder.open(d, spec) as f:
        f.finish(reference)
    assert (d / "success_vs_friction.png").exists()
    assert not (d / "success_vs_radius.png").exists()


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000,
                                  '{"spec": ' + "7" * 5000 + "}", "\udcff"])
def test_a_damaged_manifest_is_one_line_on_resume(spec, tmp_path: Path, text: str) -> None:
    """campaign.json nested 100,000 deep raised a RecursionError through --resume."""
    d = tmp_path / "c"
    CampaignFolder.open(d, spec).close()
    (d / "campaign.json").write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(InputError, match=r"campaign\.json' cannot be read") as e:
        CampaignFolder.open(d, spec, resume=True)
    assert "\n" not in str(e.value)


@pytest.mark.timeout(60)  # the pipe was waited on forever: fail, never hang the suite
@pytest.mark.parametrize(("name", "target"), [("campaign.json", "fifo"),
                                              ("summary.json", "fifo"),
                                              ("campaign.json", "/dev/zero")])
def test_a_manifest_that_is_no_regular_file_is_one_line_on_resume(
        spec, tmp_path: Path, name: str, target: str) -> None:
    """A folder someone else wrote: its campaign.json a pipe (read forever) or a link to
    /dev/zero (read until the kernel killed the process, exit 137)."""
    d = tmp_path / "c"
    CampaignFolder.open(d, spec).close()
    (d / "campaign.json").unlink()
    if target == "fifo":
        os.mkfifo(d / name)
    else:
        (d / name).symlink_to(target)
    with pytest.raises(InputError, match=rf"{name}' is not a regular file") as e:
        CampaignFolder.open(d, spec, resume=True)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("huge", [False, True])
def test_more_local_workers_than_four_a_core_is_one_line(tmp_path: Path, examples_dir,
                                                         huge: bool) -> None:
    """`--workers 99999` forked worker after worker until the kernel killed the campaign
    (exit 137); nothing is started now, nothing written."""
    from microdex.campaign.execute import MAX_LOCAL_WORKERS

    n = 10**5 if huge else MAX_LOCAL_WORKERS + 1
    code, lines = _cli([str(examples_dir / "paper_220um.toml"), "--trials", "2",
                        "--workers", str(n), "-o", str(tmp_path / "c")])
    assert code == 2 and lines == [f"error: --workers: {n} must be at most "
                                   f"{MAX_LOCAL_WORKERS} (4 a core)"], lines
    assert not (tmp_path / "c").exists()


def test_a_scene_file_name_that_is_not_utf8_is_recorded_escaped(tmp_path: Path,
                                                                examples_dir) -> None:
    """A scene named with a byte that is not UTF-8 (b'sc\\xffene.toml') stopped the campaign
    with a traceback: campaign.json could not encode its name."""
    import json

    name = os.fsdecode(b"sc\xffene.toml")
    scene = tmp_path / name
    scene.write_bytes((examples_dir / "paper_220um.toml").read_bytes())
    out = tmp_path / "c"
    code, lines = _cli([str(scene), "--trials", "1", "--workers", "1", "-o", str(out)])
    assert code == 0, lines
    for file in ("campaign.json", "summary.json"):
        recorded = json.loads((out / file).read_text(encoding="utf-8"))["scene"]
        assert recorded.endswith("sc\\xffene.toml"), recorded
    code, lines = _cli([str(scene), "--trials", "1", "--workers", "1", "-o", str(out),
                        "--resume"])
    assert code == 0, lines


@pytest.mark.parametrize("meta", [b"{not json", b"[1, 2]", b'"text"', b"1e999"])
def test_a_finished_table_whose_identity_is_no_json_object_is_one_line_on_resume(
        paper_220, paper_220_plan, spec, reference, tmp_path: Path, meta: bytes) -> None:
    """A results table whose campaign metadata was not a JSON object raised a
    JSONDecodeError or an AttributeError through --resume."""
    d = tmp_path / "c"
    with CampaignFolder.open(d, spec) as f:
        f.finish(reference, figures=False)
    table = pq.read_table(d / "results.parquet")
    pq.write_table(table.replace_schema_metadata(
        {**table.schema.metadata, b"microdex.campaign": meta}), d / "results.parquet")
    with pytest.raises(InputError, match=r"results\.parquet.*another campaign") as e:
        CampaignFolder.open(d, spec, resume=True)
    assert "\n" not in str(e.value)
