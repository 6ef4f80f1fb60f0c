"""Progress of `run` and `calibrate` on stderr: a live display on a terminal, plain lines
with `--progress` (logs, CI), nothing otherwise (stderr then holds only the error line).

The run's display never delays the control loop: the executor's `on_progress(tau)` only
notes the plan time (and, in plain mode, writes a line when a phase begins: at most once
a phase); the live display is drawn by rich's own refresh thread.
"""

from __future__ import annotations

import bisect
import sys
import time
from collections.abc import Sequence
from types import TracebackType
from typing import Literal, TextIO

from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.progress_bar import ProgressBar
from rich.table import Table

Mode = Literal["live", "plain", "off"]
PhaseSpan = tuple[str, float, float]
"""(name, t_start, t_end) of a plan phase, s."""


def progress_mode(forced: bool, console: Console | None = None) -> Mode:
    """"plain" when `--progress` forced it, "live" when stderr is a terminal, else "off"."""
    if forced:
        return "plain"
    return "live" if (console or Console(stderr=True)).is_terminal else "off"


class RunProgress:
    """A run's progress: its phase, the share of plan time played, the elapsed time.

    Use as a context manager around the run and pass `update` as the executor's
    `on_progress`. `phases` are (name, t_start, t_end); `duration` the plan's end (s)."""

    def __init__(self, phases: Sequence[PhaseSpan], duration: float, mode: Mode,
                 console: Console | None = None, stream: TextIO | None = None) -> None:
        self.phases = tuple(phases) or (("trajectory", 0.0, duration),)
        self.duration = duration
        self.mode = mode
        self.tau = 0.0
        self.entered = 0  # phases announced (plain mode)
        self._starts = [p[1] for p in self.phases]
        self._stream = stream
        self._started = time.perf_counter()
        self._live = (Live(self, console=console or Console(stderr=True), transient=False,
                           refresh_per_second=4) if mode == "live" else None)

    def __enter__(self) -> RunProgress:
        self._started = time.perf_counter()
        if self._live is not None:
            self._live.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:  # completed: the plan was played to its end
            self.update(self.duration)
        if self._live is not None:
            self._live.stop()

    def update(self, tau: float) -> None:
        """The executor's `on_progress`: note plan time `tau` (s); in plain mode announce
        each phase begun since the last call."""
        self.tau = tau
        if self.mode == "plain":
            while self.entered < len(self.phases) and tau >= self.phases[self.entered][1]:
                self._announce(self.entered)
                self.entered += 1

    def _announce(self, i: int) -> None:
        name, start, _ = self.phases[i]
        print(f"phase {i + 1}/{len(self.phases)} {name}: plan time {start:.3f} s of "
              f"{self.duration:.3f} s ({self._percent(start):.0f}%), elapsed "
              f"{time.perf_counter() - self._started:.1f} s",
              file=self._stream or sys.stderr, flush=True)

    def _percent(self, tau: float) -> float:
        return 100.0 * min(max(tau / self.duration, 0.0), 1.0) if self.duration > 0 else 100.0

    def phase_at(self, tau: float) -> int:
        """Index of the phase being played at plan time `tau`."""
        return max(bisect.bisect_right(self._starts, tau) - 1, 0)

    def __rich__(self) -> Table:
        """The live line (drawn by rich's refresh thread, from the last noted `tau`)."""
        tau = min(self.tau, self.duration)
        i = self.phase_at(tau)
        line = Table.grid(padding=(0, 1))
        line.add_row(f"[bold]phase {i + 1}/{len(self.phases)} {self.phases[i][0]}",
                     ProgressBar(total=100.0, completed=self._percent(tau), width=30),
                     f"{self._percent(tau):3.0f}%", f"{tau:.2f}/{self.duration:.2f} s plan",
                     f"elapsed {time.perf_counter() - self._started:.1f} s")
        return line


class CalibrationProgress:
    """Calibration's progress: finger i of n, point k of N. Pass `update` as
    `calibrate_station`'s `on_point`; plain mode writes one line per finger done."""

    def __init__(self, fingers: int, mode: Mode, console: Console | None = None,
                 stream: TextIO | None = None) -> None:
        self.fingers = fingers
        self.mode = mode
        self._stream = stream
        self._started = self._finger_started = time.perf_counter()
        self._bar: Progress | None = None
        if mode == "live":
            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TextColumn("points"),
                                 TimeElapsedColumn(),
                                 console=console or Console(stderr=True), transient=False)
            self._task = self._bar.add_task(f"finger 1/{fingers}", total=None)

    def __enter__(self) -> CalibrationProgress:
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.stop()

    def update(self, finger: int, done: int, total: int) -> None:
        """Point `done` of `total` of finger `finger` (from 0) observed."""
        label = f"finger {finger + 1}/{self.fingers}"
        if self._bar is not None:
            self._bar.update(self._task, description=label, completed=done, total=total)
        if self.mode == "plain" and done == total:
            now = time.perf_counter()
            print(f"{label}: {done}/{total} points in {now - self._finger_started:.1f} s",
                  file=self._stream or sys.stderr, flush=True)
            self._finger_started = now
