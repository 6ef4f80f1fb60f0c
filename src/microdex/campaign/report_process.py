"""The campaign report drawn by a process of its own, started before the trials.

The report's libraries (matplotlib: about 0.5 s to import, 1 CPU-s beside busy workers) load
in that process at once, on the core the campaign leaves idle while it plans and loads the
simulator's kernels, instead of in the campaign's process while its workers need both
cores. At the end, `send` hands it the result and the folder (from a thread: a process that
does not read, stopped, cannot block the campaign); it draws the figures and `campaign.html`
(the campaign command sends once its tables are written: no report without them); `wait`
returns once they are written.
Whatever goes wrong in that process (it died, it failed, it is stopped: SIGSTOP, seen in
/proc/PID/stat on Linux), `wait` writes the report in the calling process instead, which
raises the error as `write_report` always did.
The process ignores the stop signals (the campaign decides: a stopped campaign still writes
its report) and dies with the campaign (`signals.become_worker`).
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import sys
import threading
import time
from contextlib import suppress
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from multiprocessing.reduction import ForkingPickler
from multiprocessing.util import Finalize
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from microdex.campaign.signals import become_worker, can_fork, spawning

if TYPE_CHECKING:
    from microdex.campaign.results import CampaignResult

__all__ = ["NAME", "TEMPORARIES", "ReportProcess"]

NAME = b"microdex-report"  # the process's name in ps and top (Linux)
JOIN_S = 5.0  # s: how long `close` waits for the process to end before it kills it
ANSWER_S = 120.0  # s: how long `wait` waits for the report (it takes about a second)
STOPPED_S = 2.0
"""s: how long `wait` sees the process stopped (SIGSTOP, SIGTSTP) before it draws the report
itself: a Ctrl-Z and `fg` of the process group stop and continue it with the campaign"""
POLL_S = 0.1  # s: how often `wait` looks whether the process is stopped
TEMPORARIES = (".campaign.*.html", ".success_*.png")
"""The report's unfinished files (atomic.py's `.STEM.*SUFFIX` beside `campaign.html` and the
figures): a process killed while it wrote them leaves them"""
_PR_SET_NAME = 15  # <linux/prctl.h>


class ReportProcess:
    """A process that loads the report's libraries now and writes one report later (a
    context manager: `close` ends it; so does this process's exit, or dropping it)."""

    def __init__(self) -> None:
        """Start it: forked from this process when no other thread runs here, else
        spawned."""
        ctx = mp.get_context("fork") if can_fork() else mp.get_context("spawn")
        self._conn, theirs = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(theirs, self._conn, os.getpid()),
                                    name=NAME.decode(), daemon=True)
        self._sent: tuple[CampaignResult, Path] | None = None
        self._senders: list[threading.Thread] = []
        # before multiprocessing's exit handler, which would SIGTERM it (ignored) and wait
        self._close = Finalize(self, _end, args=(self._conn, self._process, self._senders),
                               exitpriority=0)
        try:
            with spawning():  # a stop signal waits until it is up (it then ignores them),
                self._process.start()
        except BaseException:  # then acts here: the process is not left behind
            self._kill()
            raise
        finally:
            theirs.close()

    def send(self, result: CampaignResult, directory: Path) -> None:
        """Ask for the report of `result` in `directory`, drawn while the caller goes on
        (sent by a thread: a process that does not read cannot block the caller)."""
        self._sent = (result, directory)
        data = ForkingPickler.dumps(self._sent)
        sender = threading.Thread(target=_send, args=(self._conn, data), daemon=True,
                                  name="microdex-report-send")
        self._senders.append(sender)
        sender.start()

    def wait(self) -> None:
        """Return once the report asked for is written: by the process, else (it died,
        failed, was seen stopped for `STOPPED_S` or took more than `ANSWER_S`: it is killed
        first) here."""
        if self._sent is None:
            raise RuntimeError("ReportProcess.wait: no report was sent")
        try:
            done = self._answered() and self._conn.recv() is True
        except (EOFError, OSError):  # it died
            done = False
        if not done:
            from microdex.campaign.report import write_report

            self._kill()
            directory = self._sent[1]
            for pattern in TEMPORARIES:
                for unfinished in directory.glob(pattern):
                    unfinished.unlink(missing_ok=True)
            write_report(*self._sent)

    def _answered(self) -> bool:
        """Whether the process answers within `ANSWER_S`, and is not seen stopped for
        `STOPPED_S` meanwhile (it then never answers)."""
        end = time.monotonic() + ANSWER_S
        stopped_at: float | None = None
        while (left := end - time.monotonic()) > 0:
            if self._conn.poll(min(POLL_S, left)):
                return True
            if not _stopped(self._process.pid):
                stopped_at = None
            elif stopped_at is None:
                stopped_at = time.monotonic()
            elif time.monotonic() - stopped_at >= STOPPED_S:
                return False
        return False

    def close(self) -> None:
        """End the process: told to when it has no report to write, else once written."""
        self._close()

    def _kill(self) -> None:
        """Kill the process (if it started), then close."""
        if self._process.pid is not None:
            self._process.kill()
        self._close()

    def __enter__(self) -> ReportProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _stopped(pid: int | None) -> bool:
    """Whether process `pid` is stopped by a signal (state T in /proc/PID/stat, Linux);
    False where that cannot be read. Our unreaped child: its pid is not reused."""
    if pid is None:
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[:1] == ["T"]


def _send(conn: Connection, data: memoryview) -> None:
    with suppress(OSError):  # it died: `wait` writes the report here
        conn.send_bytes(data)


def _end(conn: Connection, process: BaseProcess, senders: list[threading.Thread]) -> None:
    """Tell the process to end unless it has a report to write; kill it if it has not ended
    within `JOIN_S`; then close the pipe (the sender, if any, has ended: nothing reads)."""
    if not senders:
        with suppress(OSError):
            conn.send(None)
    if process.pid is not None:  # started
        process.join(JOIN_S)
        if process.is_alive():
            process.kill()
            process.join()
    for sender in senders:
        sender.join()
    conn.close()


def _serve(conn: Connection, ours: Connection, parent: int) -> None:
    """The process: load the report's libraries, then write the one report asked for and
    answer True, or the error's text when it fails (the campaign then writes it). `ours`,
    the campaign's end of the pipe (inherited by a fork), is closed: the campaign closing
    it ends this process's wait (EOFError)."""
    ours.close()
    become_worker(parent)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_NAME, NAME, 0, 0, 0)
    try:
        from microdex.campaign.report import write_report

        asked = conn.recv()
        if asked is None:  # no report to write
            return
        write_report(*asked)
    except Exception as e:  # (also: the campaign ended first) the campaign writes it instead
        with suppress(OSError):  # (nobody hears the answer)
            conn.send(f"{type(e).__name__}: {e}")
        return
    with suppress(OSError):
        conn.send(True)
