"""Physics of a simulated multi-channel closed-loop piezo controller (SmarAct-like).

Motion is evaluated lazily and analytically at the clock's current time, so a manual
clock makes every run exact and repeatable, whatever threads ask the questions.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from microdex.errors import checked_seed
from microdex.model.parts import StageLimits
from microdex.station.clock import Clock, RealClock
from microdex.station.faults import Fault
from microdex.station.profile import ProfileSegment, evaluate, plan_profile

UNLIMITED_VELOCITY = 0.1
"""Speed (m/s) used when a protocol switches speed control off (value 0)."""
UNLIMITED_ACCELERATION = 10.0
"""Acceleration (m/s²) used when a protocol switches acceleration control off."""


class ControllerRefused(Exception):
    """A command the simulated controller refuses; `kind` says why."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True)
class ChannelState:
    """What a controller knows about one channel at one instant (sensor frame, m)."""

    position: float
    target: float
    moving: bool
    referencing: bool
    referenced: bool
    end_stop: bool
    failed: bool
    holding: bool


@dataclass
class _Channel:
    vel: float
    acc: float
    rest: float  # physical rest position of the current profile (m)
    sensor_offset: float
    referenced: bool
    segments: tuple[ProfileSegment, ...] = ()
    t_end: float = 0.0
    t_settled: float = 0.0
    motion_end: float = 0.0
    target: float = 0.0
    e_target: float = 0.0
    e_at: float = math.nan  # target at which e_target was drawn
    e0: float = 0.0
    t_cmd: float = 0.0
    ref_pending: bool = False
    end_pending: bool = False
    stalled: bool = False
    failed: bool = False
    holding: bool = False
    stall_at: float | None = None
    stall_reported: bool = True
    history: list[tuple[float, str]] = field(default_factory=list)


