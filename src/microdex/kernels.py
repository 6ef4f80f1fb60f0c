"""The planner's compiled kernels (planning/fast_timing.py, mechanics/fast_supports.py,
planning/fast_clearance.py), used where numba is loaded already; numpy, with the same bits,
elsewhere. Numba-free: importing this module loads none of them."""

from __future__ import annotations

import importlib
import sys
from typing import Any

_loaded: dict[tuple[str, str], Any] = {}  # `kernel`'s functions, once imported


def numba_loaded() -> bool:
    """Whether this process has imported numba (a simulation, a campaign's worker, the web
    server): only then are the kernels worth it. Its import (0.4 s of CPU) and their cached
    code (0.2 s) would cost a one-plan process (`microdex plan`) some hundred plans."""
    return "numba" in sys.modules


def kernel(module: str, name: str) -> Any:
    """The compiled function `name` of `module`, imported on the first call only (an
    import statement per call would cost about as much as a small kernel)."""
    got = _loaded.get((module, name))
    if got is None:
        got = _loaded[module, name] = getattr(importlib.import_module(module), name)
    return got
