"""Safe execution of a plan on a station: validate, stream host-timed setpoints, stop on faults.

Each control period the executor reads every axis and sends the setpoint of the next
period (one round trip per stage), then reads again half a period later. That second
read feeds the controllers' keep-alive and halves the fault-detection delay. A watchdog
thread stops everything if the loop falls silent. On any fault — exception, lost
connection, following error, emergency stop, Ctrl-C — every axis is stopped first, the
run log is completed, and `ExecutionFault` (a StationError) is raised.
"""

from __future__ import annotations

import collections
import contextlib
import math
import numbers
import statistics
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from microdex.budgets import active
from microdex.io.runlog import RunLog, describe_calibration, versions
from microdex.station.chords import check_interval, check_stream_rate
from microdex.station.clock import ManualClock
from microdex.station.errors import MotionFault, RequestRefused, StationError
from microdex.station.interfaces import Reading, Stage
from microdex.station.results import (
    AxisTracking,
    ExecutionFault,
    ExecutionResult,
    StopRecord,
    final_fields,
    with_log_failure,
)
from microdex.station.schedule import (
    Groups,
    RunState,
    Schedule,
    tick_count,
    watchdog_lifetime,
)
from microdex.station.signals import Release, deferred, describe_fault, shielded, signal_name
from microdex.station.station import Station
from microdex.station.stream import DEFAULT_RATE, check_rate
from microdex.station.streaming import feedforward, turning_points
from microdex.station.trajectory import ActuatorTrajectory, plan_arrays, to_actuator, validate
from microdex.station.transport import STOP_GRACE

WATCHDOG_MANUAL = 10.0
"""Default watchdog timeout (real s) on a manual clock: a busy host may pause a simulated
run for a second or more, which endangers nothing there."""
LONGEST_EXTRA_PERIOD = 1.0
"""Longest control period (s) beyond the plan's duration: a shorter plan (a closed loop's
one-sample segment) is played in one period, and a longer period would only keep the host
waiting (at 1e6 s, 11 days for a 1 s plan)."""
LINK_PROBES = 30
"""Most probes of the link check before a run; the best one is the link's own speed (a
busy host only ever adds to it), so the check ends at the first probe that fits."""
LINK_CHECK_BUDGET = 2.0
"""Real seconds after which the link check stops probing a link too slow for the period
(at 0.9 s a round trip, its LINK_PROBES probes took 27 s to refuse it)."""
LINK_MARGIN = 1.25
"""A control tick (three reads of every axis) times this must fit in the period."""
LINK_WINDOW = 75
"""Link exchanges (three a tick) over which the run watches the link's speed."""
LINK_OVERRUN = 4.0
"""The run is stopped when a tick's exchanges take, in median over `LINK_WINDOW`, more
than this many periods (or half the keep-alive, if longer): control is then lost."""


class _Halt(Exception):
    """Raised inside the loop when another thread halted the run."""


def _check_bounds(**bounds: tuple[float | None, str]) -> None:
    """Refuse a safety bound (value, unit) that cannot hold: not positive and finite (a NaN
    following error never trips, a NaN watchdog timeout ends the watchdog as it starts, a
    0 s keep-alive switches it off); None is the default."""
    for name, (value, unit) in bounds.items():
        if value is not None and not (isinstance(value, numbers.Real) and value > 0
                                      and math.isfinite(value)):
            raise RequestRefused(f"{name} {value!r} {unit} must be positive and finite")


