"""`microdex campaign` as a lab breaks it: SIGKILL (resumed to the uninterrupted table, no
worker left behind), Ctrl-C of the process group while the workers start or run, SIGTERM,
an unwritable output folder. Every wait is for an event (a part on disk, a worker started),
with generous deadlines: the machine may be busy."""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from microdex.campaign import run_campaign, tables_equal

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads /proc; workers die with their parent on Linux")

CLI = ("import sys, typer\nfrom microdex.cli.campaign import campaign\n"
       "app = typer.Typer(); app.command()(campaign); app(sys.argv[1:])")
SPEC = {"trials": 20, "seed": 5, "vary": {
    "friction": {"dist": "uniform", "low": 0.25, "high": 0.4}, "stage_noise": "0.05 um"}}
OPTIONS = ["--trials", "20", "--seed", "5", "--vary", "friction=uniform:0.25:0.4",
           "--vary", "stage_noise=0.05um"]
KILLED_TRIALS = 1000  # of the tests that stop a campaign: it is still running then
DEADLINE_S = 240.0  # for events on a busy machine; the tests normally take seconds


_STARTED: list[subprocess.Popen[str]] = []


@pytest.fixture(autouse=True)
def _no_campaign_left() -> Iterator[None]:
    """A failed test does not leave its campaign (its own process group) running."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def _start(scene: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, str(scene), *OPTIONS, "-o", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env={**os.environ, "COLUMNS": "120"})
    _STARTED.append(proc)
    return proc


def _app() -> typer.Typer:
    from microdex.cli.campaign import campaign

    app = typer.Typer()
    app.command()(campaign)
    return app


def _wait_for(event: Callable[[], bool], proc: subprocess.Popen[str], what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not event():
        if proc.poll() is not None:
            _, err = proc.communicate()
            pytest.fail(f"the campaign ended (exit {proc.returncode}) before {what}: {err}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no {what} within {DEADLINE_S} s")
        time.sleep(0.02)


def _parts(out: Path) -> list[Path]:
    return list((out / "parts").glob("part-*.parquet"))


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, parent pid, process group) of a process, None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[2])


def _living(pids: list[int]) -> list[int]:
    """Those of `pids` still running (a zombie has ended)."""
    return [p for p in pids if (s := _stat(p)) is not None and s[0] != "Z"]


def _children(pid: int) -> list[int]:
    return [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()
            and (s := _stat(int(p.name))) is not None and s[1] == pid]


def _group(pgid: int) -> list[int]:
    return [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()
            and (s := _stat(int(p.name))) is not None and s[2] == pgid and s[0] != "Z"]


def _none_left(pids: Callable[[], list[int]]) -> list[int]:
    """Wait (up to the deadline) until `pids()` is empty; what is left then."""
    deadline = time.monotonic() + 60.0
    while (left := pids()) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def _is_worker(pid: int) -> bool:
    """A pool worker: spawned (multiprocessing's spawn_main), or forked from the campaign
    (its parent's process name; not the spawned resource tracker). A forked worker's
    command line cannot tell: in some sandboxes it reads empty."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        s = _stat(pid)
        return b"spawn_main" in cmd or (
            s is not None and b"resource_tracker" not in cmd
            and Path(f"/proc/{pid}/comm").read_text() == Path(f"/proc/{s[1]}/comm").read_text())
    except OSError:
        return False


def test_sigkill_loses_only_trials_in_flight_and_resume_gives_the_same_table(
        tmp_path: Path, examples_dir, paper_220, paper_220_plan) -> None:
    scene, out = examples_dir / "paper_220um.toml", tmp_path / "c"
    # enough trials that the pool is still running at the kill: 200 end in about a second
    # on 2 workers, before a loaded parent has written two parts of them
    proc = _start(scene, out, "--workers", "2", "--trials", str(KILLED_TRIALS))
    _wait_for(lambda: len(_parts(out)) >= 2, proc, "two parts on disk")
    descendants = _children(proc.pid)
    assert sum(_is_worker(p) for p in descendants) == 2, descendants
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "results.parquet").exists()  # killed before the end
    kept = {t for p in _parts(out) for t in pq.read_table(p).column("trial").to_pylist()}
    assert len(kept) >= 4  # two parts of two trials each, at least
    assert _none_left(lambda: _living(descendants)) == []  # no orphaned worker

    resumed = subprocess.run([sys.executable, "-c", CLI, str(scene), *OPTIONS, "-o", str(out),
                              "--trials", str(KILLED_TRIALS), "--workers", "2", "--resume"],
                             capture_output=True, text=True, timeout=DEADLINE_S)
    assert resumed.returncode == 0, resumed.stderr
    ref = run_campaign(paper_220, {**SPEC, "trials": KILLED_TRIALS}, workers=2,
                       plan=paper_220_plan, progress=False)
    assert tables_equal(pq.read_table(out / "results.parquet"), ref.table)
    got = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    want = json.loads(json.dumps(ref.summary()))
    for key in ("spec", "requested", "completed", "interrupted", "successes", "success_rate",
                "interval95", "causes"):
        assert got[key] == want[key], key
    assert got["plan"]["resumed_trials"] == len(kept)
    assert got["ran"] == KILLED_TRIALS - len(kept)
    assert not (out / "parts").exists()


@pytest.mark.parametrize(("to_group", "sig", "code"), [
    (True, signal.SIGINT, 130),    # Ctrl-C in a terminal: the whole process group
    (False, signal.SIGTERM, 143),  # kill PID
])
def test_a_stop_signal_keeps_the_finished_trials(to_group: bool, sig: int, code: int,
                                                 tmp_path: Path, examples_dir) -> None:
    out = tmp_path / "c"
    # KILLED_TRIALS (seconds on 2 workers): the signal, sent once a part is on disk, comes
    # before the last trial however slowly this process is scheduled (20 trials could all
    # finish while it waited for the CPU)
    proc = _start(examples_dir / "paper_220um.toml", out, "--workers", "2",
                  "--trials", str(KILLED_TRIALS))
    _wait_for(lambda: len(_parts(out)) >= 1, proc, "a part on disk")
    if to_group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == code, stderr
    assert "interrupted" in stdout and "Traceback" not in stderr, stderr
    table = pq.read_table(out / "results.parquet")
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["interrupted"] is True and s["completed"] == table.num_rows
    assert 0 < table.num_rows < KILLED_TRIALS
    assert table.column("trial").to_pylist() == sorted(table.column("trial").to_pylist())
    assert "success_vs_friction.png" in (out / "campaign.html").read_text(encoding="utf-8")
    assert _none_left(lambda: _group(proc.pid)) == []


def test_workers_ignore_ctrl_c_from_their_start(tmp_path: Path, examples_dir) -> None:
    """SIGINT to the workers, again and again from their spawn until they run trials: they
    neither die nor print a traceback; the parent alone decides (here: to go on). Meanwhile
    a second campaign on the folder (this process) is refused: the folder is locked."""
    out = tmp_path / "c"  # 200 trials: the workers are still running once both are hit
    proc = _start(examples_dir / "paper_220um.toml", out, "--workers", "2", "--trials", "200")
    _wait_for(lambda: any(_is_worker(p) for p in _children(proc.pid)), proc,
              "a worker process")
    hit: set[int] = set()

    def signal_workers() -> bool:
        for w in filter(_is_worker, _children(proc.pid)):
            os.kill(w, signal.SIGINT)
            hit.add(w)
        return len(_parts(out)) >= 1 and len(hit) == 2

    _wait_for(signal_workers, proc, "a part on disk while signalling the workers")
    # paused (SIGSTOP) until the second campaign on its folder is refused: on a loaded host
    # all 200 trials once ended before that one came to the lock
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        second = CliRunner().invoke(_app(), [str(examples_dir / "paper_220um.toml"), *OPTIONS,
                                             "--trials", "200", "-o", str(out), "--resume"])
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    assert second.exit_code == 2 and second.output.strip().splitlines()[-1] == (
        f"error: -o: {str(out)!r} is in use by another campaign (pid {proc.pid})")
    stdout, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert pq.read_table(out / "results.parquet").num_rows == 200
    assert "200/200" in stdout or "/200 trials succeeded" in stdout


def test_a_killed_worker_ends_the_campaign_with_one_line_and_keeps_the_parts(
        tmp_path: Path, examples_dir) -> None:
    out = tmp_path / "c"  # enough trials that the pool is still running at the kill
    proc = _start(examples_dir / "paper_220um.toml", out, "--workers", "2",
                  "--trials", str(KILLED_TRIALS))
    _wait_for(lambda: len(_parts(out)) >= 1, proc, "a part on disk")
    os.kill(next(filter(_is_worker, _children(proc.pid))), signal.SIGKILL)
    _, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 2, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith(
        "error: campaign: a worker process ended abruptly")
    assert _parts(out) and not (out / "results.parquet").exists()  # kept for --resume


DYING_CLI = ("import sys, threading\nfrom multiprocessing import get_context, resource_tracker\n"
             "resource_tracker.ensure_running()\n"  # the tracker is a real interpreter
             # a thread: the workers are spawned (from a process without, they are forked)
             "threading.Thread(target=threading.Event().wait, daemon=True).start()\n"
             "get_context('spawn').set_executable(sys.argv.pop(1))\n" + CLI)


def test_workers_that_die_as_they_start_end_the_campaign_with_one_line(
        tmp_path: Path, examples_dir) -> None:
    """Each worker's interpreter exits before it reads anything: the parent must not block
    writing the payload to the spawn pipe (larger than the pipe's buffer), nor leave the
    payload's file behind."""
    dies = tmp_path / "dies.sh"
    dies.write_text("#!/bin/sh\nexit 3\n")
    dies.chmod(0o755)
    temp = tmp_path / "tmp"
    temp.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-c", DYING_CLI, str(dies), str(examples_dir / "paper_220um.toml"),
         *OPTIONS, "-o", str(tmp_path / "c"), "--workers", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env={**os.environ, "COLUMNS": "120", "TMPDIR": str(temp)})
    _STARTED.append(proc)
    _, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 2, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith(
        "error: campaign: a worker process ended abruptly"), stderr
    assert not [p for p in temp.iterdir() if p.name.startswith("microdex-pool-")]


