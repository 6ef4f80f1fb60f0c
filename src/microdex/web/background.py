"""A job of the Station panel that runs in a background thread: its status, message and
result are set once, status last, so that a reader polling from another thread never sees
a finished status without its result."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from microdex.errors import MicrodexError

Outcome = tuple[str, str | None, dict[str, Any] | None]  # status, message, result


@dataclass(kw_only=True)
class BackgroundJob:
    """`start()` runs `_run()`, then `_completed()`, in a daemon thread named
    `microdex-{kind}-{id}`; a `MicrodexError` ends it as "error" with its one line, any other
    exception too, as "unexpected ...": neither is ever raised into the server, and the job
    never stays "running" once its thread has ended."""

    id: str
    status: str = "running"
    message: str | None = None
    result: dict[str, Any] | None = None
    started: float = field(default_factory=time.time)
    thread: threading.Thread | None = None
    trace: Any = None  # the simulated object's run, when there is one

    kind = "job"

    def start(self) -> None:
        self.thread = threading.Thread(target=self._work, daemon=True,
                                       name=f"microdex-{self.kind}-{self.id}")
        self.thread.start()

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def _run(self) -> Outcome:
        raise NotImplementedError

    def _completed(self, result: dict[str, Any] | None) -> dict[str, Any] | None:
        """The result once the run has ended, however it ended (as it is, here)."""
        return result

    def _work(self) -> None:
        status, message, result = "error", None, None
        try:
            status, message, result = self._run()
        except MicrodexError as e:
            message = str(e)
        except Exception as e:  # reported to the page, never raised into the server
            message = _unexpected(e)
        try:
            result = self._completed(result)
        except Exception as e:
            status, message = "error", _unexpected(e)
        finally:
            self.message, self.result, self.status = message, result, status  # status last


def _unexpected(e: Exception) -> str:
    return f"unexpected {type(e).__name__}: {e}"
