"""What one app instance keeps in memory: plans by id, background jobs by id."""

from __future__ import annotations

import secrets
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, HTTPException, Request

from microdex.web.workers import WorkerPool

V = TypeVar("V")


def new_id() -> str:
    """A short random id for plans and jobs."""
    return secrets.token_hex(6)


class Store(Generic[V]):
    """A bounded, thread-safe id → value map; the oldest entries go first, except those
    `keep` holds (a running job): the store then grows past its capacity."""

    def __init__(self, kind: str, capacity: int,
                 keep: Callable[[V], bool] | None = None) -> None:
        self.kind = kind
        self.capacity = capacity
        self.keep = keep
        self._items: OrderedDict[str, V] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, value: V) -> str:
        """Store a value under a new id; returns the id."""
        key = new_id()
        with self._lock:
            self._items[key] = value
            excess = len(self._items) - self.capacity
            for old in [k for k, v in self._items.items()
                        if self.keep is None or not self.keep(v)][:max(0, excess)]:
                del self._items[old]
        return key

    def get(self, key: str) -> V:
        """The value of `key`, or a 404 naming the kind."""
        with self._lock:
            if key in self._items:
                return self._items[key]
        raise HTTPException(404, f"{self.kind} {key[:64]!r} is not known to this server")

    def values(self) -> list[V]:
        with self._lock:
            return list(self._items.values())


RUNNING_CAMPAIGNS = 2
"""Campaigns run at once (each a process, for up to the campaign budget); one more is
refused until one ends."""


def _running(job: Any) -> bool:
    return bool(job.status == "running")


@dataclass(frozen=True)
class Budgets:
    """Time budgets (s) of the server's heavy work, each run in a worker process."""

    scene: float = 10.0
    """reading an uploaded or edited scene, the design report"""
    plan: float = 60.0
    simulate: float = 60.0
    campaign: float = 3600.0


@dataclass
class WebState:
    """Per-app state: shipped examples, plans, campaigns, the worker pool and its budgets,
    the station session."""

    examples_dir: Path
    run_dir: Path
    station_factory: Callable[..., Any]  # (url) or (url, clock=...) for simulated time
    plans: Store[Any] = field(default_factory=lambda: Store("plan", 32))
    campaigns: Store[Any] = field(default_factory=lambda: Store("campaign", 16, _running))
    campaign_slots: threading.Semaphore = field(
        default_factory=lambda: threading.BoundedSemaphore(RUNNING_CAMPAIGNS))
    budgets: Budgets = field(default_factory=Budgets)
    work: WorkerPool = field(default_factory=WorkerPool.shared)
    station: Any = None
    lock: threading.Lock = field(default_factory=threading.Lock)


def state_of(request: Request) -> WebState:
    """The WebState of the app serving `request`."""
    st: WebState = request.app.state.web
    return st


StateDep = Annotated[WebState, Depends(state_of)]
"""Route parameter: the app's WebState."""
