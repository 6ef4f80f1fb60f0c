"""The simulator's record of samples: solutions kept by reference while stepping (one `Sol`
per sample, or a block of rows from the compiled steps), arrays built once when read
(`engine.run` fills it, `simulate_bases` reads it)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np

from microdex.sim.modes import EventDict
from microdex.sim.state import FREE, Modes, Sol

N_QUANTITIES = 9  # a row: x, y, th, then s, fx, fy, cx, cy, tipx, tipy, N, T per finger


def sol_row(sol: Sol) -> list[float]:
    """A solution as one row (the layout of the compiled steps' output)."""
    return [sol.x, sol.y, sol.th, *sol.s, *sol.fx, *sol.fy, *sol.cx, *sol.cy, *sol.tipx,
            *sol.tipy, *sol.N, *sol.T]


class Record:
    """Samples accumulated as references (the solutions are never changed once solved);
    the arrays are built once, when first read. `source` holds the sampled bases (N,
    2 fingers): a sample at one of them is kept as its index, one between two (located by
    bisection) as its own bases."""

    def __init__(self, source: np.ndarray) -> None:
        self.source = source
        self.t: list[float] = []
        self.runs: list[tuple[Modes, int]] = []  # the samples' modes: (modes, samples) runs
        self.events: list[EventDict] = []
        self.unresolved: list[float] = []  # samples left inconsistent
        # one sample's Sol, a block of rows, or (Sol, n): one solution for n samples
        self.parts: list[Sol | np.ndarray | tuple[Sol, int]] = []
        self._index: list[int] = []  # >= 0: a row of `source`; < 0: -1 - a row of `_extra`
        self._extra: list[list[float]] = []

    def grown(self, source: np.ndarray) -> None:
        """`source` has grown (the same rows first, more after): the arrays are built anew
        when next read."""
        self.source = source
        for name, attr in vars(Record).items():
            if isinstance(attr, cached_property):
                self.__dict__.pop(name, None)

    def add(self, t: float, sol: Sol, modes: Modes, base: int | list[float]) -> None:
        """Append one sample at bases `base`: the index of a source row, or the bases."""
        self.t.append(t)
        self.parts.append(sol)
        self._modes(modes, 1)
        if isinstance(base, int):
            self._index.append(base)
        else:
            self._index.append(-1 - len(self._extra))
            self._extra.append(base)

    def add_many(self, t: Sequence[float], sols: Sol | np.ndarray, modes: Modes,
                 start: int) -> None:
        """Append samples at the source rows from `start` on with the same modes: one
        solution for all, or a row each."""
        self.t.extend(t)
        self._modes(modes, len(t))
        self._index.extend(range(start, start + len(t)))
        self.parts.append((sols, len(t)) if isinstance(sols, Sol) else sols)

    def _modes(self, modes: Modes, n: int) -> None:
        if self.runs and self.runs[-1][0] is modes:
            self.runs[-1] = (modes, self.runs[-1][1] + n)
        else:
            self.runs.append((modes, n))

    def sample(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sample j's pose (3,), tips (fingers, 2) and bases (fingers, 2), read without
        building the arrays (a growing run read near its end, again and again)."""
        if not 0 <= j < len(self.t):
            raise IndexError(f"sample {j} of {len(self.t)}")
        row = np.asarray(self._row_at(j), dtype=float)
        fingers = self._modes_at(j).fingers
        nf = len(fingers)
        i = self._index[j]
        bases = np.array(self.source[i] if i >= 0 else self._extra[-1 - i], dtype=float)
        bases = bases.reshape(nf, 2)
        tip = np.stack([row[3 + 5 * nf:3 + 6 * nf], row[3 + 6 * nf:3 + 7 * nf]], axis=-1)
        free = np.array([fm.mode == FREE for fm in fingers])[:, None]
        return row[:3].copy(), np.where(free, bases, tip), bases

    def _row_at(self, j: int) -> Sequence[float]:
        """Sample j's solution as a row (`sol_row`), found from the last part back."""
        end = len(self.t)
        for p in reversed(self.parts):
            end -= 1 if isinstance(p, Sol) else p[1] if isinstance(p, tuple) else len(p)
            if j >= end:
                if isinstance(p, np.ndarray):
                    return p[j - end]
                return sol_row(p if isinstance(p, Sol) else p[0])
        raise IndexError(j)

    def _modes_at(self, j: int) -> Modes:
        end = len(self.t)
        for modes, n in reversed(self.runs):
            end -= n
            if j >= end:
                return modes
        raise IndexError(j)

    @cached_property
    def rows(self) -> np.ndarray:
        """Every sample's solution as a row (`sol_row`), (N, 3 + 9 fingers)."""
        width = 3 + N_QUANTITIES * len(self.runs[0][0].fingers)
        blocks: list[np.ndarray] = []
        pending: list[list[float]] = []
        for p in self.parts:
            if isinstance(p, Sol):
                pending.append(sol_row(p))
                continue
            if pending:
                blocks.append(np.array(pending, dtype=float))
                pending = []
            if isinstance(p, tuple):
                blocks.append(np.broadcast_to(np.array(sol_row(p[0]), dtype=float),
                                              (p[1], width)))
            else:
                blocks.append(p)
        if pending:
            blocks.append(np.array(pending, dtype=float))
        return np.concatenate(blocks).reshape(len(self.t), width)

    @cached_property
    def mode(self) -> np.ndarray:
        """Finger modes, (N, fingers) ints."""
        rows = np.array([[fm.mode for fm in m.fingers] for m, _ in self.runs], dtype=int)
        return np.repeat(rows, [n for _, n in self.runs], axis=0)

    @cached_property
    def sub(self) -> np.ndarray:
        """Substrate modes, one per sample (ints)."""
        return np.repeat(np.array([m.sub for m, _ in self.runs], dtype=int),
                         [n for _, n in self.runs])

    @cached_property
    def pose(self) -> np.ndarray:
        """Object pose (x, y, theta), (N, 3)."""
        return np.ascontiguousarray(self.rows[:, :3])

    def _pairs(self, qx: int, qy: int) -> np.ndarray:
        """Quantities qx and qy (their index in the row after the pose), (N, fingers, 2)."""
        nf = self.mode.shape[1]
        r = self.rows[:, 3:]
        return np.stack([r[:, qx * nf:(qx + 1) * nf], r[:, qy * nf:(qy + 1) * nf]], axis=-1)

    @cached_property
    def bases(self) -> np.ndarray:
        """The bases, (N, fingers, 2)."""
        index = np.array(self._index, dtype=np.intp)
        if self._extra:
            rows = np.concatenate([self.source, np.array(self._extra, dtype=float)])
            index = np.where(index >= 0, index, len(self.source) - 1 - index)
        else:
            rows = self.source
        return rows[index].reshape(len(self.t), -1, 2)

    @cached_property
    def tip(self) -> np.ndarray:
        """Tip centres, (N, fingers, 2): the base for a free finger."""
        return np.where(self._free, self.bases, self._pairs(5, 6))

    @cached_property
    def contact(self) -> np.ndarray:
        """Contact points, (N, fingers, 2): NaN for a free finger."""
        return np.where(self._free, np.nan, self._pairs(3, 4))

    @cached_property
    def force(self) -> np.ndarray:
        """Finger forces on the object, (N, fingers, 2): zero for a free finger."""
        return np.where(self._free, 0.0, self._pairs(1, 2))

    @cached_property
    def _free(self) -> np.ndarray:
        return (self.mode == FREE)[..., None]
