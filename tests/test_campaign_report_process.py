"""The campaign report drawn by its own process (campaign/report_process.py): the same files
as `write_report` here; written here instead when that process died, failed or is stopped
(it cannot block the campaign); the stop signals are not its to act on; it ends with its
campaign, closes without a report, and ends when its owner exits without closing it; the
campaign command writes no report beside tables it could not write."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from microdex.campaign import CampaignResult, run_campaign
from microdex.campaign.report import write_report
from microdex.campaign.report_process import NAME, ReportProcess

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

SPEC = {"trials": 6, "seed": 3, "vary": {
    "friction": {"dist": "uniform", "low": 0.25, "high": 0.4},
    "young_modulus": {"dist": "uniform", "low": "200 GPa", "high": "600 GPa"}}}


@pytest.fixture(scope="module")
def result(paper_220, paper_220_plan) -> CampaignResult:
    return run_campaign(paper_220, SPEC, workers=1, plan=paper_220_plan, progress=False)


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def _name(pid: int) -> str:
    return Path(f"/proc/{pid}/comm").read_text().strip()


def _await_name(report: ReportProcess) -> int:
    """The process's pid, once it has named itself (it is then ignoring the stop signals)."""
    pid = report._process.pid
    assert pid is not None
    deadline = time.monotonic() + 120.0
    while _name(pid) != NAME.decode():
        assert time.monotonic() < deadline, "the report process did not start"
        time.sleep(0.01)
    return pid


def _not_here(*args: object) -> None:
    raise AssertionError("the report was written here, not by its process")


