"""Running the trials: inline, on a local process pool, or on a Dask distributed cluster.

Trials go out in chunks (runs of consecutive indices) to amortise shipping; the payload (plan
and spec) is shipped once per worker (a file the pool initializer reads, Dask scatter).
Results do not depend on the executor, the number of workers or the chunk size (see
`design.py`).
Local workers are forked from a parent without threads (after the nominal run, so that they
inherit its compiled kernels), else spawned (`can_fork`).
Ctrl-C (KeyboardInterrupt, also raised by a progress callback) stops cleanly: pending
chunks are cancelled, running ones are given `GRACE_S` to finish, the workers still busy are
killed, and every finished trial is kept. `on_rows` receives the rows of each finished chunk
as it arrives (before the progress callback), e.g. to write them to disk.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import pickle
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import Any

from microdex.campaign.progress import ProgressCallback, Reporter
from microdex.campaign.signals import can_fork, held, spawning
from microdex.campaign.worker import (
    Payload,
    Row,
    init_pool_worker,
    nominal_outcome,
    run_pool_chunk,
    run_pool_nominal,
    run_trial,
)
from microdex.errors import InputError, MicrodexError

__all__ = ["GRACE_S", "Execution", "LocalPool", "RowSink", "WorkerDied", "chunk_ranges",
           "default_chunk_size", "execute", "local_pool"]

RowSink = Callable[[list[Row]], None]  # receives the rows of finished trials as they arrive

GRACE_S = 10.0  # s: after Ctrl-C, how long running chunks may take to finish
POLL_S = 0.25  # s: how often the parent wakes up while waiting (keeps Ctrl-C responsive)


class WorkerDied(MicrodexError):
    """A pool worker ended abruptly (killed, out of memory): the campaign cannot go on."""


@dataclass(frozen=True)
class Execution:
    """Rows of the finished trials (any order), whether it was interrupted, and how; the
    nominal outcome when asked for (None if the run stopped before it was known)."""

    rows: list[Row]
    interrupted: bool
    elapsed_s: float
    executor: str
    workers: int
    chunk_size: int  # trials in the largest chunk (the default chunks shrink towards the end)
    nominal: dict[str, Any] | None = None


def default_chunk_size(total: int, workers: int) -> int:
    """About 8 chunks per worker, 1 to 64 trials each (a trial takes 10-50 ms: fewer, larger
    chunks cost the parent fewer parts to write and fewer results to collect)."""
    return max(1, min(64, math.ceil(total / (8 * max(1, workers)))))


TAIL_CHUNK = 4  # trials: the smallest chunk of a shrinking (guided) split


def chunk_ranges(indices: Sequence[int], size: int, workers: int = 0) -> list[list[int]]:
    """The trial indices in chunks of `size` (in order); with `workers`, the chunks shrink
    towards the end (each at most the rest over 2 `workers`, at least `TAIL_CHUNK`), so
    that the workers finish together instead of one waiting for another's last chunk."""
    ks = list(indices)
    out: list[list[int]] = []
    a = 0
    while a < len(ks):
        n = size
        if workers:
            n = max(min(TAIL_CHUNK, size), min(size, math.ceil((len(ks) - a) / (2 * workers))))
        out.append(ks[a:a + n])
        a += n
    return out


@dataclass(frozen=True)
class LocalPool:
    """Local worker processes holding one payload, kept across several `execute` calls
    (robust planning's rungs): the workers start and receive the payload once."""

    payload: Payload
    workers: int
    executor: ProcessPoolExecutor


MAX_LOCAL_WORKERS = 4 * (os.cpu_count() or 1)
"""Most local worker processes, 4 a core (`--workers 99999` forked worker after worker
until the kernel killed the campaign)."""


def check_local_workers(workers: int | None) -> None:
    """Refuse a number of local workers below 1 or above MAX_LOCAL_WORKERS (None: all
    cores)."""
    if workers is not None and workers < 1:
        raise InputError("--workers", workers, "must be >= 1")
    if workers is not None and workers > MAX_LOCAL_WORKERS:
        raise InputError("--workers", workers, f"must be at most {MAX_LOCAL_WORKERS} (4 a core)")


