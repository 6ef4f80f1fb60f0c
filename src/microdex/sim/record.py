"""The simulator's record of samples: solutions kept by reference while stepping, arrays
built once when read (`engine.run` fills it, `simulate_bases` reads it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from itertools import chain
from operator import attrgetter

import numpy as np

from microdex.sim.modes import EventDict
from microdex.sim.state import FREE, Modes, Sol


@dataclass
class Record:
    """Samples accumulated as references (the solutions are never changed once solved);
    the arrays are built once, when first read."""

    t: list[float] = field(default_factory=list)
    base: list[list[float]] = field(default_factory=list)
    sols: list[Sol] = field(default_factory=list)
    modes: list[Modes] = field(default_factory=list)
    events: list[EventDict] = field(default_factory=list)
    unresolved: list[float] = field(default_factory=list)  # samples left inconsistent

    def add(self, t: float, sol: Sol, modes: Modes, base: list[float]) -> None:
        """Append one sample."""
        self.t.append(t)
        self.sols.append(sol)
        self.modes.append(modes)
        self.base.append(base)

    @cached_property
    def mode(self) -> np.ndarray:
        """Finger modes, (N, fingers) ints."""
        rows: dict[int, tuple[int, ...]] = {}  # consecutive samples share their Modes
        for m in self.modes:
            if id(m) not in rows:
                rows[id(m)] = tuple(fm.mode for fm in m.fingers)
        flat = list(chain.from_iterable(rows[id(m)] for m in self.modes))
        return np.array(flat, dtype=int).reshape(len(self.modes), -1)

    @cached_property
    def sub(self) -> list[int]:
        """Substrate modes, one per sample."""
        return [m.sub for m in self.modes]

    @cached_property
    def pose(self) -> np.ndarray:
        """Object pose (x, y, theta), (N, 3)."""
        flat = list(chain.from_iterable((s.x, s.y, s.th) for s in self.sols))
        return np.array(flat, dtype=float).reshape(-1, 3)

    def _pairs(self, ax: str, ay: str) -> np.ndarray:
        n = len(self.sols)
        xs = np.array(list(chain.from_iterable(map(attrgetter(ax), self.sols))), dtype=float)
        ys = np.array(list(chain.from_iterable(map(attrgetter(ay), self.sols))), dtype=float)
        return np.stack([xs.reshape(n, -1), ys.reshape(n, -1)], axis=-1)

    @cached_property
    def bases(self) -> np.ndarray:
        """The bases, (N, fingers, 2)."""
        flat = np.array(list(chain.from_iterable(self.base)), dtype=float)
        return flat.reshape(len(self.t), -1, 2)

    @cached_property
    def tip(self) -> np.ndarray:
        """Tip centres, (N, fingers, 2): the base for a free finger."""
        return np.where(self._free, self.bases, self._pairs("tipx", "tipy"))

    @cached_property
    def contact(self) -> np.ndarray:
        """Contact points, (N, fingers, 2): NaN for a free finger."""
        return np.where(self._free, math.nan, self._pairs("cx", "cy"))

    @cached_property
    def force(self) -> np.ndarray:
        """Finger forces on the object, (N, fingers, 2): zero for a free finger."""
        return np.where(self._free, 0.0, self._pairs("fx", "fy"))

    @cached_property
    def _free(self) -> np.ndarray:
        return (self.mode == FREE)[..., None]