def test_it_writes_the_files_write_report_writes(result: CampaignResult, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    write_report(result, here)
    with ReportProcess() as report:
        pid = _await_name(report)
        assert _name(os.getpid()) != NAME.decode()
        monkeypatch.setattr("microdex.campaign.report.write_report", _not_here)  # here only
        report.send(result, there)
        report.wait()
    assert _files(there) == _files(here)
    assert sorted(_files(here)) == ["campaign.html", "success_vs_friction.png",
                                    "success_vs_young_modulus.png"]
    assert not Path(f"/proc/{pid}").exists() or _name(pid) != NAME.decode()


def test_a_dead_process_leaves_the_report_to_this_one(result: CampaignResult,
                                                      tmp_path: Path) -> None:
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    write_report(result, here)
    with ReportProcess() as report:
        os.kill(_await_name(report), signal.SIGKILL)
        report._process.join(60)
        report.send(result, there)
        report.wait()
    assert _files(there) == _files(here)


def test_a_failure_there_is_raised_here_as_write_report_raises_it(
        result: CampaignResult, tmp_path: Path) -> None:
    not_a_folder = tmp_path / "a file"
    not_a_folder.write_text("")
    with pytest.raises(OSError) as direct:
        write_report(result, not_a_folder)
    with ReportProcess() as report:
        report.send(result, not_a_folder)
        with pytest.raises(OSError) as relayed:
            report.wait()
    assert type(relayed.value) is type(direct.value)
    assert str(relayed.value) == str(direct.value)


def test_stop_signals_do_not_stop_it(result: CampaignResult, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C of the terminal reaches the whole process group: the campaign decides, and a
    stopped campaign still has its report drawn there."""
    with ReportProcess() as report:
        pid = _await_name(report)
        monkeypatch.setattr("microdex.campaign.report.write_report", _not_here)
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            os.kill(pid, s)
        report.send(result, tmp_path)
        report.wait()
    assert report._process.exitcode == 0
    assert (tmp_path / "campaign.html").is_file()


def test_closed_without_a_report_it_ends_at_once() -> None:
    report = ReportProcess()
    pid = _await_name(report)
    report.close()
    assert not report._process.is_alive() and report._process.exitcode == 0
    assert not Path(f"/proc/{pid}").exists() or _name(pid) != NAME.decode()


def test_wait_without_send_is_a_programming_error() -> None:
    with ReportProcess() as report, pytest.raises(RuntimeError, match="no report was sent"):
        report.wait()


# The campaign command with SIGTERM sent to itself as the report process starts (held by
# `signals.spawning` until the start is over): it stops at once, and kills that process.
SIGNAL_AT_START = """
import os, signal, sys
from multiprocessing.context import ForkProcess
start = ForkProcess.start
def start_then_sigterm(self):
    start(self)
    print("report process", self.pid, flush=True)
    os.kill(os.getpid(), signal.SIGTERM)
ForkProcess.start = start_then_sigterm
from microdex.cli import main
sys.argv = ["microdex", "campaign", sys.argv[1], "--trials", "2", "-o", sys.argv[2]]
main()
"""


def test_a_stop_signal_as_it_starts_stops_the_campaign_and_kills_it(
        tmp_path: Path, examples_dir: Path) -> None:
    got = subprocess.run([sys.executable, "-c", SIGNAL_AT_START,
                          str(examples_dir / "paper_220um.toml"), str(tmp_path / "c")],
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 143, got.stderr
    lines = got.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("campaign: 2 trials of "), lines
    assert lines[1] == ("interrupted: nothing more written (the finished trials, if any, "
                        "are kept for --resume)")
    pid = int(got.stdout.split()[-1])
    assert not Path(f"/proc/{pid}").exists()
    assert not (tmp_path / "c").exists()  # nothing began


def test_an_interrupted_start_leaves_no_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """A stop signal held over the start acts as it ends (KeyboardInterrupt here): the
    process just started is ended, not left waiting in a caller that goes on. (Forked, or
    spawned when another test left a thread running here.)"""
    from multiprocessing import active_children
    from multiprocessing.process import BaseProcess

    started: list[BaseProcess] = []
    start = BaseProcess.start

    def start_then_interrupt(self: BaseProcess) -> None:
        start(self)
        started.append(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(BaseProcess, "start", start_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        ReportProcess()
    assert len(started) == 1 and started[0].exitcode is not None
    assert started[0] not in active_children()


def test_a_stopped_process_cannot_hold_a_large_report_back(result: CampaignResult,
                                                           tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A result larger than the pipe holds, sent to a process that never reads it (stopped,
    SIGSTOP): `wait` still gives up after `ANSWER_S` and writes the report here (`send` does
    not block). A guard kills the stopped process after 60 s, should `send` block."""
    import threading

    import pyarrow as pa

    from microdex.campaign import report_process

    big = replace(result, table=pa.concat_tables([result.table] * 1000))  # about 3 MB
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    write_report(big, here)
    monkeypatch.setattr(report_process, "ANSWER_S", 0.5)
    with ReportProcess() as report:
        pid = _await_name(report)
        os.kill(pid, signal.SIGSTOP)
        released = threading.Event()
        guard = threading.Timer(60.0, lambda: (released.set(), os.kill(pid, signal.SIGKILL)))
        guard.start()
        try:
            report.send(big, there)
            report.wait()
        finally:
            guard.cancel()
    assert not released.is_set(), "send blocked on the stopped process"
    assert _files(there) == _files(here)


def _wait_within(report: ReportProcess, pid: int, seconds: float) -> bool:
    """Run `report.wait()` in a thread; True if it returned within `seconds` (else the
    process is killed, which ends the wait, and False)."""
    import threading

    waiter = threading.Thread(target=report.wait, daemon=True)
    waiter.start()
    waiter.join(seconds)
    if not waiter.is_alive():
        return True
    os.kill(pid, signal.SIGKILL)
    waiter.join(60)
    return False


def test_a_stopped_process_leaves_the_report_to_this_one_without_waiting_it_out(
        result: CampaignResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A process stopped (SIGSTOP) before it answers: `wait` waited its whole `ANSWER_S`
    (120 s) before drawing the report here. It sees the process stopped (state T) for
    `STOPPED_S` and draws it here then. With `ANSWER_S` an hour, only that can end the wait
    within a minute."""
    from microdex.campaign import report_process

    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    write_report(result, here)
    monkeypatch.setattr(report_process, "ANSWER_S", 3600.0)
    with ReportProcess() as report:
        pid = _await_name(report)
        os.kill(pid, signal.SIGSTOP)  # before `send`: it cannot have answered
        report.send(result, there)
        assert _wait_within(report, pid, 60.0), "wait waited for the stopped process"
    assert not report._process.is_alive()
    assert _files(there) == _files(here)


def test_a_process_killed_while_writing_leaves_no_unfinished_file(
        result: CampaignResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A process stopped while it wrote the report leaves atomic.py's temporary files; once
    `wait` has killed it, no other writer can finish them, so it removes them."""
    from microdex.campaign import report_process

    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    write_report(result, here)
    for unfinished in (".campaign.k3x9q1.html", ".success_vs_mu_fo.p0w2e7.png"):
        (there / unfinished).write_bytes(b"cut short")  # as a killed write leaves them
    monkeypatch.setattr(report_process, "ANSWER_S", 3600.0)
    with ReportProcess() as report:
        pid = _await_name(report)
        os.kill(pid, signal.SIGSTOP)
        report.send(result, there)
        assert _wait_within(report, pid, 60.0), "wait waited for the stopped process"
    assert _files(there) == _files(here)


def test_a_process_stopped_for_a_moment_still_writes_the_report(
        result: CampaignResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-Z and `fg` stop and continue the whole process group: the report process, seen
    stopped for less than `STOPPED_S` (an hour here), is still the one that draws it."""
    import threading

    from microdex.campaign import report_process

    monkeypatch.setattr(report_process, "STOPPED_S", 3600.0)
    with ReportProcess() as report:
        pid = _await_name(report)
        monkeypatch.setattr("microdex.campaign.report.write_report", _not_here)
        os.kill(pid, signal.SIGSTOP)
        report.send(result, tmp_path)
        threading.Timer(0.5, os.kill, (pid, signal.SIGCONT)).start()  # `wait` sees it stopped
        assert _wait_within(report, pid, 300.0)
    assert report._process.exitcode == 0
    assert (tmp_path / "campaign.html").is_file()


# A library user's process that leaves its ReportProcess open (alive, or dropped) still exits:
# multiprocessing's exit handler would end a daemon process with SIGTERM (ignored there),
# then wait for it.
LEFT_OPEN = """
import sys, time
from pathlib import Path
from microdex.campaign.report_process import NAME, ReportProcess
report = ReportProcess()
pid = report._process.pid
while Path(f"/proc/{pid}/comm").read_text().strip() != NAME.decode():
    time.sleep(0.01)
print(pid, flush=True)
if sys.argv[1] == "dropped":
    del report
"""


@pytest.mark.parametrize("how", ["alive", "dropped"])
def test_a_process_that_leaves_it_open_still_exits(how: str) -> None:
    got = subprocess.run([sys.executable, "-c", LEFT_OPEN, how], capture_output=True,
                         text=True, timeout=60)  # killed then: its report process dies too
    assert got.returncode == 0, got.stderr
    pid = int(got.stdout.split()[0])
    assert not Path(f"/proc/{pid}").exists() or _name(pid) != NAME.decode()


# The campaign command with a full disk as its table is written: the report (which tells of
# a finished campaign) is not written beside the missing tables; the parts are kept.
FULL_DISK = """
import errno, os, sys
import microdex.campaign.results as results
def full(path, write):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
results.write_file_atomic = full
from microdex.cli import main
sys.argv = ["microdex", "campaign", sys.argv[1], "--trials", "4", "--vary",
            "friction=uniform:0.25:0.4", "--workers", "1", "-o", sys.argv[2]]
main()
"""


def test_no_report_without_its_tables(tmp_path: Path, examples_dir: Path) -> None:
    got = subprocess.run([sys.executable, "-c", FULL_DISK,
                          str(examples_dir / "paper_220um.toml"), str(tmp_path / "c")],
                         capture_output=True, text=True, timeout=300)
    assert got.stderr.strip().splitlines()[-1] == (
        f"error: {tmp_path / 'c' / 'results.parquet'} cannot be written or read "
        "(No space left on device)"), got.stderr
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        ".campaign.lock", "campaign.json", "parts"]