@contextmanager
def local_pool(payload: Payload, workers: int | None = None) -> Iterator[LocalPool | None]:
    """A `LocalPool` of `workers` processes (default: all cores) for `execute(pool=)`; None
    for one worker (the trials run inline). Shut down at the end of the block."""
    check_local_workers(workers)
    n = workers or os.cpu_count() or 1
    if n == 1:
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="microdex-pool-") as folder, _quiet_race():
        pool = LocalPool(payload, n, _started(payload, n, folder))  # before any thread
        stopped = True
        try:
            yield pool
            stopped = False
        finally:
            with held():
                _shut_down(pool.executor, stopped)


@contextmanager
def _quiet_race() -> Iterator[None]:
    """While a pool runs, a RuntimeError 'dictionary changed size during iteration' of a
    pool's manager thread is not printed: CPython 3.11's concurrent.futures iterates the
    workers as it shuts a broken pool down while a `submit` may be spawning one more (a
    worker that dies as it starts). The pool is broken then, which `_run_pool` reports
    in one line (WorkerDied); any other exception of any thread is printed as before."""
    previous = threading.excepthook

    def hook(args: threading.ExceptHookArgs) -> None:
        if not (args.exc_type is RuntimeError and args.thread is not None
                and type(args.thread).__name__ == "_ExecutorManagerThread"
                and "changed size during iteration" in str(args.exc_value)):
            previous(args)

    threading.excepthook = hook
    try:
        yield
    finally:
        threading.excepthook = previous


def execute(
    payload: Payload, *, workers: int | None = None, scheduler: str | None = None,
    chunk_size: int | None = None, progress: bool = True,
    on_progress: ProgressCallback | None = None, indices: Sequence[int] | None = None,
    on_rows: RowSink | None = None, pool: LocalPool | None = None, nominal: bool = False,
) -> Execution:
    """Run the trials `indices` (default: all) of `payload.spec`: on the Dask cluster at
    `scheduler` when given, else on `pool` (a `local_pool` of this payload, left running
    unless the run stops or fails) or on `workers` new local processes (default: all
    cores; 1 runs inline). `nominal`: also simulate the plan unperturbed,
    `Execution.nominal`: here when the trials run inline or on workers forked from here
    (they inherit its compiled kernels), else in a worker (a spawned worker loads them
    anyway, and the parent need not)."""
    if pool is not None and pool.payload is not payload:
        raise ValueError("execute: the pool holds another payload")
    todo = list(range(payload.spec.total_trials)) if indices is None else list(indices)
    total = len(todo)
    if workers is not None and workers < 1:
        raise InputError("--workers", workers, "must be >= 1")
    if chunk_size is not None and chunk_size < 1:
        raise InputError("chunk_size", chunk_size, "must be >= 1")
    start = time.perf_counter()
    nom: dict[str, Any] | None = None
    if scheduler:
        with _dask_client(scheduler) as client:
            n = max(1, sum(w.get("nthreads", 1) for w in
                           client.scheduler_info()["workers"].values()))
            size = chunk_size or default_chunk_size(total, n)
            ranges = chunk_ranges(todo, size, 0 if chunk_size else n)
            with Reporter(total, f"campaign on {scheduler}", progress, on_progress) as rep:
                rows, stopped, nom = _run_dask(client, payload, ranges,
                                               _Collector(rep, on_rows), nominal)
        return Execution(rows, stopped, time.perf_counter() - start, "dask", n, size, nom)
    n = pool.workers if pool is not None else workers or os.cpu_count() or 1
    size = chunk_size or default_chunk_size(total, n)
    label = f"campaign, {n} worker{'s' if n > 1 else ''}"
    if nominal and (n == 1 or (pool is None and can_fork())):
        nom = nominal_outcome(payload)  # here: forked workers inherit its compiled kernels
        nominal = False
    with ExitStack() as stack:  # the pool this run makes, if any: before any thread
        executor = pool.executor if pool is not None else None
        if executor is None and n > 1:
            own = stack.enter_context(local_pool(payload, n))
            assert own is not None  # (more than one worker)
            executor = own.executor
        with Reporter(total, label, progress, on_progress) as rep:
            out = _Collector(rep, on_rows)
            if executor is None:
                rows, stopped = _run_inline(payload, todo, out)
            else:
                ranges = chunk_ranges(todo, size, 0 if chunk_size else n)
                rows, stopped, got = _run_pool(ranges, out, executor, nominal)
                nom = got if got is not None else nom
    return Execution(rows, stopped, time.perf_counter() - start,
                     "inline" if n == 1 else "processes", n, 1 if n == 1 else size, nom)


