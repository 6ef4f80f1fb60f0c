"""The worker pool of the web server: budgets kill, errors come back as HTTP answers."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import pytest
from fastapi import HTTPException

from microdex.web.scenes import parse_scene
from microdex.web.workers import WorkerPool


@pytest.fixture
def pool() -> Any:
    p = WorkerPool(1)
    yield p
    p.close()


def test_a_job_runs_in_another_process_at_a_lower_priority(pool: WorkerPool) -> None:
    assert pool.call("pid", 30, os.getpid) != os.getpid()
    assert pool.call("nice", 30, os.nice, 0) >= os.nice(0) + 10


def test_errors_come_back_as_the_server_s_answers(pool: WorkerPool) -> None:
    with pytest.raises(HTTPException) as bad:
        pool.call("scene", 30, parse_scene, [])
    assert bad.value.status_code == 422 and bad.value.detail.startswith("scene")
    with pytest.raises(HTTPException) as big:
        pool.call("pow", 30, pow, 10.0, 400)  # OverflowError: a number out of range
    assert big.value.status_code == 422 and "out of range" in big.value.detail
    with pytest.raises(HTTPException) as bug:
        pool.call("int", 30, int, "x")  # a bug: a 500 with its line
    assert bug.value.status_code == 500 and "ValueError" in bug.value.detail
    assert pool.call("after", 30, abs, -3) == 3  # the worker survived all three


def test_work_over_budget_is_killed_and_the_waiting_job_gets_a_fresh_worker(
        pool: WorkerPool) -> None:
    first = pool.call("pid", 30, os.getpid)
    seen: dict[str, Any] = {}

    def hog() -> None:
        try:
            pool.call("sleep", 1.0, time.sleep, 60)
        except HTTPException as e:
            seen["hog"] = e

    t = threading.Thread(target=hog)
    t.start()
    while pool.running == 0:  # the only worker is asleep
        time.sleep(0.01)
    t0 = time.monotonic()
    second = pool.call("pid", 30, os.getpid)  # waits: served by the replacement
    t.join()
    assert seen["hog"].status_code == 503 and "time budget of 1 s" in seen["hog"].detail
    assert second != first and time.monotonic() - t0 < 25


def test_a_worker_that_cannot_start_gives_its_slot_back(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """The OS refuses one process start (as under a process limit): that request gets a
    one-line 503, and the pool's only slot serves the next one."""
    import microdex.web.workers as workers

    real = workers.context
    refusals = [OSError(11, "Resource temporarily unavailable")]

    class Refusing:
        def __init__(self) -> None:
            self.ctx = real()

        def Pipe(self) -> Any:
            return self.ctx.Pipe()

        def Process(self, **kw: Any) -> Any:
            if refusals:
                raise refusals.pop()
            return self.ctx.Process(**kw)

    monkeypatch.setattr(workers, "context", Refusing)
    p = WorkerPool(1)
    try:
        with pytest.raises(HTTPException) as info:
            p.call("pid", 5, os.getpid)
        assert info.value.status_code == 503 and "could not start" in info.value.detail
        assert "\n" not in info.value.detail
        assert p.call("pid", 30, os.getpid) != os.getpid()
    finally:
        p.close()
