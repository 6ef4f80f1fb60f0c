"""The emergency stop's own thread, started before any request needs it.

A stop on a stuck link takes up to seconds (an urgent write, a second connection), so it
must hold neither the event loop nor the request threads; and a stop under load must not
wait for a thread to be created or a pool to have a free one. The request is answered as
soon as every axis was told to stop; the run log's record follows on this thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import queue
import threading
from collections.abc import Callable
from typing import Any

Answer = Callable[[dict[str, Any]], None]
Job = tuple[Callable[[Answer], Any], Answer]


class StopThread:
    """One daemon thread that runs stop jobs in order: `await stop(fn)` runs `fn(answer)`
    there and returns what `fn` passes to `answer` (or raises what `fn` raised)."""

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue[Job] = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._serve, daemon=True,
                                       name="microdex-estop")
        self.thread.start()

    async def stop(self, fn: Callable[[Answer], Any]) -> dict[str, Any]:
        """Run `fn(answer)` on the stop thread; the first value given to `answer`."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future[dict[str, Any]] = loop.create_future()

        def settle(value: dict[str, Any] | BaseException) -> None:
            if done.done():
                return
            if isinstance(value, BaseException):
                done.set_exception(value)
            else:
                done.set_result(value)

        def answer(value: dict[str, Any] | BaseException) -> None:
            with contextlib.suppress(RuntimeError):  # the server's loop has closed
                loop.call_soon_threadsafe(settle, value)

        self._jobs.put((fn, answer))
        return await done

    def _serve(self) -> None:
        while True:
            fn, answer = self._jobs.get()
            try:
                fn(answer)
            except Exception as e:  # reported to the request that asked
                answer(e)  # type: ignore[arg-type]