class _Collector:
    """Gathers finished rows: keeps each batch first (an interruption after that cannot lose
    it from the result), then hands it to the sink and counts it."""

    def __init__(self, rep: Reporter, sink: RowSink | None) -> None:
        self.rows: list[Row] = []
        self._rep, self._sink = rep, sink

    def add(self, rows: list[Row], count: bool = True) -> None:
        """Keep `rows` (and pass them on); `count`: advance the progress (may raise
        KeyboardInterrupt from the callback)."""
        if not rows:
            return
        self.rows.extend(rows)
        if self._sink is not None:
            self._sink(rows)
        if count:
            self._rep.advance(len(rows))


def _run_inline(payload: Payload, todo: list[int], out: _Collector) -> tuple[list[Row], bool]:
    try:
        for k in todo:
            out.add([run_trial(payload, k)])
    except KeyboardInterrupt:
        return out.rows, True
    return out.rows, False


SPAWN_RACE = (OSError, ValueError)
"""What `submit` raises when a worker it spawns meets the pool's queues closed by the pool's
manager thread, which saw another worker die: an OSError, or, from the spawn's own check of
the descriptors it passes on, ValueError "bad value(s) in fds_to_keep" (CPython 3.11)."""


def _new_pool(payload: Payload, n: int, folder: str) -> ProcessPoolExecutor:
    """`n` worker processes that read `payload` once, as they start, from a file written in
    `folder` (which must outlive the pool). Not through the spawn pipe: the parent keeps the
    pipe's read end open while it writes, so a child that dies or hangs before reading a
    payload larger than the pipe's buffer (a plan is about 240 kB) blocks the parent for
    ever, signals held."""
    path = os.path.join(folder, "payload.pickle")
    with open(path, "wb") as f:
        pickle.dump(payload, f, protocol=pickle.HIGHEST_PROTOCOL)
    ctx = mp.get_context("fork" if can_fork() else "spawn")
    return ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=init_pool_worker,
                               initargs=(path, os.getpid()))


def _ready() -> None:
    """A task that does nothing: its submission starts a pool's workers."""


def _started(payload: Payload, n: int, folder: str) -> ProcessPoolExecutor:
    """`_new_pool` with its workers started (all of them when forked)."""
    pool = _new_pool(payload, n, folder)
    with spawning():  # a Ctrl-C waits until they are up
        try:
            pool.submit(_ready)
        except SPAWN_RACE as e:  # a worker died as it started (see `_run_pool`)
            with held():
                _shut_down(pool, True)
            raise WorkerDied(f"campaign: a worker process ended abruptly ({e})") from None
    return pool


