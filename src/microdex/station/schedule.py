"""The host loop's schedule and running state, and the bounds that follow from the plan."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from microdex.station.interfaces import Stage

Groups = list[tuple[Stage, list[int], list[int]]]
"""(stage, channels, station-axis indices) per distinct stage."""


def tick_count(duration: float, period: float) -> int:
    """Control ticks of a plan lasting `duration` s at `period` s: the last lands on its end."""
    return math.ceil(duration / period - 1e-9) + 1


def watchdog_lifetime(n_ticks: int, watchdog_timeout: float) -> float:
    """Longest (real s) a run of `n_ticks` ticks lasts from its start without falling silent.

    The loop beats at least twice a tick, and landing and settling (which do not beat) are
    one more stretch: 2 n_ticks + 2 gaps, each shorter than `watchdog_timeout`, or the
    watchdog had stopped the run already."""
    return (2 * n_ticks + 2) * watchdog_timeout


@dataclass(frozen=True)
class Schedule:
    """The plan sampled once a period: `plan[k]` (n_ticks + 1, 6) is the setpoint of tick
    k at plan time `taus[k]`; `turn` its turning points; `vmax`, `amax` the axes' limits."""

    n_ticks: int
    taus: np.ndarray
    plan: np.ndarray
    turn: np.ndarray
    vmax: np.ndarray
    amax: np.ndarray


@dataclass
class RunState:
    """What the setpoint loop has done so far, kept for the wind-up even after a fault.

    `k` is the tick being played and `c0` the clock time of tick 0 (moved on when a
    stall resynchronises the schedule); `speeds0` the axes' speeds to restore and
    `keepalive_on` the stages whose keep-alive is on."""

    groups: Groups
    c_start: float
    k: int = 0
    c0: float = 0.0
    last_tick: float = 0.0
    late_ticks: int = 0
    held: float = 0.0
    last_speed: np.ndarray | None = None
    errors: list[np.ndarray] = field(default_factory=list)
    intervals: list[float] = field(default_factory=list)
    speeds0: list[float] = field(default_factory=list)
    keepalive_on: list[Stage] = field(default_factory=list)
