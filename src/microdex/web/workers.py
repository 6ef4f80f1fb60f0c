"""Heavy work of the server in worker processes, each call within a time budget.

Parsing a scene, designing, planning and simulating run in a small pool of processes
started from a fork server (never forked from the threaded server), at a lower CPU
priority, so that nothing a request asks for can hold the interpreter lock of the process
that runs the station's control loop and answers the emergency stop. A call that exceeds
its budget has its worker killed (and replaced) and is answered with a one-line 503.

A job is a module-level function; what it raises comes back as the same HTTP answer the
server would have given in-process (InputError / PlanningError 422, other MicrodexError
400, HTTPException its own status).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import threading
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from fastapi import HTTPException

from microdex.errors import MicrodexError

NICE = 10
PRELOAD = ["__main__", "microdex.web.preload"]
"""imported once by the fork server (the main module too: its workers need not import it)"""
Outcome = tuple[str, Any]


def context() -> Any:
    """The fork-server context, its server preloading the web jobs (numpy, pint, ...)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def lower_priority() -> None:
    """Yield the CPU to the server's own process (the station's control loop)."""
    with contextlib.suppress(OSError):  # not allowed here: run at the same priority
        os.nice(NICE)


def outcome(fn: Callable[..., Any], args: tuple[Any, ...]) -> Outcome:
    """Run `fn(*args)`; its value or its error as something that pickles."""
    from microdex.web.handlers import one_line, status_of

    try:
        return "ok", fn(*args)
    except HTTPException as e:
        return "http", (e.status_code, one_line(e.detail))
    except MicrodexError as e:
        return "http", (status_of(e), one_line(e))
    except RecursionError:
        return "http", (422, "the input is nested too deeply")
    except ArithmeticError as e:  # overflow, division by zero: from the input's numbers
        return "http", (422, one_line(f"a number of the input is out of range "
                                      f"({type(e).__name__}: {e})"))
    except MemoryError:
        return "http", (422, "the input asks for more memory than this server has")
    except Exception as e:  # a bug: answered as a 500 with its line, logged by the worker
        traceback.print_exc()
        return "bug", one_line(f"unexpected {type(e).__name__}: {e}")


def _serve(conn: Connection) -> None:
    """A worker's loop: receive (fn, args), send back its outcome, until the pipe closes."""
    lower_priority()
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(outcome(fn, args))


def answer(result: Outcome) -> Any:
    """The value of an outcome, or its error raised as the HTTP answer."""
    kind, value = result
    if kind == "ok":
        return value
    if kind == "http":
        raise HTTPException(value[0], value[1])
    raise HTTPException(500, value)


class Worker:
    """One worker process and the pipe to it."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        try:
            self.process = ctx.Process(target=_serve, args=(child,), daemon=True,
                                       name="microdex-web-worker")
            self.process.start()
        except BaseException:
            self.conn.close()
            raise
        finally:
            child.close()

    def kill(self) -> None:
        self.process.kill()
        self.process.join(timeout=5.0)
        self.conn.close()


class WorkerPool:
    """`size` worker processes, started when first needed; `call` runs a job in one."""

    _shared: WorkerPool | None = None

    @classmethod
    def shared(cls) -> WorkerPool:
        """The process's own pool of two workers, for every app that is given none."""
        if cls._shared is None:
            cls._shared = cls(2)
        return cls._shared

    def __init__(self, size: int = 2) -> None:
        self.size = size
        self._idle: queue.Queue[Worker] = queue.Queue()
        self._started = 0
        self._lock = threading.Lock()
        self._closed = False
        self.running = 0
        """jobs sent to a worker and not yet answered"""

    def _spawn(self, what: str) -> Worker:
        """A new worker in a slot already counted in `_started`; the slot is given back
        when the process cannot start (503)."""
        try:
            return Worker(context())
        except Exception as e:
            with self._lock:
                self._started -= 1
            raise HTTPException(503, f"{what}: a worker process could not start "
                                f"({type(e).__name__}: {e}); try again") from None

    def _take(self, wait: float, what: str) -> tuple[Worker, bool]:
        """An idle worker (waiting at most `wait` s), or a new one; whether it is new."""
        with self._lock:
            if self._closed:
                raise HTTPException(503, "the server is shutting down")
            spawn = self._idle.empty() and self._started < self.size
            if spawn:
                self._started += 1
        if spawn:
            return self._spawn(what), True
        try:
            return self._idle.get(timeout=wait), False
        except queue.Empty:
            raise HTTPException(503, f"{what}: the server is busy ({self.size} jobs running); "
                                "try again") from None

    def start(self) -> None:
        """Start every worker now (the first requests need not wait for them)."""
        while True:
            with self._lock:
                if self._closed or self._started >= self.size:
                    return
                self._started += 1
            try:
                self._idle.put(self._spawn("start"))
            except HTTPException:  # the slot is free again: the first request retries
                return

    def _give_back(self, worker: Worker) -> None:
        with self._lock:
            if self._closed:
                worker.kill()
                return
        self._idle.put(worker)

    def _replace(self, worker: Worker) -> None:
        """Kill a worker and put a fresh one in its place (a job waiting gets it)."""
        worker.kill()
        with self._lock:
            if self._closed:
                self._started -= 1
                return
        with contextlib.suppress(HTTPException):  # else its slot is free for a retry
            self._idle.put(self._spawn("replace"))

    def call(self, what: str, budget: float, fn: Callable[..., Any], *args: Any) -> Any:
        """`fn(*args)` in a worker within `budget` s (waiting for a free one counts too;
        starting one, the fork server's imports the first time, does not: that is the
        server's cost, tens of seconds on a busy machine)."""
        t0 = time.monotonic()
        worker, new = self._take(budget, what)
        t0 = time.monotonic() if new else t0
        try:
            worker.conn.send((fn, args))
            self._count(1)
            try:
                done = worker.conn.poll(max(0.0, budget - (time.monotonic() - t0)))
                result: Outcome | None = worker.conn.recv() if done else None
            finally:
                self._count(-1)
        except (EOFError, OSError):
            result = ("http", (503, f"{what}: the worker process ended unexpectedly "
                               "(out of memory?)"))
            done = False
        except BaseException:
            self._replace(worker)
            raise
        if not done:
            self._replace(worker)
            raise HTTPException(*(result[1] if result else (
                503, f"{what}: the work exceeded the server's time budget of {budget:g} s "
                "and was stopped")))
        self._give_back(worker)
        assert result is not None
        return answer(result)

    def _count(self, n: int) -> None:
        with self._lock:
            self.running += n

    def close(self) -> None:
        """Stop every worker (running jobs are killed)."""
        with self._lock:
            self._closed = True
        while True:
            try:
                self._idle.get_nowait().kill()
            except queue.Empty:
                return
