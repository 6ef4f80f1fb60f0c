"""Running campaigns: identical tables whatever the executor (inline, process pool, Dask
LocalCluster) and the number of workers; Ctrl-C keeps finished trials; result files.
Signals and kills of the command are in test_campaign_kill.py."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from microdex.campaign import CampaignResult, run_campaign, tables_equal

FAST = {  # 16 trials of 0.1-0.7 s each, with successes and several failure causes
    "trials": 16, "seed": 11, "vary": {
        "friction": {"dist": "uniform", "low": 0.25, "high": 0.4},
        "substrate_adhesion": {"dist": "uniform", "low": "1 kPa", "high": "10 kPa"},
        "yield_strength": {"dist": "uniform", "low": "3 GPa", "high": "7 GPa"},
        "calibration_error": {"dist": "uniform", "low": "0 um", "high": "4 um"},
        "stage_noise": "0.05 um",
    }}


@pytest.fixture(scope="module")
def nominal_plan(paper_220):
    from microdex.planning import plan

    return plan(paper_220)


@pytest.fixture(scope="module")
def inline(paper_220, nominal_plan) -> CampaignResult:
    return run_campaign(paper_220, FAST, workers=1, plan=nominal_plan, progress=False)


def test_inline_campaign_has_its_rows(inline: CampaignResult) -> None:
    t = inline.table
    assert t.num_rows == 16 and t.column("trial").to_pylist() == list(range(16))
    assert not inline.interrupted and inline.executor == "inline"
    assert 0 < inline.successes < 16  # a mix of outcomes
    assert sum(k for _, k in inline.causes) == 16 - inline.successes
    for name in ("friction", "substrate_adhesion", "yield_strength", "calibration_error",
                 "stage_noise", "success", "cause", "pose_error_um", "angle_error_deg",
                 "peak_force1_uN", "min_friction_margin_uN", "failure_phase"):
        assert name in t.column_names
    assert t.schema.field("young_modulus" if "young_modulus" in t.column_names
                          else "substrate_adhesion").metadata == {b"unit": b"Pa"}
    lo, hi = inline.interval
    assert lo <= inline.success_rate <= hi


def test_results_do_not_depend_on_workers_or_chunks(paper_220, nominal_plan,
                                                    inline: CampaignResult) -> None:
    two = run_campaign(paper_220, FAST, workers=2, plan=nominal_plan, progress=False,
                       chunk_size=3)
    assert two.executor == "processes" and two.workers == 2
    assert tables_equal(two.table, inline.table)


def test_process_pool_and_dask_give_identical_tables(paper_220, nominal_plan) -> None:
    distributed = pytest.importorskip("distributed")
    pool = run_campaign(paper_220, FAST, workers=2, plan=nominal_plan, progress=False)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        dask = run_campaign(paper_220, FAST, scheduler=cluster.scheduler_address,
                            plan=nominal_plan, progress=False)
    assert dask.executor == "dask" and dask.workers == 2
    assert tables_equal(dask.table, pool.table)


def test_interrupt_by_callback_keeps_finished_trials(paper_220, nominal_plan) -> None:
    def stop(done: int, total: int) -> None:
        if done >= 4:
            raise KeyboardInterrupt

    for workers in (1, 2):
        # on 2 workers, enough chunks that some are still queued when the interrupt comes
        # however fast the trials run (at most a chunk a worker and one more are in flight)
        spec = FAST if workers == 1 else {**FAST, "trials": 64}
        r = run_campaign(paper_220, spec, workers=workers, plan=nominal_plan, progress=False,
                         chunk_size=2, on_progress=stop)
        assert r.interrupted
        assert 4 <= r.completed < spec["trials"]
        ref = run_campaign(paper_220, {**FAST, "trials": 16}, workers=1, plan=nominal_plan,
                           progress=False) if workers == 1 else None
        if ref is not None:  # the kept rows are the same trials as an uninterrupted run
            rows = {row["trial"]: row for row in ref.table.to_pylist()}
            for row in r.table.to_pylist():
                assert str(row) == str(rows[row["trial"]])  # str: NaN == NaN


def test_save_writes_table_summary_figures_and_page(paper_220, nominal_plan,
                                                    tmp_path: Path) -> None:
    spec = {"trials": 1, "seed": 2, "vary": {"substrate_adhesion": "5 kPa"},
            "sweep": {"calibration_error": {"from": "0 um", "to": "6 um", "steps": 3},
                      "friction": [0.25, 0.35]}}
    r = run_campaign(paper_220, spec, workers=1, plan=nominal_plan, progress=False)
    out = r.save(tmp_path / "c")
    names = {p.name for p in out.iterdir()}
    assert {"results.parquet", "summary.json", "campaign.html", "success_map.png",
            "success_vs_friction.png", "success_vs_calibration_error.png"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    assert tables_equal(pq.read_table(out / "results.parquet"), r.table)
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["format"] == "microdex.campaign" and s["completed"] == 6
    assert len(s["cells"]) == 6 and s["cells"][0]["values"] == {"calibration_error": 0.0,
                                                                "friction": 0.25}
    assert s["nominal"]["success"] is True
    page = (out / "campaign.html").read_text(encoding="utf-8")
    assert page.count("data:image/png;base64,") == 3 and "http" not in page


@pytest.mark.parametrize(("args", "needle"), [
    (["--vary", "frction=0.3"], "--vary frction"),
    (["--vary", "friction=gauss:0.3:0.1"], "distribution must be one of"),
    (["--vary", "friction=uniform:1e308:1e308"], "--vary friction.low"),
    (["--trials", "10000000000"], "budget trials"),
    (["--sweep", "friction=0.1:0.4:1000000000"], "budget trials"),
    (["--sweep", "friction=0.1:0.4"], "--sweep friction"),
    (["--workers", "-1"], "--workers"),
    (["--sweep", "friction=0.1,0.2", "--sweep", "radius=3um,4um", "--sweep", "side=1um,2um"],
     "campaign.sweep"),
])
def test_cli_bad_input_is_one_line_and_exit_2(args: list[str], needle: str,
                                              examples_dir) -> None:
    import typer
    from typer.testing import CliRunner

    from microdex.cli.campaign import campaign

    app = typer.Typer()
    app.command()(campaign)
    res = CliRunner().invoke(app, [str(examples_dir / "paper_220um.toml"), *args])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]


def test_resume_completes_an_interrupted_campaign(paper_220, nominal_plan,
                                                  inline: CampaignResult) -> None:
    def stop(done: int, total: int) -> None:
        if done >= 5:
            raise KeyboardInterrupt

    part = run_campaign(paper_220, FAST, workers=1, plan=nominal_plan, progress=False,
                        on_progress=stop)
    assert part.interrupted and part.completed == 5
    rest = run_campaign(paper_220, FAST, workers=2, plan=nominal_plan, progress=False,
                        resume=part.table)
    assert not rest.interrupted and rest.plan_info["resumed_trials"] == 5
    assert tables_equal(rest.table, inline.table)


def test_a_failure_mid_campaign_ends_it_without_waiting_for_running_chunks(
        paper_220, nominal_plan) -> None:
    """The sink fails (a full disk) at the first chunk: the campaign raises at once; the
    chunks then running (already handed to the workers: 32 trials each) are killed, not
    awaited. Judged against the time 32 trials take inline on this machine, now (chunks
    long enough that stopping the pool is small beside one, now that a trial takes 20 ms)."""
    import time

    t0 = time.perf_counter()
    run_campaign(paper_220, {**FAST, "trials": 32}, workers=1, plan=nominal_plan,
                 progress=False)
    chunk = time.perf_counter() - t0
    failed_at: list[float] = []

    def full_disk(rows: list) -> None:
        failed_at.append(time.perf_counter())
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        run_campaign(paper_220, {**FAST, "trials": 192}, workers=2, plan=nominal_plan,
                     progress=False, chunk_size=32, on_rows=full_disk)
    after = time.perf_counter() - failed_at[0]
    print(f"32 trials inline {chunk:.2f} s; the campaign ended {after:.2f} s after the failure")
    assert after < 0.25 * chunk, (after, chunk)


def test_a_kept_pool_runs_several_batches_on_the_same_workers(paper_220, nominal_plan) -> None:
    """`local_pool` (robust planning's rungs): the workers start once and serve every
    `execute(pool=)` call; the rows are the inline run's; another payload is refused."""
    from microdex.campaign.execute import execute, local_pool
    from microdex.campaign.spec import spec_from_table
    from microdex.campaign.worker import WALL, Payload

    payload = Payload(nominal_plan, spec_from_table(FAST))

    def rows(**kw) -> list[dict]:
        got = [execute(payload, progress=False, indices=ks, **kw).rows for ks in ([0, 1], [2, 3])]
        return sorted(({k: v for k, v in r.items() if k != WALL} for b in got for r in b),
                      key=lambda r: r["trial"])

    with local_pool(payload, 2) as pool:
        assert pool is not None
        kept = rows(pool=pool)
        first = set(pool.executor._processes)  # the worker processes, by pid
        rows(pool=pool)
        assert set(pool.executor._processes) == first and 1 <= len(first) <= 2
        with pytest.raises(ValueError, match="another payload"):
            execute(Payload(nominal_plan, spec_from_table(FAST)), pool=pool, progress=False)
    assert repr(kept) == repr(rows(workers=1))  # repr: NaN equals NaN
    assert pool.executor._shutdown_thread


@pytest.mark.parametrize(("total", "size", "workers"), [(1000, 63, 2), (16, 2, 2), (37, 5, 3),
                                                         (3, 64, 2)])
def test_default_chunks_shrink_towards_the_end(total: int, size: int, workers: int) -> None:
    """Guided chunks: every trial once, in order; none larger than `size`; each at most the
    rest over 2 workers (but not below the tail size): the last chunks are small."""
    from microdex.campaign.execute import TAIL_CHUNK, chunk_ranges

    ranges = chunk_ranges(range(total), size, workers)
    assert [k for r in ranges for k in r] == list(range(total))
    done = 0
    for r in ranges:
        rest = total - done
        assert 1 <= len(r) <= size
        assert len(r) <= max(min(TAIL_CHUNK, size), -(-rest // (2 * workers)))
        done += len(r)
    assert len(ranges[-1]) <= max(TAIL_CHUNK, -(-total // (2 * workers)))
    assert [len(r) for r in chunk_ranges(range(10), 3)] == [3, 3, 3, 1]  # fixed sizes


@contextmanager
def another_thread() -> Iterator[None]:
    """A second thread alive in this process for the block (as a progress bar's)."""
    go = threading.Event()
    t = threading.Thread(target=go.wait)
    t.start()
    try:
        yield
    finally:
        go.set()
        t.join()


@pytest.mark.parametrize("threaded", [False, True])
def test_the_nominal_outcome_is_that_of_the_plan_simulated_here(paper_220, nominal_plan,
                                                                threaded: bool) -> None:
    """Made here (workers forked from a process without threads) or by a spawned worker
    (another thread alive), the nominal outcome is the one of simulating the plan without
    perturbation in this process."""
    from microdex.campaign.signals import can_fork
    from microdex.sim import simulate

    with another_thread() if threaded else nullcontext():
        if threaded:
            assert not can_fork()
        r = run_campaign(paper_220, {**FAST, "trials": 2}, workers=2, plan=nominal_plan,
                         progress=False)
    assert r.nominal == simulate(nominal_plan).outcome.to_dict()


def test_workers_are_forked_only_from_a_process_without_threads(nominal_plan,
                                                                tmp_path: Path) -> None:
    """A pool made while another thread runs spawns its workers (fork does not survive
    threads); with this thread alone (as in this test, but for pytest's own) it forks."""
    from microdex.campaign.execute import _new_pool
    from microdex.campaign.spec import spec_from_table
    from microdex.campaign.worker import Payload

    payload = Payload(nominal_plan, spec_from_table(FAST))

    def start_method() -> str:
        pool = _new_pool(payload, 2, str(tmp_path))
        try:
            return str(pool._mp_context.get_start_method())  # type: ignore[attr-defined]
        finally:
            pool.shutdown()

    with another_thread():
        assert start_method() == "spawn"
    if threading.active_count() == 1:
        assert start_method() == "fork"


def test_the_spawn_race_of_a_dying_pool_is_a_worker_death(paper_220, nominal_plan,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker spawned while the pool's manager thread closes the queues (another worker
    died) fails the spawn's own check of the descriptors it passes on: ValueError "bad
    value(s) in fds_to_keep" (seen once on a loaded machine, a traceback then). It ends the
    campaign as any worker death does: WorkerDied, in one line."""
    import multiprocessing.popen_spawn_posix as spawn

    from microdex.campaign.execute import WorkerDied

    def closed_under_it(self: object, process_obj: object) -> None:
        raise ValueError("bad value(s) in fds_to_keep")

    monkeypatch.setattr(spawn.Popen, "_launch", closed_under_it)
    with another_thread(), pytest.raises(WorkerDied) as info:  # a thread: the workers spawn
        run_campaign(paper_220, {**FAST, "trials": 2}, workers=2, plan=nominal_plan,
                     progress=False)
    assert "\n" not in str(info.value) and "fds_to_keep" in str(info.value)