def _run_pool(ranges: list[list[int]], out: _Collector, pool: ProcessPoolExecutor,
              nominal: bool) -> tuple[list[Row], bool, dict[str, Any] | None]:
    """The chunks (and with `nominal` the nominal outcome, first) on `pool`, shut down (its
    busy workers killed) if the run does not finish."""
    pending: set[Future[Any]] = set()
    nom: Future[dict[str, Any]] | None = None
    stopped = False
    finished = False  # every chunk collected; any other end kills the busy workers
    try:
        with spawning():  # submit starts the workers: a Ctrl-C waits until they are up
            try:
                nom = pool.submit(run_pool_nominal) if nominal else None
                pending = {pool.submit(run_pool_chunk, ks) for ks in ranges}
            except SPAWN_RACE as e:  # a worker died as the next started: the pool's queues
                raise BrokenProcessPool(str(e)) from None  # were closed under submit
        if nom is not None:
            pending.add(nom)
        while pending:  # `pending`: the futures not collected yet
            done, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for f in done:
                pending.discard(f)
                if f is nom:
                    f.result()  # a nominal run that fails stops the campaign
                else:
                    out.add(f.result())
        finished = True
    except KeyboardInterrupt:
        stopped = True
        for f in pending:
            f.cancel()
        try:
            done, _ = wait(pending, timeout=GRACE_S)
        except KeyboardInterrupt:  # a second Ctrl-C: do not wait for running chunks
            done = set()
        for f in done:
            if f is not nom and not f.cancelled() and f.exception() is None:
                out.add(f.result(), count=False)
    except BrokenProcessPool as e:
        stopped = True
        raise WorkerDied(f"campaign: a worker process ended abruptly ({e}); the finished "
                         "trials are kept") from None
    finally:
        if not finished:
            with held():  # the shutdown is not cut short by another signal
                _shut_down(pool, True)
    return out.rows, stopped, _result(nom)


def _result(f: Any) -> Any:
    """The result of a finished future that did not fail, else None."""
    if f is None or not f.done() or f.cancelled() or f.exception() is not None:
        return None
    return f.result()


def _shut_down(pool: ProcessPoolExecutor, stopped: bool) -> None:
    """Shut the pool down; after a stop or a failure (a sink's disk full, a chunk's error),
    kill the workers still busy and reap them first, then cancel what is pending: nothing
    waits for chunks whose rows would be dropped. Killing first lets the pool's manager
    thread see a broken pool and end; shutting down with live workers that are then killed
    can leave it waiting for ever, and the interpreter's exit joins it (CPython issue
    94440), which hung a stopped campaign past 240 s."""
    procs = list((getattr(pool, "_processes", None) or {}).values()) if stopped else []
    for p in procs:
        p.kill()
    for p in procs:
        p.join(timeout=GRACE_S)
    pool.shutdown(wait=not stopped, cancel_futures=True)
    manager = getattr(pool, "_executor_manager_thread", None)
    if stopped and manager is not None:
        manager.join(timeout=GRACE_S)


@contextmanager
def _dask_client(address: str) -> Iterator[Any]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a dependency
        raise InputError("--scheduler", address, "needs dask[distributed] installed") from None
    try:
        client = Client(address, timeout=10, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError("--scheduler", address, f"cannot be reached ({e})") from None
    try:
        yield client
    finally:
        client.close()


def _run_dask(client: Any, payload: Payload, ranges: list[list[int]], out: _Collector,
              nominal: bool = False) -> tuple[list[Row], bool, dict[str, Any] | None]:
    from distributed import as_completed

    from microdex.campaign.worker import run_chunk

    shared = client.scatter(payload, broadcast=True, hash=False)
    nom = client.submit(nominal_outcome, shared, pure=False) if nominal else None
    futures = [client.submit(run_chunk, shared, ks, pure=False) for ks in ranges]
    collected: set[str] = set()
    try:
        for f in as_completed(futures, loop=client.loop):
            got = f.result()
            collected.add(f.key)
            out.add(got)
    except KeyboardInterrupt:
        left = [f for f in futures if f.key not in collected]
        client.cancel([f for f in left if f.status == "pending"]
                      + ([nom] if nom is not None and nom.status == "pending" else []))
        for f in left:
            if f.status == "finished":
                out.add(f.result(), count=False)
        return out.rows, True, None
    return out.rows, False, None if nom is None else nom.result()
