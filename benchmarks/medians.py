"""The benchmarks' shared helpers: the median wall time of repeated calls, and the code
before a change in a temporary worktree."""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of `repeat` calls of `fn` (s)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@contextmanager
def tree_at(root: Path, revision: str) -> Iterator[Path]:
    """A temporary git worktree of the repository at `root`, checked out at `revision`
    (the code a benchmark compares against), removed afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "before"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "-q", str(old),
                        revision], check=True)
        try:
            yield old
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(old)],
                           check=True)
