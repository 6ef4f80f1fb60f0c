"""Work budgets: how much work one input may ask for, checked before the work starts.

Each budget has a name, a default and a reason (docs/limits.md). The budgets in force are
those of the current context: `using(...)` raises some for a block (the CLI's
`--budget NAME=VALUE`); everything else sees the defaults. `PLAUSIBLE` bounds the magnitude
of any quantity read. A leaf module: every layer may use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, fields, replace

from microdex.errors import InputError


@dataclass(frozen=True)
class Budgets:
    """The largest work one scene, task or plan may ask for."""

    samples: int = 200_000
    """Samples of one plan (each a time, three bases, a pose, contacts and forces)."""
    regrasps: int = 16
    """Finger changes of one rotation (at least rotation / max_rotation_step - 1)."""
    vertices: int = 256
    """Vertices of a polygonal object."""
    duration: float = 3600.0
    """Duration of one plan (s)."""
    depth: int = 32
    """Nesting of brackets and tables in a scene or plan file."""
    trials: int = 100_000
    """Trials of one campaign (sweep cells x trials per cell)."""

    def refuse(self, name: str, needed: float, what: str) -> InputError:
        """The one-line error of an input that needs `needed` of budget `name`."""
        limit = getattr(self, name)
        return InputError(f"budget {name}", None,
                          f"exceeded: {what} needs {needed:.6g}, the budget is {limit:g} "
                          f"(raise it with --budget {name}=N; see docs/limits.md)")


# dimension -> (least, greatest) magnitude in SI of a non-zero value: beyond these a value is
# a typo or an attack, and the arithmetic downstream would under- or overflow
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "length": (1e-12, 10.0),
    "force": (1e-15, 1e6),
    "pressure": (1e-6, 1e15),
    "angle": (1e-12, 1e4),
    "velocity": (1e-12, 10.0),
    "acceleration": (1e-12, 1e4),
    "time": (1e-9, 1e7),
    "number": (1e-6, 1e6),  # dimensionless: friction coefficients, margins
}

BUDGET_NAMES = tuple(f.name for f in fields(Budgets))
DEFAULTS = Budgets()
_current: ContextVar[Budgets] = ContextVar("microdex_budgets", default=DEFAULTS)


def active() -> Budgets:
    """The budgets in force in this context."""
    return _current.get()


def parse_budgets(items: Iterable[str], base: Budgets | None = None) -> Budgets:
    """Budgets from "NAME=VALUE" strings (the CLI's --budget), over `base` or the defaults."""
    out = base or Budgets()
    for item in items:
        name, sep, raw = item.partition("=")
        name = name.strip()
        if not sep or name not in BUDGET_NAMES:
            raise InputError("--budget", item, f"must be NAME=VALUE with NAME one of "
                                               f"{', '.join(BUDGET_NAMES)}")
        try:
            value = float(raw)
        except ValueError:
            raise InputError("--budget", item, "needs a number after '='") from None
        if not (math.isfinite(value) and value > 0):
            raise InputError("--budget", item, "must be a positive finite number")
        kind = type(getattr(Budgets(), name))
        out = replace(out, **{name: kind(value) if kind is float else max(1, int(value))})
    return out


@contextmanager
def using(budgets: Budgets) -> Iterator[Budgets]:
    """Put `budgets` in force for the block."""
    token = _current.set(budgets)
    try:
        yield budgets
    finally:
        _current.reset(token)
