"""The campaign report drawn by a process of its own, started before the trials.

The report's libraries (matplotlib: about 0.5 s to import, 1 CPU-s beside busy workers) load
in that process at once, on the core the campaign leaves idle while it plans and loads the
simulator's kernels, instead of in the campaign's process while its workers need both
cores. At the end, `send` hands it the result and the folder; it draws the figures and
`campaign.html` while the campaign writes its tables; `wait` returns once they are written.
Whatever goes wrong in that process (it died, it failed), `wait` writes the report in the
calling process instead, which raises the error as `write_report` always did.
The process ignores the stop signals (the campaign decides: a stopped campaign still writes
its report) and dies with the campaign (`signals.become_worker`).
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import sys
from contextlib import suppress
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from microdex.campaign.signals import become_worker, can_fork, spawning

if TYPE_CHECKING:
    from microdex.campaign.results import CampaignResult

__all__ = ["NAME", "ReportProcess"]

NAME = b"microdex-report"  # the process's name in ps and top (Linux)
JOIN_S = 5.0  # s: how long `close` waits for the process to end before it kills it
ANSWER_S = 120.0  # s: how long `wait` waits for the report (it takes about a second)
_PR_SET_NAME = 15  # <linux/prctl.h>


class ReportProcess:
    """A process that loads the report's libraries now and writes one report later (a
    context manager: `close` ends it)."""

    def __init__(self) -> None:
        """Start it: forked from this process when no other thread runs here, else
        spawned."""
        ctx = mp.get_context("fork") if can_fork() else mp.get_context("spawn")
        self._conn, theirs = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(theirs, os.getpid()),
                                    name="microdex-report", daemon=True)
        self._sent: tuple[CampaignResult, Path] | None = None
        try:
            with spawning():  # a stop signal waits until it is up (it then ignores them),
                self._process.start()
        except BaseException:  # then acts here: the process is not left behind
            self._end(0.0)
            raise
        finally:
            theirs.close()

    def send(self, result: CampaignResult, directory: Path) -> None:
        """Ask for the report of `result` in `directory`, drawn while the caller goes on."""
        self._sent = (result, directory)
        with suppress(OSError):  # it died: `wait` writes the report here
            self._conn.send(self._sent)

    def wait(self) -> None:
        """Return once the report asked for is written: by the process, else (it died, failed
        or took more than `ANSWER_S`: it is killed first) here."""
        if self._sent is None:
            raise RuntimeError("ReportProcess.wait: no report was sent")
        try:
            done = self._conn.poll(ANSWER_S) and self._conn.recv() is True
        except (EOFError, OSError):  # it died
            done = False
        if not done:
            from microdex.campaign.report import write_report

            self._end(0.0)
            write_report(*self._sent)

    def close(self) -> None:
        """End the process: told to when it has no report to write, else once written."""
        if self._sent is None:
            with suppress(OSError):
                self._conn.send(None)
        self._end(JOIN_S)

    def _end(self, wait_s: float) -> None:
        """Close the pipe; kill the process if it has not ended within `wait_s`."""
        self._conn.close()
        if self._process.pid is None:  # never started
            return
        self._process.join(wait_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()

    def __enter__(self) -> ReportProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _serve(conn: Connection, parent: int) -> None:
    """The process: load the report's libraries, then write the one report asked for and
    answer True, or the error's text when it fails (the campaign then writes it)."""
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