class Executor:
    """Stream a plan to a station safely (see module docstring).

    `period` is the control period (s); `following_error` the largest allowed |measured −
    commanded| (m); `keepalive` the controller keep-alive (s): a lost link stops the axes
    within it. Its default is 0.75 period on a simulated (manual) clock, where ticks are
    exact, and max(0.75 period, 0.1 s) on a real clock, because a general-purpose OS can
    stall the loop for tens of ms; on a real-time host pass 0.75 period explicitly.
    `watchdog_timeout` is how long (real s) the loop may stay silent: max(0.25, 25 period)
    by default, and WATCHDOG_MANUAL on a manual clock, where simulated time waits for a
    stalled loop and only a hung one matters; `on_tick(k, t)` is
    called at each tick (tests use it to inject faults); `on_measured(t, q)` receives the
    six measured actuator positions (m, station axis order) of each tick — the hook for a
    digital twin (convert with the calibration's `actuator_to_work`); `on_progress(tau)`
    receives, once a tick (once a poll when streaming), the plan time (s) being played —
    for a progress display, it must only note it and return (the display draws elsewhere).
    `mode` is the setpoint law of the host loop ("feedforward" or "position"), or "stream":
    the MCS2 trajectory stream at `stream_rate` Hz, no host loop (see station.stream).
    """

    def __init__(self, station: Station, *, period: float = 0.01,
                 following_error: float = 20e-6, keepalive: float | None = None,
                 watchdog_timeout: float | None = None, log_path: Path | str | None = None,
                 preposition: bool = True, settle_timeout: float = 1.0,
                 mode: str = "feedforward", stream_rate: int = DEFAULT_RATE,
                 on_tick: Callable[[int, float], None] | None = None,
                 on_measured: Callable[[float, np.ndarray], None] | None = None,
                 on_progress: Callable[[float], None] | None = None) -> None:
        if not (period > 0 and math.isfinite(period)):
            raise RequestRefused(f"control period {period!r} s must be positive and finite")
        _check_bounds(following_error=(following_error, "m"), keepalive=(keepalive, "s"),
                      watchdog_timeout=(watchdog_timeout, "s"),
                      settle_timeout=(settle_timeout, "s"))
        self.station = station
        self.period = float(period)
        self.following_error = following_error
        if keepalive is None:
            manual = isinstance(station.clock, ManualClock)
            keepalive = 0.75 * period if manual else max(0.75 * period, 0.1)
        self.keepalive = keepalive
        self.watchdog_timeout = watchdog_timeout or (
            WATCHDOG_MANUAL if isinstance(station.clock, ManualClock) else max(0.25, 25 * period))
        self.log_path = Path(log_path) if log_path is not None else None
        if mode not in ("feedforward", "position", "stream"):
            raise RequestRefused(f"streaming mode {mode!r} is not feedforward, position or stream")
        self.mode = mode
        self.stream_rate = check_rate(stream_rate)
        self.preposition = preposition
        self.settle_timeout = settle_timeout
        self.on_tick = on_tick
        self.on_measured = on_measured
        self.on_progress = on_progress
        self._cmd_lock = threading.RLock()
        self._halt_lock = threading.Lock()
        self._halt_reason: str | None = None
        self._fault_time: float | None = None
        self._stop: StopRecord | None = None
        self._heartbeat = time.perf_counter()
        self._link_times: collections.deque[float] = collections.deque(maxlen=LINK_WINDOW)
        self._log = RunLog(None)

    # -- public -----------------------------------------------------------------------
    @property
    def log_opened(self) -> bool:
        """Whether `run` has opened its run log file (it then completes it, whatever
        happens; never without a `log_path`)."""
        return self._log.path is not None

    def prepare(self, plan: Any, base: Any = None) -> ActuatorTrajectory:
        """Convert and validate a plan, and check that the links carry a control tick
        within the period, without moving anything (dry run)."""
        t, b = plan_arrays(plan, base)
        traj = to_actuator(self.station, t, b)
        validate(self.station, traj, base=b)
        ratio = traj.duration / self.period  # beyond any float at a vanishing period
        ticks: float = tick_count(traj.duration, self.period) if math.isfinite(ratio) else ratio
        most = active().samples
        if self.mode != "stream" and ticks > most:  # each a setpoint, measured
            raise active().refuse("samples", ticks, f"control ticks of a {traj.duration:g} s "
                                                    f"plan at a period of {self.period:g} s")
        if self.mode == "stream":  # the controller times the motion (station.stream)
            from microdex.station.stream import MAX_RATE, stream_stage

            check_stream_rate(traj, self.stream_rate, MAX_RATE)
            stream_stage(self)
        else:
            check_interval(traj, self.period, f"control period {self.period:g} s", most)
            if self.period > max(traj.duration, LONGEST_EXTRA_PERIOD):  # a straight plan
                raise RequestRefused(  # passes any chord check: the host would sleep it
                    f"control period {self.period:g} s must be at most the plan's duration "
                    f"({traj.duration:g} s) or {LONGEST_EXTRA_PERIOD:g} s")
            self._check_link()
        return traj

    def emergency_stop(self, reason: str = "emergency stop",
                       on_stopped: Callable[[StopRecord], None] | None = None) -> StopRecord:
        """Stop every axis now and end the run with an error; callable from any thread.

        `on_stopped(record)` is called as soon as every axis was told to stop, before the
        run log records it (an operator's answer need not wait for the disk)."""
        clock = self.station.clock
        self._request_halt(reason, clock.now())
        # the loop may be stuck in an exchange holding the lock: then the stop preempts
        # the link (see LineLink.urgent) instead of waiting on it
        got = self._cmd_lock.acquire(timeout=STOP_GRACE)
        try:
            return self._halt(reason, on_stopped)
        finally:
            if got:
                self._cmd_lock.release()

    def run(self, plan: Any, base: Any = None) -> ExecutionResult:
        """Validate (unless given the trajectory `prepare` returned), then execute; returns
        the result or raises ExecutionFault after stopping. An emergency stop asked before
        (while this validates, or before the call: a web run's thread starting) ends the run
        before it moves anything; the halt is cleared when a run ends, for the next one."""
        try:
            traj = plan if isinstance(plan, ActuatorTrajectory) else self.prepare(plan, base)
            # a signal from the log's opening on is raised inside the run's fault handling
            with deferred() as release:
                self._log = RunLog(self.log_path)
                with self._halt_lock:
                    if self._stop is not None:  # asked before the run: it opens this log
                        self._log_stop(self._stop)
                self._link_times.clear()
                if self.mode == "stream":
                    from microdex.station.stream import run_streamed

                    return run_streamed(self, traj, self.stream_rate, release)
                return self._run(traj, release)
        finally:
            self._log.close()
            with self._halt_lock:
                self._halt_reason, self._fault_time, self._stop = None, None, None

    # -- internals -----------------------------------------------------------------------
    def _request_halt(self, reason: str, t: float) -> None:
        with self._halt_lock:
            if self._halt_reason is None:
                self._halt_reason = reason
                self._fault_time = t

    def _halt(self, reason: str,
              on_stopped: Callable[[StopRecord], None] | None = None) -> StopRecord:
        """Stop every stage (once); record the latency, tell `on_stopped`, then log it
        (under the lock: a run that ends meanwhile logs its final record after this)."""
        clock = self.station.clock
        self._request_halt(reason, clock.now())
        with self._halt_lock:
            if self._stop is not None:
                if on_stopped is not None:
                    on_stopped(self._stop)
                return self._stop
            r0 = time.perf_counter()
            failures = tuple(self.station.stop_all())
            record = StopRecord(reason=self._halt_reason or reason,
                                fault_time=self._fault_time or clock.now(),
                                stopped_time=clock.now(), real_latency=time.perf_counter() - r0,
                                failures=failures)
            self._stop = record
            if on_stopped is not None:
                on_stopped(record)
            self._log_stop(record)
        return record

    def _log_stop(self, record: StopRecord) -> None:
        self._record("event", t=record.stopped_time, kind="stop_all",
                     reason=record.reason, fault_time=record.fault_time,
                     latency_s=record.latency, real_latency_s=record.real_latency,
                     failures=list(record.failures))

    def _record(self, record_type: str, /, **fields: Any) -> None:
        """Write (and sync) a record of a run's stop or end: a log that cannot be written
        then must not keep an axis moving (its failure is kept in `RunLog.error`, reported
        by `with_log_failure`)."""
        with contextlib.suppress(OSError):
            self._log.write(record_type, sync=True, **fields)

    def _groups(self) -> Groups:
        """(stage, channels, station-axis indices) per distinct stage."""
        out = []
        for stage in self.station.stages:
            idx = [j for j, a in enumerate(self.station.axes) if a.stage is stage]
            out.append((stage, [self.station.axes[j].channel for j in idx], idx))
        return out

    def _exchange(self, groups: Groups,
                  setpoint: np.ndarray | None) -> np.ndarray:
        """Read all axes (and send `setpoint` when given); check statuses; positions (6,)."""
        measured = np.empty(6)
        with self._cmd_lock:
            if self._halt_reason is not None:
                raise _Halt(self._halt_reason)
            readings: list[tuple[int, Reading]] = []
            r0 = time.perf_counter()
            for stage, chans, idx in groups:
                if self._halt_reason is not None:
                    raise _Halt(self._halt_reason)
                targets = ({ch: float(setpoint[j]) for ch, j in zip(chans, idx, strict=True)}
                           if setpoint is not None else {})
                got = stage.read_and_move(targets, chans) if targets else stage.read(chans)
                readings += [(j, got[ch]) for ch, j in zip(chans, idx, strict=True)]
            self._link_times.append(time.perf_counter() - r0)
        for j, r in readings:
            measured[j] = r.position
            if r.status.fault:
                ax = self.station.axes[j]
                raise MotionFault(f"{ax.label} ({ax.stage.name} channel {ax.channel}): "
                                  f"{r.status.fault}")
        return measured

    def _command(self, groups: Groups, target: np.ndarray,
                 speed: np.ndarray | None) -> None:
        """Send targets (and speed limits) to every axis, one write per stage."""
        with self._cmd_lock:
            if self._halt_reason is not None:
                raise _Halt(self._halt_reason)
            r0 = time.perf_counter()
            for stage, chans, idx in groups:
                if self._halt_reason is not None:
                    raise _Halt(self._halt_reason)
                targets = {ch: float(target[j]) for ch, j in zip(chans, idx, strict=True)}
                speeds = (None if speed is None else
                          {ch: float(speed[j]) for ch, j in zip(chans, idx, strict=True)})
                stage.read_and_move(targets, [], speeds)
            self._link_times.append(time.perf_counter() - r0)

    def _watchdog(self, done: threading.Event, n_ticks: int) -> None:
        """Stop everything when the loop falls silent or the link cannot carry the period.

        A loop stuck in an exchange with a silent or babbling controller is silent too:
        the stop then preempts the link (LineLink.urgent) rather than waiting on it. The
        link's speed is judged in real time only (a manual clock waits for the link).
        A run of `n_ticks` ticks that never fell silent lasts at most `watchdog_lifetime`;
        one that outlasts it is stopped too.
        """
        interval = min(self.watchdog_timeout / 4, 0.05)
        limit = max(LINK_OVERRUN * self.period, self.keepalive / 2)
        timed = not isinstance(self.station.clock, ManualClock)  # simulated time waits
        lifetime = watchdog_lifetime(n_ticks, self.watchdog_timeout)
        for _ in range(math.ceil(lifetime / interval)):
            if done.wait(interval):
                return
            silent = time.perf_counter() - self._heartbeat
            if silent > self.watchdog_timeout:
                self.emergency_stop(f"watchdog: control loop silent for {silent:.3f} s")
                return
            times = list(self._link_times)
            tick = 3 * statistics.median(times) if len(times) == LINK_WINDOW else 0.0
            if timed and tick > limit:
                self.emergency_stop(
                    f"link too slow: a control tick on {self.station.name} took "
                    f"{tick * 1e3:.1f} ms (median of the last {LINK_WINDOW // 3} ticks), "
                    f"more than {limit * 1e3:.1f} ms; use a period of "
                    f"{math.ceil(tick * LINK_MARGIN * 100) / 100:.2f} s or more")
                return
        if not done.is_set():
            self.emergency_stop(f"watchdog: the run outlasted {lifetime:.1f} s, the most its "
                                f"{n_ticks} ticks can take without falling silent")

    def _check_link(self) -> None:
        """Refuse a period shorter than a control tick, which reads every axis twice and
        sends each a setpoint: about three reads of every axis, timed in real time before
        anything moves. The best of up to LINK_PROBES probes (as many as LINK_CHECK_BUDGET
        allows) is the link's own speed, since a busy host only adds to it; with a margin
        (LINK_MARGIN) it must fit in the period. During the run the watchdog keeps
        measuring. A serial line at 115200 baud needs about 35 ms. On a manual clock,
        simulated time waits for the link, so there is nothing to check."""
        if isinstance(self.station.clock, ManualClock):
            return
        groups = self._groups()
        best = math.inf
        start, probes = time.perf_counter(), 0
        for _ in range(LINK_PROBES):
            probes += 1
            r0 = time.perf_counter()
            for stage, chans, _ in groups:
                stage.read(chans)
            best = min(best, 3 * (time.perf_counter() - r0))
            if best * LINK_MARGIN <= self.period:
                return
            if time.perf_counter() - start >= LINK_CHECK_BUDGET:
                break
        suggested = math.ceil(best * LINK_MARGIN * 1.2 * 100) / 100
        raise RequestRefused(
            f"period {self.period * 1e3:.1f} ms is shorter than a control tick on "
            f"{self.station.name} ({best * 1e3:.1f} ms: three reads of every axis, best of "
            f"{probes} probes, with a margin of {LINK_MARGIN}); use a period of "
            f"{suggested:.2f} s or more")

    def _check_ready(self) -> None:
        for a in self.station.axes:
            st = a.stage.status(a.channel)
            if st.fault:
                raise StationError(f"{a.label} ({a.stage.name} channel {a.channel}): {st.fault}")
            if not st.referenced:
                raise StationError(f"{a.label} ({a.stage.name} channel {a.channel}) is not "
                                   f"referenced; find the reference marks first")

    def _preposition(self, traj: ActuatorTrajectory) -> None:
        """Move every axis to the plan's first sample and wait. The moves go out under the
        command lock, the halt looked at before each: a stop asked meanwhile (from another
        thread) either comes after them all or keeps the rest from going out."""
        if self._halt_reason is not None:  # a stop asked before the run: nothing moves
            raise StationError(self._halt_reason)
        self._log.write("event", t=self.station.clock.now(), kind="preposition",
                        target=traj.q[0])
        start = traj.q[0]
        handles = []
        with self._cmd_lock:
            for j, a in enumerate(self.station.axes):
                if self._halt_reason is not None:
                    raise StationError(self._halt_reason)
                handles.append(a.stage.move_to(a.channel, float(start[j])))
        for a, h in zip(self.station.axes, handles, strict=True):
            try:
                h.wait()
            except MotionFault as e:
                raise MotionFault(f"{a.label} (pre-positioning): {e}") from e

    def _log_header(self, traj: ActuatorTrajectory) -> None:
        log = self._log
        log.write("header", format="microdex.runlog", version=1)
        log.write("config", station=self.station.describe(), period_s=self.period,
                  following_error_m=self.following_error, keepalive_s=self.keepalive,
                  watchdog_timeout_s=self.watchdog_timeout, preposition=self.preposition,
                  mode=self.mode)
        log.write("versions", versions=versions())
        log.write("calibration", calibration=describe_calibration(self.station.calibration))
        log.write("trajectory", n_samples=int(traj.t.size), t0=float(traj.t[0]),
                  t1=float(traj.t[-1]), axes=list(traj.labels), q_first=traj.q[0],
                  q_last=traj.q[-1])

    def _resume(self, plan: np.ndarray, measured: np.ndarray, k: int, late: float,
                keepalive_on: list[Stage], now: float) -> int:
        """After a stall of the loop (`late` s at tick k): the tick to resume from.

        The axes kept going towards their last targets (as far as their look-ahead, or
        until the keep-alive stopped them), so the schedule resumes at the tick of the plan,
        between k and where the clock now is, that lies nearest to the measured positions:
        racing through every missed tick would run the plan ahead of stopped axes, and
        holding it at k would leave it behind axes that went on. The manipulation is
        quasi-static, so the pause is harmless. A stall longer than the keep-alive has
        stopped the axes (what the keep-alive is for): it is re-armed before streaming on.
        """
        last = min(k + int(late / self.period) + 1, plan.shape[0] - 2)
        deviation = np.abs(plan[k:last + 1] - measured[None]).max(axis=1)
        resume = k + int(np.argmin(deviation))
        expired = late > self.keepalive
        if expired:
            for stage in keepalive_on:
                stage.set_keepalive(self.keepalive)
        self._log.write("event", t=now, kind="schedule_held", k=k, resume_k=resume,
                        held_s=late - (resume - k) * self.period,
                        keepalive_expired=expired and bool(keepalive_on))
        return resume

    def _run(self, traj: ActuatorTrajectory, release: Release) -> ExecutionResult:
        """The host-timed setpoint loop: arm the axes, play every tick of the schedule, land
        and settle; on any fault or signal (even one held since the log opened, raised by
        `release` once the header is written) `_wind_up` stops every axis first."""
        run = RunState(groups=self._groups(), c_start=self.station.clock.now())
        n_ticks = tick_count(traj.duration, self.period)
        done = threading.Event()
        watchdog = threading.Thread(target=self._watchdog, args=(done, n_ticks), daemon=True,
                                    name="microdex-watchdog")
        fault: str | None = None
        escaped: BaseException | None = None
        try:
            self._log_header(traj)  # still held: a log a signal ends opens with it
            release()
            self._arm(traj, run)
            self._heartbeat = time.perf_counter()
            watchdog.start()
            sched = self._schedule(traj, run, n_ticks)
            run.c0 = run.last_tick = self.station.clock.now()
            for _ in range(n_ticks):  # every pass plays tick k and moves k on by at least one
                if run.k >= n_ticks:
                    break
                self._tick(run, sched)
            self._land(run, sched)
        except _Halt as e:
            fault = str(e)
        except (KeyboardInterrupt, Exception) as e:  # Ctrl-C, a stop signal, any failure
            fault = describe_fault(e)
        except BaseException as e:  # SystemExit and the like: stop and log, then go on
            fault, escaped = describe_fault(e), e
        finally:
            result = self._wind_up(traj, run, fault, escaped, done, watchdog)
        return result

    def _arm(self, traj: ActuatorTrajectory, run: RunState) -> None:
        """Check every axis is ready, pre-position, note the speeds to restore and switch
        on the controllers' keep-alive (recorded in `run` as it goes, for `_wind_up`)."""
        clock, log = self.station.clock, self._log
        self._check_ready()
        log.write("event", t=clock.now(), kind="validated", message="trajectory validated")
        if self.preposition:
            self._preposition(traj)
        run.speeds0 = [a.stage.velocity(a.channel) for a in self.station.axes]
        for stage, _, _ in run.groups:
            if stage.set_keepalive(self.keepalive):
                run.keepalive_on.append(stage)
        log.write("event", t=clock.now(), kind="start",
                  keepalive=[s.name for s in run.keepalive_on])

    def _schedule(self, traj: ActuatorTrajectory, run: RunState, n_ticks: int) -> Schedule:
        """The plan sampled at every tick, its turning points and the axes' speed and
        acceleration limits (read from the stages)."""
        taus = np.minimum(traj.t[0] + self.period * np.arange(n_ticks + 1), traj.t[-1])
        plan = traj.at(taus)
        amax = np.array([a.stage.acceleration(a.channel) for a in self.station.axes])
        return Schedule(n_ticks=n_ticks, taus=taus, plan=plan, turn=turning_points(plan),
                         vmax=np.array(run.speeds0), amax=amax)

    def _tick(self, run: RunState, sched: Schedule) -> None:
        """One control period: wait for tick k, read and check every axis, send the next
        setpoint, read again half a period later; then move on to tick k + 1."""
        now = self._await_tick(run)
        measured = self._measure(run, sched, now)
        if self.on_progress is not None:
            self.on_progress(float(sched.taus[run.k]))
        self._send_setpoint(run, sched, measured, now)
        self.station.clock.sleep_until(run.c0 + (run.k + 0.5) * self.period)
        self._heartbeat = time.perf_counter()
        mid = self._exchange(run.groups, None)
        self._log.write("measured", t=self.station.clock.now(), k=run.k, half=True, q=mid)
        run.k += 1

    def _await_tick(self, run: RunState) -> float:
        """Sleep until tick k is due; count it late past half a period; beat the heart and
        call `on_tick`. Returns the tick's clock time."""
        clock = self.station.clock
        due = run.c0 + run.k * self.period
        clock.sleep_until(due)
        now = clock.now()
        if run.k:
            run.intervals.append(now - run.last_tick)
        run.last_tick = now
        late = now - due
        if late > 0.5 * self.period:
            run.late_ticks += 1
            self._log.write("event", t=now, kind="late_tick", k=run.k, late_s=late)
        self._heartbeat = time.perf_counter()
        if self.on_tick is not None:
            self.on_tick(run.k, now)
        return now

    def _measure(self, run: RunState, sched: Schedule, now: float) -> np.ndarray:
        """Read every axis; after a stall longer than a period resynchronise the schedule
        (`_resume`); MotionFault when an axis is farther than `following_error` from the
        plan. Returns the measured positions (6,)."""
        measured = self._exchange(run.groups, None)
        t_measured = self.station.clock.now()
        stalled = t_measured - (run.c0 + run.k * self.period)
        if stalled > self.period:
            resume = self._resume(sched.plan, measured, run.k, stalled, run.keepalive_on,
                                  t_measured)
            run.held += stalled - (resume - run.k) * self.period
            run.k = resume
            run.c0 = t_measured - run.k * self.period
            run.last_speed = None  # the axes' speed after a stall is not the last one sent
        self._log.write("measured", t=now, k=run.k, q=measured)
        if self.on_measured is not None:
            self.on_measured(now, measured.copy())
        err = measured - sched.plan[run.k]
        run.errors.append(err)
        worst = int(np.argmax(np.abs(err)))
        if abs(err[worst]) > self.following_error:
            ax = self.station.axes[worst]
            raise MotionFault(f"{ax.label}: following error {abs(err[worst]) * 1e6:.2f} "
                              f"µm exceeds {self.following_error * 1e6:.2f} µm at "
                              f"t = {sched.taus[run.k]:.4f} s")
        return measured

    def _send_setpoint(self, run: RunState, sched: Schedule, measured: np.ndarray,
                       now: float) -> None:
        """Send every axis the setpoint of tick k + 1: the plan's sample ("position") or
        the feed-forward target and speed limit (station.streaming.feedforward)."""
        k = run.k
        if self.mode == "feedforward":
            target, speed = feedforward(sched.plan, sched.turn, k, measured, self.period,
                                        sched.vmax, sched.amax, run.last_speed)
            run.last_speed = speed
        else:
            target, speed = sched.plan[k + 1], None
        self._command(run.groups, target, speed)
        self._log.write("command", t=now, k=k, tau=float(sched.taus[k + 1]), q=target,
                        v=speed, plan=sched.plan[k + 1])

    def _land(self, run: RunState, sched: Schedule) -> None:
        """After the last tick: land exactly on the plan's last sample, switch the
        keep-alive off and wait for the axes to settle."""
        run.k = sched.n_ticks
        if self.mode == "feedforward":
            self._command(run.groups, sched.plan[-1], sched.vmax)
        for stage in run.keepalive_on:
            stage.set_keepalive(None)
        run.keepalive_on.clear()
        final = self._settle(run.groups)
        self._log.write("measured", t=self.station.clock.now(), k=run.k, final=True, q=final)

    def _wind_up(self, traj: ActuatorTrajectory, run: RunState, fault: str | None,
                 escaped: BaseException | None, done: threading.Event,
                 watchdog: threading.Thread) -> ExecutionResult:
        """End the run, shielded from signals: on a fault stop every axis first, then
        switch the keep-alive off, restore the speeds, write the final record and raise
        (ExecutionFault, or what escaped); otherwise return the result."""
        clock, log = self.station.clock, self._log
        with shielded() as signals:  # later signals wait for the stop and the log
            if fault is None and signals is not None and signals.first is not None:
                fault = f"interrupted by {signal_name(signals.first)}"
            done.set()
            stop = None
            if fault is not None:
                self._record("event", t=clock.now(), kind="fault", message=fault)
                stop = self._halt(fault)
                if self._halt_reason and self._halt_reason != fault:
                    fault = f"{self._halt_reason} ({fault})"
            for stage in run.keepalive_on:
                with contextlib.suppress(StationError):
                    stage.set_keepalive(None)
            if run.speeds0:
                with contextlib.suppress(StationError):
                    for a, v in zip(self.station.axes, run.speeds0, strict=True):
                        a.stage.set_velocity(a.channel, v)
            if watchdog.is_alive():
                watchdog.join(timeout=1.0)
            result = self._result(traj, run.errors, run.intervals, run.k,
                                  clock.now() - run.c_start, fault, stop)
            result.extras["late_ticks"] = run.late_ticks
            result.extras["held_s"] = run.held
            result.extras["p99_period"] = (float(np.percentile(run.intervals, 99))
                                           if run.intervals else 0.0)
            self._record("final", t=clock.now(), error=fault, ticks=result.ticks,
                         achieved_period_s=result.achieved_period,
                         max_period_s=result.max_period, late_ticks=run.late_ticks,
                         held_s=run.held,
                         **final_fields(result, stop, [] if signals is None else signals.names()))
            if escaped is not None:
                raise escaped
            fault = with_log_failure(fault, log)
            if fault is not None:  # inside the shield: a held signal is this fault's
                raise ExecutionFault(fault, result)
        return result

    def _settle(self, groups: Groups) -> np.ndarray:
        """Wait for every axis to stop moving (StationError after `settle_timeout`), then
        read them: the final positions (6,)."""
        clock = self.station.clock
        deadline = clock.now() + self.settle_timeout
        # each wait is half a period: the deadline is passed within this many reads
        for _ in range(math.ceil(self.settle_timeout / (self.period / 2)) + 2):
            with self._cmd_lock:
                if self._halt_reason is not None:
                    raise _Halt(self._halt_reason)
                moving = any(r.status.moving for stage, chans, _ in groups
                             for r in stage.read(chans).values())
            if not moving:
                return self._exchange(groups, None)
            if clock.now() > deadline:
                break
            clock.sleep(self.period / 2)
        raise StationError(f"axes still moving {self.settle_timeout} s after the end")

    def _result(self, traj: ActuatorTrajectory, errors: list[np.ndarray],
                intervals: list[float], ticks: int, duration: float, fault: str | None,
                stop: StopRecord | None) -> ExecutionResult:
        e = np.array(errors) if errors else np.zeros((0, 6))
        tracking = tuple(
            AxisTracking(label, float(np.sqrt(np.mean(e[:, j] ** 2))) if len(e) else 0.0,
                         float(np.max(np.abs(e[:, j]))) if len(e) else 0.0)
            for j, label in enumerate(traj.labels))
        iv = np.array(intervals) if intervals else np.array([self.period])
        return ExecutionResult(status="fault" if fault else "completed", tracking=tracking,
                               ticks=ticks, duration=duration, period=self.period,
                               achieved_period=float(iv.mean()), max_period=float(iv.max()),
                               log_path=self.log_path, error=fault, stop=stop)
