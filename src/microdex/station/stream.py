"""Execution by the MCS2 trajectory stream: the controller plays the plan's positions from
its own buffer at a fixed rate, so no host-side control loop times the motion.

The plan is sampled at the stream rate (default 500 Hz; at most 560 Hz for six channels)
into frames, the buffer (1024 frames, 2 s at 500 Hz) is filled, and the host then only
polls every `POLL` s: it tops the buffer up, reads every axis and checks statuses and the
following error against the frame being played (known from the buffer's fill level, not
from a host clock). The host trusts the controller's free-buffer count only as far as
its own count allows: one above the buffer less the frames sent and not yet playable at
the stream rate is refused as a fault. Safety does not depend on the host: a buffer
underflow (the host fell silent) or a dropped link stops every channel in the controller.
On any fault, signal or exception the host aborts the stream and stops every axis,
completes the run log and raises `ExecutionFault`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from microdex.station.errors import MotionFault, RequestRefused, StationError
from microdex.station.interfaces import Reading
from microdex.station.results import (
    ExecutionFault,
    ExecutionResult,
    final_fields,
    with_log_failure,
)
from microdex.station.signals import Release, describe_fault, shielded, signal_name
from microdex.station.trajectory import ActuatorTrajectory

if TYPE_CHECKING:
    from microdex.station.executor import Executor

MAX_RATE = 560
"""Highest stream rate (Hz) of the MCS2 for six channels."""
DEFAULT_RATE = 500
"""Stream rate (Hz) unless one is given."""
BUFFER_FRAMES = 1024
"""Frames the MCS2 buffers."""
POLL = 0.05
"""Host poll interval (s): buffer top-up and fault checks, 25 frames at 500 Hz."""
END_MARGIN = 5.0
"""Seconds beyond the plan's duration after which a stream that has not ended is a fault."""
CLOCK_TOLERANCE = 1e-3
"""How much faster than the host's clock the controller's may run, in the bound on the
frames it can have played (quartz clocks differ by some 1e-5)."""


class StreamStage(Protocol):
    """A stage that plays trajectory streams (Mcs2Stage)."""

    name: str

    def stream_open(self, rate: int) -> None: ...
    def stream_frames(self, frames: list[dict[int, float]]) -> None: ...
    def stream_status(self, axes: list[int]) -> tuple[int, int, dict[int, Reading]]: ...
    def stream_close(self) -> None: ...
    def stream_abort(self) -> None: ...


def stream_stage(ex: Executor) -> StreamStage:
    """The one stage of the station, if it streams; StationError otherwise."""
    stages = ex.station.stages
    if len(stages) != 1 or not hasattr(stages[0], "stream_open"):
        raise RequestRefused(f"{ex.station.name}: the trajectory stream needs every axis on "
                           "one MCS2 controller (mcs2://HOST:PORT)")
    return stages[0]  # type: ignore[return-value]


def frames_of(traj: ActuatorTrajectory, rate: int) -> np.ndarray:
    """The plan sampled at `rate`: (n, 6), the last sample on the plan's end."""
    n = math.ceil(traj.duration * rate - 1e-9) + 1
    return traj.at(np.minimum(traj.t[0] + np.arange(n) / rate, traj.t[-1]))


def check_rate(rate: object) -> int:
    """`rate` (Hz) if a whole number from 1 to MAX_RATE; StationError otherwise."""
    if isinstance(rate, bool) or not isinstance(rate, int) or not 1 <= rate <= MAX_RATE:
        raise RequestRefused(f"stream_rate {rate!r}: must be a whole number of Hz from 1 to "
                           f"{MAX_RATE}")
    return rate