class SimController:
    """N channels of closed-loop positioners with hard ends, noise, referencing and faults.

    Positions are in metres in the sensor frame (0 at the reference mark once referenced);
    the physical travel is ±travel/2 around the mark. Each move follows a time-optimal
    trapezoid under the channel's speed and acceleration, then settles on the target with
    a seeded positioning error (σ = `limits.sigma`, a quarter of the repeatability,
    correlated over `error_length` of travel) and a `quantum` sensor.
    A stop halts a channel at once (stick-slip piezo drives have no coasting).
    """

    def __init__(self, n_channels: int = 6, *, limits: StageLimits | None = None,
                 clock: Clock | None = None, seed: int = 0, referenced: bool = False,
                 quantum: float = 1e-9, settle_tau: float = 0.5e-3,
                 settle_time: float = 2e-3, error_length: float = 100e-6) -> None:
        self.limits = limits or StageLimits()
        self.clock: Clock = clock or RealClock()
        self.quantum = quantum
        self.settle_tau = settle_tau
        self.settle_time = settle_time
        self.error_length = error_length
        self._rng = np.random.default_rng(checked_seed(seed))
        self._lock = threading.RLock()
        half = self.limits.travel / 2
        self.physical_range = (-half, half)
        now = self.clock.now()
        self._channels: list[_Channel] = []
        for _ in range(n_channels):
            if referenced:
                phys, offset = 0.0, 0.0
            else:
                phys = float(self._rng.uniform(-1e-3, 1e-3))
                offset = float(self._rng.uniform(-5e-3, 5e-3))
            self._channels.append(_Channel(
                vel=self.limits.velocity, acc=self.limits.acceleration, rest=phys,
                sensor_offset=offset, referenced=referenced, t_end=now, t_settled=now,
                motion_end=now, target=phys + offset, t_cmd=now))
        self._keepalive: float | None = None
        self._last_cmd = now
        self._link_lost_at: float | None = None
        self._fail_moves: list[Fault] = []
        self.events: list[tuple[float, str]] = []

    # -- bookkeeping ------------------------------------------------------------------
    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return len(self._channels)

    def _ch(self, ch: int) -> _Channel:
        if not 0 <= ch < len(self._channels):
            raise ControllerRefused("channel", f"invalid channel index {ch}")
        return self._channels[ch]

    def _repeatability_error(self, c: _Channel, target: float) -> float:
        """Settling error at a new target: σ = `limits.sigma`, correlated along the travel.

        The error is a stationary Ornstein-Uhlenbeck process in the target position with
        correlation length `error_length`: targets far apart get independent errors (the
        repeatability of point-to-point moves), while the set-points of a streamed path,
        micrometres apart, share nearly the same error instead of jittering.
        """
        sigma = self.limits.sigma
        rho = 0.0 if math.isnan(c.e_at) else math.exp(-abs(target - c.e_at) / self.error_length)
        c.e_at = target
        return rho * c.e_target + math.sqrt(1 - rho * rho) * float(self._rng.normal(0.0, sigma))

    def _offset(self, c: _Channel, t: float) -> float:
        dt = max(t - c.t_cmd, 0.0)
        return c.e_target + (c.e0 - c.e_target) * math.exp(-dt / self.settle_tau)

    def _physical(self, c: _Channel, t: float) -> tuple[float, float]:
        p, v = evaluate(c.segments, c.rest, t)
        return p + self._offset(c, t), v

    def _finish_reference(self, c: _Channel, t: float) -> None:
        if c.ref_pending and not c.stalled and t >= c.t_end:
            c.ref_pending = False
            c.referenced = True
            c.sensor_offset = 0.0
            c.target = 0.0

    def _freeze(self, c: _Channel, t: float, why: str) -> None:
        self._finish_reference(c, t)
        if t < c.t_settled:
            p, _ = evaluate(c.segments, c.rest, t)
            off = self._offset(c, t)
            c.segments, c.rest = (), p
            c.e0 = c.e_target = off
            c.t_cmd = t
            c.t_end = c.t_settled = t
            c.motion_end = min(c.motion_end, t)
            c.ref_pending = False
            c.end_pending = False
            c.holding = False
        c.history.append((t, why))

    def _advance(self, now: float) -> None:
        """Apply, in time order, the events due by `now` (stall onsets, keep-alive expiry)."""
        for _ in range(4 * len(self._channels) + 4):
            due: list[tuple[float, str, int]] = []
            if self._keepalive is not None and now > self._last_cmd + self._keepalive:
                due.append((self._last_cmd + self._keepalive, "keepalive", -1))
            for i, c in enumerate(self._channels):
                if c.stall_at is not None and c.stall_at <= now:
                    due.append((c.stall_at, "stall", i))
            if not due:
                break
            t, kind, i = min(due)
            if kind == "keepalive":
                self._keepalive = None
                self.events.append((t, "keep-alive expired: all channels stopped"))
                for c in self._channels:
                    self._freeze(c, t, "keepalive")
            else:
                c = self._channels[i]
                c.stall_at = None
                self._freeze(c, t, "stall")
                c.stalled = True
                c.failed = c.stall_reported
                c.holding = not c.failed  # a silent stall keeps "targeting"
                self.events.append((t, f"channel {i} stalled"))
        for c in self._channels:
            self._finish_reference(c, now)

    def _command(self) -> float:
        now = self.clock.now()
        self._advance(now)
        self._last_cmd = now
        return now

    # -- link -----------------------------------------------------------------------------
    def link_ok(self) -> bool:
        """False once an injected disconnect is due."""
        with self._lock:
            return self._link_lost_at is None or self.clock.now() < self._link_lost_at

    def touch(self) -> None:
        """A command arrived: it resets the keep-alive timer."""
        with self._lock:
            self._command()

    def set_keepalive(self, timeout: float | None) -> None:
        """Stop all channels if no command arrives for `timeout` s (None or 0: off)."""
        with self._lock:
            self._command()
            self._keepalive = timeout if timeout else None

    # -- faults -----------------------------------------------------------------------------
    def inject(self, fault: Fault) -> None:
        """Schedule a fault (see `Fault`)."""
        with self._lock:
            if fault.kind == "stall":
                assert fault.channel is not None
                c = self._ch(fault.channel)
                c.stall_at = fault.at
                c.stall_reported = fault.reported
            elif fault.kind == "disconnect":
                self._link_lost_at = fault.at
            else:
                self._fail_moves.append(fault)

    # -- motion -----------------------------------------------------------------------------
    def move_to(self, ch: int, target: float) -> None:
        """Closed-loop absolute move to `target` (sensor frame, m)."""
        with self._lock:
            now = self._command()
            c = self._ch(ch)
            for f in self._fail_moves:
                if now >= f.at and f.channel in (None, ch):
                    raise ControllerRefused("failed", f"movement failed on channel {ch}")
            if not math.isfinite(target):
                raise ControllerRefused("parameter", f"target {target!r} is not finite")
            c.target = target
            c.holding = True  # trying to reach (or hold) the target
            if c.stalled:
                return
            c.failed = False
            phys = target - c.sensor_offset
            lo, hi = self.physical_range
            c.end_pending = not lo <= phys <= hi
            phys = min(max(phys, lo), hi)
            p, v = evaluate(c.segments, c.rest, now)
            c.segments = plan_profile(now, p, v, phys, c.vel, c.acc)
            c.rest = phys
            c.t_end = c.segments[-1].t1 if c.segments else now
            c.e0 = self._offset(c, now)
            c.e_target = self._repeatability_error(c, target)
            c.t_cmd = now
            c.t_settled = c.t_end + self.settle_time
            c.motion_end = c.t_end
            c.ref_pending = False

    def follow(self, ch: int, times: Sequence[float], targets: Sequence[float]) -> None:
        """Streamed motion: reach each of `targets` (sensor frame, m) at `times` (s,
        ascending), at constant speed in between (a trajectory stream's linear
        interpolation), and rest at the last one. Appends to the points still to play; a
        point already due is reached 1 µs after the one before."""
        with self._lock:
            now = self._command()
            c = self._ch(ch)
            lo, hi = self.physical_range
            phys = [x - c.sensor_offset for x in targets]
            if not all(math.isfinite(p) and lo <= p <= hi for p in phys):
                raise ControllerRefused("range", f"streamed target outside channel {ch}'s travel")
            c.target = float(targets[-1])
            c.holding = True
            if c.stalled:
                return
            kept = tuple(s for s in c.segments if s.t1 > now)
            if kept and c.t_end < times[0]:  # streamed points still to play: append
                t_prev, p_prev = c.t_end, c.rest
            else:  # from where the channel is now (ending any move under way)
                kept, t_prev, p_prev = (), now, evaluate(c.segments, c.rest, now)[0]
            pieces = []
            for t_given, p in zip(times, phys, strict=True):
                t = max(t_given, t_prev + 1e-6)  # a point already due: as soon as possible
                speed = (p - p_prev) / (t - t_prev)
                pieces.append(ProfileSegment(t_prev, p_prev, speed, 0.0, t - t_prev))
                t_prev, p_prev = t, p
            c.segments = kept + tuple(pieces)
            c.rest = p_prev
            c.failed = c.ref_pending = c.end_pending = False
            c.t_end = c.motion_end = t_prev
            c.t_settled = t_prev + self.settle_time
            c.e0 = self._offset(c, now)
            c.e_target = self._repeatability_error(c, c.target)
            c.t_cmd = now

    def reference(self, ch: int, backward: bool = False) -> None:
        """Drive to the reference mark; there the position becomes 0 (auto-zero).

        The mark is found from either side; the search's start direction is recorded in
        `events` ("channel 2: reference search backward")."""
        with self._lock:
            now = self._command()
            c = self._ch(ch)
            self.events.append(
                (now, f"channel {ch}: reference search {'backward' if backward else 'forward'}"))
            if c.stalled:
                c.ref_pending = True
                return
            p, v = evaluate(c.segments, c.rest, now)
            c.segments = plan_profile(now, p, v, 0.0, c.vel, c.acc)
            c.rest = 0.0
            c.t_end = c.segments[-1].t1 if c.segments else now
            c.e0 = self._offset(c, now)
            c.e_target = float(self._rng.normal(0.0, self.limits.sigma))
            c.e_at = 0.0
            c.t_cmd = now
            c.t_settled = c.t_end + self.settle_time
            c.motion_end = c.t_end
            c.ref_pending = True
            c.end_pending = False
            c.holding = False
            self._finish_reference(c, now)

    def stop(self, ch: int) -> None:
        """Halt one channel at once."""
        with self._lock:
            now = self._command()
            c = self._ch(ch)
            self._freeze(c, now, "stop")
            c.holding = False

    def stop_all(self) -> None:
        """Halt every channel at once."""
        with self._lock:
            now = self._command()
            for c in self._channels:
                self._freeze(c, now, "stop")
                c.holding = False

    def set_velocity(self, ch: int, velocity: float) -> None:
        """Speed limit (m/s) for later moves; 0 switches speed control off."""
        with self._lock:
            self._command()
            if not velocity >= 0 or not math.isfinite(velocity):
                raise ControllerRefused("parameter", f"velocity {velocity!r} out of range")
            self._ch(ch).vel = velocity or UNLIMITED_VELOCITY

    def set_acceleration(self, ch: int, acceleration: float) -> None:
        """Acceleration limit (m/s²) for later moves; 0 switches it off."""
        with self._lock:
            self._command()
            if not acceleration >= 0 or not math.isfinite(acceleration):
                raise ControllerRefused("parameter", f"acceleration {acceleration!r} out of range")
            self._ch(ch).acc = acceleration or UNLIMITED_ACCELERATION

    def velocity(self, ch: int) -> float:
        """Speed limit (m/s)."""
        with self._lock:
            return self._ch(ch).vel

    def acceleration(self, ch: int) -> float:
        """Acceleration limit (m/s²)."""
        with self._lock:
            return self._ch(ch).acc

    # -- state ------------------------------------------------------------------------------
    def state(self, ch: int) -> ChannelState:
        """Sensor reading and status flags of one channel now."""
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            c = self._ch(ch)
            phys, _ = self._physical(c, now)
            q = self.quantum
            pos = round((phys + c.sensor_offset) / q) * q
            # A reported stall is a failure (not moving); a silent one keeps "targeting".
            moving = (now < c.t_settled and not c.stalled) or (
                c.stalled and not c.failed and c.holding)
            end_stop = c.end_pending and now >= c.t_end
            return ChannelState(position=pos, target=c.target, moving=moving,
                                referencing=c.ref_pending and moving,
                                referenced=c.referenced, end_stop=end_stop, failed=c.failed,
                                holding=c.holding and not moving and not end_stop
                                and not c.failed)

    def position(self, ch: int) -> float:
        """Sensor reading (m), quantised."""
        return self.state(ch).position

    def physical_position(self, ch: int) -> float:
        """True position now in the physical frame (m, 0 at the reference mark), for tests."""
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            return self._physical(self._ch(ch), now)[0]

    def physical_velocity(self, ch: int) -> float:
        """True velocity now (m/s), for tests."""
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            return self._physical(self._ch(ch), now)[1]

    def motion_end_time(self, ch: int) -> float:
        """When the current (or last) motion of channel `ch` ends, stops included (s)."""
        with self._lock:
            self._advance(self.clock.now())
            return self._ch(ch).motion_end

    def history(self, ch: int) -> list[tuple[float, str]]:
        """Freeze events (stop, stall, keep-alive) of a channel, up to now."""
        with self._lock:
            self._advance(self.clock.now())
            return list(self._ch(ch).history)
