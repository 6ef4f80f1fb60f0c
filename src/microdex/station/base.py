"""Shared host-side part of every stage backend: checks, soft limits, move handles."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from microdex.model.parts import StageLimits
from microdex.station.clock import Clock, RealClock
from microdex.station.errors import LimitViolation, MotionFault, StationError
from microdex.station.interfaces import AxisStatus, Reading

POLL_INTERVAL = 2e-3
"""First status polling period of `MoveHandle.wait` (s); it grows 1.25× per poll."""
POLL_INTERVAL_MAX = 20e-3
"""Longest status polling period of `MoveHandle.wait` (s)."""
MIN_VELOCITY = 1e-7
"""Slowest speed limit (m/s, 0.1 µm/s) a stage accepts: SmarAct controllers read a speed
that rounds to 0 of their unit as "no limit", and slower moves would outlast any deadline."""
WAIT_MAX = 600.0
"""Longest default deadline (s) of `StageMove.wait`; pass a timeout to wait longer."""


class StageMove:
    """Handle of a move (or a reference search) on one axis of a stage."""

    def __init__(self, stage: BaseStage, axis: int, target: float, kind: str = "move",
                 expected: float = 1.0) -> None:
        self.stage = stage
        self.axis = axis
        self.target = target
        self.kind = kind
        self._expected = expected

    def done(self) -> bool:
        """True once the axis no longer moves."""
        return not self.stage.status(self.axis).moving

    def wait(self, timeout: float | None = None) -> float:
        """Wait until the axis is still; return its position (m) or raise StationError."""
        clock = self.stage.clock
        limit = timeout if timeout is not None else min(2.0 * self._expected + 1.0, WAIT_MAX)
        deadline = clock.now() + limit
        max_polls = int(limit / POLL_INTERVAL) + 10
        interval = POLL_INTERVAL
        for _ in range(max_polls):
            reading = self.stage.read([self.axis])[self.axis]
            st = reading.status
            where = f"{self.stage.name} channel {self.axis}"
            if st.fault:
                raise MotionFault(f"{where}: {st.fault} at {reading.position * 1e3:.6f} mm")
            if not st.moving:
                if self.kind == "reference":
                    if not st.referenced:
                        raise MotionFault(f"{where}: reference mark not found")
                    return reading.position
                tol = self.stage.tolerance
                if abs(reading.position - self.target) > tol:
                    raise MotionFault(
                        f"{where}: stopped at {reading.position * 1e3:.6f} mm, "
                        f"{abs(reading.position - self.target) * 1e6:.2f} µm from target "
                        f"{self.target * 1e3:.6f} mm (tolerance {tol * 1e6:.2f} µm)")
                return reading.position
            if clock.now() > deadline:
                break
            clock.sleep(interval)
            interval = min(interval * 1.25, POLL_INTERVAL_MAX)
        raise StationError(f"{self.stage.name} channel {self.axis}: {self.kind} not finished "
                           f"after {limit:.3g} s")


class BaseStage:
    """Soft limits, argument checks and batching shared by the simulated stage and drivers.

    Subclasses implement the `_raw_*` methods in SI units; every public entry point
    validates first, so a refused move never starts any motion. `VELOCITY_UNIT` is the
    controller's speed unit (m/s); a speed that rounds to 0 of it is refused.
    """

    VELOCITY_UNIT = 0.0

    def __init__(self, channels: Sequence[int], *, limits: StageLimits | None = None,
                 clock: Clock | None = None, name: str = "stage") -> None:
        self.name = name
        self.limits = limits or StageLimits()
        self.clock: Clock = clock or RealClock()
        self._axes = tuple(int(c) for c in channels)
        half = self.limits.travel / 2
        self._soft = {c: (-half, half) for c in self._axes}
        self._vel = {c: self.limits.velocity for c in self._axes}
        self._acc = {c: self.limits.acceleration for c in self._axes}
        self._targets: dict[int, float] = {}

    # -- properties ---------------------------------------------------------------
    @property
    def axes(self) -> tuple[int, ...]:
        """Channel numbers this stage drives."""
        return self._axes

    @property
    def tolerance(self) -> float:
        """How close (m) a finished move must be to its target: 5 sigma of the positioning
        error."""
        return max(5 * self.limits.sigma, 10e-9)

    def _check_axis(self, axis: int) -> int:
        if axis not in self._soft:
            raise StationError(f"{self.name}: no channel {axis!r} (channels {list(self._axes)})")
        return axis

    def _check_target(self, axis: int, position: float) -> float:
        self._check_axis(axis)
        if not math.isfinite(position):
            raise LimitViolation(f"{self.name} channel {axis}: target {position!r} is not finite")
        lo, hi = self._soft[axis]
        if not lo <= position <= hi:
            raise LimitViolation(
                f"{self.name} channel {axis}: target {position * 1e3:.6f} mm outside soft limits "
                f"[{lo * 1e3:.6f}, {hi * 1e3:.6f}] mm")
        return float(position)

    def _expected_time(self, axis: int, distance: float) -> float:
        v, a = self._vel[axis], self._acc[axis]
        return abs(distance) / v + v / a

    # -- motion ---------------------------------------------------------------------
    def move_to(self, axis: int, position: float) -> StageMove:
        """Start an absolute move (m); refused before motion beyond the soft limits."""
        target = self._check_target(axis, position)
        start = self._targets.get(axis)
        distance = self.limits.travel if start is None else target - start
        self._raw_move({axis: target})
        self._targets[axis] = target
        return StageMove(self, axis, target, expected=self._expected_time(axis, distance))

    def move_by(self, axis: int, delta: float) -> StageMove:
        """Start a relative move (m) from the current target (or position when idle)."""
        self._check_axis(axis)
        base = self._targets.get(axis)
        if base is None:
            base = self.position(axis)
        return self.move_to(axis, base + delta)

    def move_many(self, targets: Mapping[int, float]) -> None:
        """Start absolute moves on several axes; all are checked before any starts."""
        checked = {a: self._check_target(a, p) for a, p in targets.items()}
        self._raw_move(checked)
        self._targets.update(checked)

    def read_and_move(self, targets: Mapping[int, float], axes: Sequence[int],
                      velocities: Mapping[int, float] | None = None) -> dict[int, Reading]:
        """Read `axes`, then set `velocities` (m/s) and start `targets`, all checked first.

        Backends pipeline this into one round trip: the executor's control tick.
        """
        checked = {a: self._check_target(a, p) for a, p in targets.items()}
        speeds = {a: self._check_velocity(a, v) for a, v in (velocities or {}).items()}
        for a in axes:
            self._check_axis(a)
        readings = self._raw_read_and_move(checked, list(axes), speeds)
        self._targets.update(checked)
        self._vel.update(speeds)
        return readings

    def _raw_read_and_move(self, targets: dict[int, float], axes: list[int],
                           velocities: dict[int, float]) -> dict[int, Reading]:
        readings = self._raw_read(axes)
        for a, v in velocities.items():
            self._raw_set_velocity(a, v)
        if targets:
            self._raw_move(targets)
        return readings

    def position(self, axis: int) -> float:
        """Measured position (m)."""
        return self.read([axis])[axis].position

    def status(self, axis: int) -> AxisStatus:
        """Moving / referenced / fault state of one axis."""
        return self.read([axis])[axis].status

    def read(self, axes: Sequence[int]) -> dict[int, Reading]:
        """Positions and statuses of several axes."""
        return self._raw_read([self._check_axis(a) for a in axes])

    def stop(self, axis: int) -> None:
        """Halt one axis where it is."""
        self._raw_stop([self._check_axis(axis)])
        self._targets.pop(axis, None)

    def stop_all(self) -> None:
        """Halt every axis of this stage."""
        self._raw_stop(list(self._axes))
        self._targets.clear()

    # -- settings -------------------------------------------------------------------
    @property
    def min_velocity(self) -> float:
        """Slowest speed limit (m/s) accepted: `MIN_VELOCITY`, or half the controller's
        speed unit if coarser (a smaller speed would round to 0, "no limit")."""
        return max(MIN_VELOCITY, self.VELOCITY_UNIT / 2)

    def _check_velocity(self, axis: int, velocity: float) -> float:
        self._check_axis(axis)
        low, top = self.min_velocity, self.limits.velocity
        if not (math.isfinite(velocity) and low <= velocity <= top * (1 + 1e-12)
                and (not self.VELOCITY_UNIT or round(velocity / self.VELOCITY_UNIT) >= 1)):
            raise LimitViolation(f"{self.name} channel {axis}: velocity {velocity!r} m/s not in "
                                 f"[{low:g}, {top:g}] m/s")
        return float(velocity)

    def set_velocity(self, axis: int, velocity: float) -> None:
        """Closed-loop speed limit (m/s), at most the stage's `limits.velocity`."""
        v = self._check_velocity(axis, velocity)
        self._raw_set_velocity(axis, v)
        self._vel[axis] = v

    def velocity(self, axis: int) -> float:
        """Closed-loop speed limit (m/s)."""
        return self._vel[self._check_axis(axis)]

    def set_acceleration(self, axis: int, acceleration: float) -> None:
        """Closed-loop acceleration limit (m/s²), at most `limits.acceleration`."""
        self._check_axis(axis)
        if not 0 < acceleration <= self.limits.acceleration:
            raise LimitViolation(f"{self.name} channel {axis}: acceleration {acceleration!r} "
                                 f"m/s² not in (0, {self.limits.acceleration}] m/s²")
        self._raw_set_acceleration(axis, acceleration)
        self._acc[axis] = float(acceleration)

    def acceleration(self, axis: int) -> float:
        """Closed-loop acceleration limit (m/s²)."""
        return self._acc[self._check_axis(axis)]

    def travel_range(self, axis: int) -> tuple[float, float]:
        """Referenced positions (m) reachable: ±travel/2 around the reference mark."""
        self._check_axis(axis)
        half = self.limits.travel / 2
        return (-half, half)

    def set_soft_limits(self, axis: int, low: float, high: float) -> None:
        """Host-side window (m) inside the travel; moves outside it are refused."""
        lo_t, hi_t = self.travel_range(axis)
        if not (math.isfinite(low) and math.isfinite(high) and lo_t <= low < high <= hi_t):
            raise LimitViolation(f"{self.name} channel {axis}: soft limits [{low!r}, {high!r}] m "
                                 f"must be increasing and inside the travel [{lo_t}, {hi_t}] m")
        self._soft[axis] = (float(low), float(high))

    def soft_limits(self, axis: int) -> tuple[float, float]:
        """Host-side position window (m)."""
        return self._soft[self._check_axis(axis)]

    def reference(self, axis: int, backward: bool = False) -> StageMove:
        """Start the reference-mark search, first towards negative positions when
        `backward`; the position becomes 0 at the mark."""
        self._check_axis(axis)
        self._raw_reference(axis, backward)
        self._targets.pop(axis, None)
        return StageMove(self, axis, 0.0, kind="reference",
                         expected=self._expected_time(axis, self.limits.travel))

    def is_referenced(self, axis: int) -> bool:
        """True once the axis knows its physical position."""
        return self.status(axis).referenced

    def set_keepalive(self, timeout: float | None) -> bool:
        """Arm the controller keep-alive (s; None or 0: off, a positive one at least the
        controller's unit, so that it never rounds to off); False when this backend has
        none."""
        return self._raw_keepalive(timeout)

    def close(self) -> None:
        """Release the link (nothing to do by default)."""

    def __enter__(self) -> BaseStage:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- backend hooks ------------------------------------------------------------
    def _raw_move(self, targets: dict[int, float]) -> None:
        raise NotImplementedError

    def _raw_read(self, axes: list[int]) -> dict[int, Reading]:
        raise NotImplementedError

    def _raw_stop(self, axes: list[int]) -> None:
        raise NotImplementedError

    def _raw_set_velocity(self, axis: int, velocity: float) -> None:
        raise NotImplementedError

    def _raw_set_acceleration(self, axis: int, acceleration: float) -> None:
        raise NotImplementedError

    def _raw_reference(self, axis: int, backward: bool) -> None:
        raise NotImplementedError

    def _raw_keepalive(self, timeout: float | None) -> bool:
        return False