def _without_dac_override() -> None:
    """In the child, before exec: as root, give up the capabilities that bypass file
    permissions (from the bounding set, so that exec does not restore them)."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (_CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH):
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


_PR_CAPBSET_DROP, _CAP_DAC_OVERRIDE, _CAP_DAC_READ_SEARCH = 24, 1, 2  # <linux/prctl.h>


@pytest.mark.parametrize("inside", [False, True])
def test_an_unwritable_output_folder_is_one_line_and_exit_2(inside: bool,
                                                           examples_dir) -> None:
    root = Path(tempfile.mkdtemp(prefix="microdex-ro-"))  # reachable by an unprivileged user
    try:
        root.chmod(0o755)
        ro = root / "ro"
        ro.mkdir(mode=0o555)
        ro.chmod(0o555)
        out = ro / "c" if inside else ro
        res = subprocess.run([sys.executable, "-c", CLI, str(examples_dir / "paper_220um.toml"),
                              "--trials", "2", "-o", str(out)], capture_output=True,
                             text=True, timeout=DEADLINE_S, preexec_fn=_without_dac_override)
        assert res.returncode == 2, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 2 and lines[0].startswith("campaign: "), lines
        assert lines[1] == (f"error: -o: {str(out)!r} is not a writable folder "
                            "(Permission denied)")
        assert not any(ro.iterdir())
    finally:
        ro.chmod(0o755)
        for p in sorted(root.rglob("*"), reverse=True):
            p.rmdir() if p.is_dir() else p.unlink()
        root.rmdir()


def test_the_pool_shutdown_race_of_cpython_is_not_printed() -> None:
    """CPython 3.11's pool manager thread can fail with 'dictionary changed size during
    iteration' while a broken pool shuts down and a submit spawns one more worker (seen once
    in CI: a traceback beside the campaign's one-line error); that one failure of that thread
    is not printed while a pool runs, any other still is."""
    from microdex.campaign.execute import _quiet_race

    class _ExecutorManagerThread(threading.Thread):  # the name of concurrent.futures' class
        def __init__(self, message: str) -> None:
            super().__init__()
            self.message = message

        def run(self) -> None:
            raise RuntimeError(self.message)

    seen: list[str] = []
    saved = threading.excepthook  # what would print them (pytest's own hook here)
    threading.excepthook = lambda args: seen.append(str(args.exc_value))
    try:
        with _quiet_race():
            for message in ("dictionary changed size during iteration", "another failure"):
                t = _ExecutorManagerThread(message)
                t.start()
                t.join()
    finally:
        threading.excepthook = saved
    assert seen == ["another failure"]