def run_streamed(ex: Executor, traj: ActuatorTrajectory, rate: int,
                 release: Release) -> ExecutionResult:
    """Execute `traj` by the trajectory stream at `rate` Hz (see module docstring): open
    and fill the stream, poll until it has played its last frame, settle; on any fault or
    signal (even one held since the log opened, raised by `release` once the header is
    written) `_Stream.wind_up` aborts the stream and stops every axis first."""
    clock = ex.station.clock
    run = _Stream(ex, stream_stage(ex), [a.channel for a in ex.station.axes])
    fault: str | None = None
    escaped: BaseException | None = None
    c_start = clock.now()
    try:
        ex._log_header(traj)  # still held: a log a signal ends opens with it
        release()
        run.start(traj, rate, c_start)
        deadline = clock.now() + traj.duration + END_MARGIN
        overdue = StationError(f"{run.stage.name}: stream still playing {END_MARGIN} s after "
                               "the plan's end")
        last = clock.now()
        # each poll waits POLL: the deadline is passed within this many polls
        for polls in range(1, math.ceil((traj.duration + END_MARGIN) / POLL) + 3):
            run.polls = polls
            clock.sleep(POLL)
            now = clock.now()
            run.intervals.append(now - last)
            last = now
            if run.poll(now):
                break
            if now > deadline:
                raise overdue
        else:  # the deadline passes by the last poll: a stream that has not ended is a fault
            raise overdue
        run.opened = False
        final = ex._settle(ex._groups())
        ex._log.write("measured", t=clock.now(), k=run.n, final=True, q=final)
    except (KeyboardInterrupt, Exception) as e:  # Ctrl-C, a stop signal, any failure
        fault = describe_fault(e)
    except BaseException as e:  # SystemExit and the like: stop and log, then let it go on
        fault, escaped = describe_fault(e), e
    return run.wind_up(traj, rate, c_start, fault, escaped)


