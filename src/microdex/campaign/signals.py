"""Signals of a campaign's processes: the parent stops on Ctrl-C, SIGTERM and SIGHUP and keeps
its finished trials; pool workers ignore those signals and die with their parent.

A worker is spawned with SIGINT, SIGTERM and SIGHUP blocked (`spawning`: the blocked mask is
inherited across fork and exec), so a Ctrl-C of the terminal's process group cannot raise in
it while it starts; its initializer then ignores them (`become_worker`) and asks the kernel
to SIGKILL it when its parent dies (Linux `prctl(PR_SET_PDEATHSIG)`).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["STOP_SIGNALS", "StopSignals", "become_worker", "can_fork", "held", "spawning"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def can_fork() -> bool:
    """Do new processes fork this one? Only on Linux while it runs no other thread (a
    progress bar, Dask, a web server: fork does not survive threads well); they then start
    at once, with its modules (and compiled kernels) loaded. Otherwise they are spawned: a
    fresh interpreter, which loads them again (2-4 CPU-s for a campaign's worker)."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


@contextmanager
def spawning() -> Iterator[None]:
    """Around the start of worker processes: the stop signals are blocked in this thread (the
    workers inherit the mask) and, in the main thread, held until the end of the block, then
    delivered to the handlers that were in place."""
    with held() as got:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    for s in got:
        signal.raise_signal(s)  # the handler restored by `held` acts on it now


@contextmanager
def held() -> Iterator[list[int]]:
    """In the main thread, the stop signals received inside the block are recorded (in the
    yielded list) instead of acting; elsewhere (signal handlers are the main thread's) a
    no-op."""
    got: list[int] = []
    if not _main_thread():
        yield got
        return

    def record(signum: int, frame: FrameType | None) -> None:
        got.append(signum)

    old = {s: signal.signal(s, record) for s in STOP_SIGNALS}
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class StopSignals:
    """While active (a context manager, main thread only), SIGTERM and SIGHUP stop the
    campaign as Ctrl-C does (a KeyboardInterrupt); `signum` is the first stop signal seen."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        if _main_thread():
            self._old = {s: signal.signal(s, self._stop) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)  # type: ignore[arg-type]

    def _stop(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        raise KeyboardInterrupt

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP)."""
        return 128 + (self.signum or signal.SIGINT)


def become_worker(parent: int) -> None:
    """In a pool worker: ignore the stop signals (the parent handles them) and die when
    `parent` does (SIGKILL on Linux; elsewhere the parent stops its workers itself)."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)  # a pending one, blocked since the spawn, is dropped
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent:  # the parent died before the request: nobody will stop us
        os._exit(1)