@dataclass
class _Stream:
    """One streamed run: its frames, how many were sent, whether the stream is open, and
    what the polls measured (kept for the wind-up even after a fault)."""

    ex: Executor
    stage: StreamStage
    chans: list[int]
    frames: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    steps: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    sent: int = 0
    opened: bool = False
    opened_at: float = math.inf
    polls: int = 0
    t0: float = 0.0
    rate: int = 1
    errors: list[np.ndarray] = field(default_factory=list)
    intervals: list[float] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Frames of the plan."""
        return len(self.frames)

    def start(self, traj: ActuatorTrajectory, rate: int, t_log: float) -> None:
        """Sample the frames, check every axis is ready, pre-position, open the stream and
        fill the controller's buffer."""
        ex, log = self.ex, self.ex._log
        self.frames = frames_of(traj, check_rate(rate))
        self.t0, self.rate = float(traj.t[0]), rate
        self.steps = np.vstack([np.zeros((1, 6)), np.abs(np.diff(self.frames, axis=0))])
        log.write("event", t=t_log, kind="stream", rate_hz=rate, frames=self.n)
        ex._check_ready()
        if ex.preposition:
            ex._preposition(traj)
        with ex._cmd_lock:
            if ex._halt_reason is not None:  # an emergency stop during pre-positioning
                raise StationError(ex._halt_reason)
            self.opened = True  # set first: a stream_open cut short may still have opened it
            self.opened_at = ex.station.clock.now()  # no frame is played before it
            self.stage.stream_open(rate)
        self.send(min(self.n, BUFFER_FRAMES))

    def send(self, count: int) -> None:
        """Send the next `count` frames; close the stream after the last one."""
        ex = self.ex
        chunk = self.frames[self.sent:self.sent + count]
        with ex._cmd_lock:  # an emergency stop either comes first or stops these frames
            if ex._halt_reason is not None:
                raise StationError(ex._halt_reason)
            self.stage.stream_frames([dict(zip(self.chans, map(float, f), strict=True))
                                      for f in chunk])
            self.sent += len(chunk)
            if self.sent == self.n:
                self.stage.stream_close()

    def poll(self, now: float) -> bool:
        """One poll at clock time `now`: read the stream's state and every axis, check the
        following error against the frame being played, top the buffer up. True when the
        stream has played its last frame; StationError when it ended before it."""
        ex, n = self.ex, self.n
        if ex.on_tick is not None:
            ex.on_tick(self.polls, now)
        if ex._halt_reason is not None:  # an emergency stop from another thread
            raise StationError(ex._halt_reason)
        state, free, readings = self.stage.stream_status(self.chans)
        measured = check_readings(ex, readings, self.chans)  # a faulted axis says why first
        if state == 0 and self.sent < n:  # no frame goes to an ended stream
            raise StationError(f"{self.stage.name}: the stream ended before its last frame")
        if state:  # an idle stream's count says nothing of frames to send
            self.check_free(free, ex.station.clock.now())
        playing = min(max(self.sent - (BUFFER_FRAMES - free), 0), n - 1)
        err = measured - self.frames[playing]
        self.errors.append(err)
        ex._log.write("measured", t=now, k=playing, q=measured, state=state, free=free)
        if ex.on_measured is not None:
            ex.on_measured(now, measured.copy())
        if ex.on_progress is not None:
            ex.on_progress(self.t0 + playing / self.rate)
        step = self.steps[playing]
        worst = int(np.argmax(np.abs(err) - step))
        if abs(err[worst]) > ex.following_error + step[worst]:
            raise MotionFault(f"{ex.station.axes[worst].label}: following error "
                              f"{abs(err[worst]) * 1e6:.2f} µm exceeds "
                              f"{ex.following_error * 1e6:.2f} µm at frame {playing}")
        if self.sent < n and free > 0:
            self.send(min(free, n - self.sent))
        return state == 0

    def playable(self, now: float) -> int:
        """The most frames the controller can have played by clock time `now`: those sent,
        or as many as the stream rate allows since the stream was opened, and one more (a
        controller may free a frame's place as the axes start towards it; the emulator
        frees it once they reach it)."""
        elapsed = max(now - self.opened_at, 0.0) * self.rate * (1 + CLOCK_TOLERANCE)
        return min(self.sent, math.floor(elapsed) + 1)

    def check_free(self, free: int, now: float) -> None:
        """Refuse (StationError) a free buffer count that cannot be true at `now`: outside
        0 to BUFFER_FRAMES, or more than the buffer less the frames sent and not yet
        playable. The host thus never sends more than its own count says the buffer can
        hold. An overstatement within it (as much as that frame, the frames of the time
        from the open to the stream's start and the clock tolerance) still ends in the
        controller's overflow stop, which the host reports in one line; the host cannot
        tell it from the truth, as it cannot see when the stream started."""
        most = BUFFER_FRAMES - (self.sent - self.playable(now))
        if not 0 <= free <= most:
            raise StationError(
                f"{self.stage.name}: free stream buffer reported {free} frames, impossible: "
                f"at most {most} (a buffer of {BUFFER_FRAMES}, {self.sent} frames sent, at "
                f"most {self.playable(now)} played at {self.rate} Hz)")

    def wind_up(self, traj: ActuatorTrajectory, rate: int, c_start: float, fault: str | None,
                escaped: BaseException | None) -> ExecutionResult:
        """End the run, shielded from signals: on a fault abort the stream and stop every
        axis, then write the final record and raise (ExecutionFault, or what escaped);
        otherwise return the result."""
        ex, clock, log = self.ex, self.ex.station.clock, self.ex._log
        with shielded() as signals:  # later signals wait for the stop and the log
            if fault is None and signals is not None and signals.first is not None:
                fault = f"interrupted by {signal_name(signals.first)}"
            stop = None
            if fault is not None:
                ex._record("event", t=clock.now(), kind="fault", message=fault)
                earlier, aborted = ex._stop, not self.opened
                if self.opened:
                    try:
                        self.stage.stream_abort()
                        aborted = True
                    except StationError as e:  # written, maybe, but not confirmed: say so
                        ex._record("event", t=clock.now(), kind="stream_abort",
                                   failure=str(e))
                stop = ex._halt(fault)
                if earlier is not None and not aborted:  # that stop may predate the stream
                    failures = ex.station.stop_all()
                    ex._record("event", t=clock.now(), kind="stop_all", reason=fault,
                               failures=failures)
            result = ex._result(traj, self.errors, self.intervals, self.polls,
                                clock.now() - c_start, fault, stop)
            result.extras.update(stream_rate_hz=rate, frames=self.n, frames_sent=self.sent)
            ex._record("final", t=clock.now(), error=fault, ticks=self.polls,
                       frames_sent=self.sent,
                       **final_fields(result, stop, [] if signals is None else signals.names()))
            if escaped is not None:
                raise escaped
            fault = with_log_failure(fault, log)
            if fault is not None:
                raise ExecutionFault(fault, result)
        return result


def check_readings(ex: Executor, readings: dict[int, Reading], chans: list[int]) -> np.ndarray:
    """Positions (6,) in station axis order; MotionFault on a faulted axis."""
    for ax, ch in zip(ex.station.axes, chans, strict=True):
        if readings[ch].status.fault:
            raise MotionFault(f"{ax.label} ({ax.stage.name} channel {ch}): "
                              f"{readings[ch].status.fault}")
    return np.array([readings[ch].position for ch in chans])
