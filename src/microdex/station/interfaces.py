"""Stage and camera interfaces of a station (SI units: m, m/s, m/s², s)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from microdex.model.parts import StageLimits
from microdex.station.clock import Clock


@dataclass(frozen=True)
class AxisStatus:
    """State of one axis: moving, referenced, and a fault message when it failed."""

    moving: bool
    referenced: bool
    fault: str | None = None
    raw: int | None = None


@dataclass(frozen=True)
class Reading:
    """Position (m) and status of one axis read at one instant."""

    position: float
    status: AxisStatus


@runtime_checkable
class MoveHandle(Protocol):
    """A move in progress; `wait` returns the final position or raises StationError."""

    axis: int
    target: float

    def wait(self, timeout: float | None = None) -> float:
        """Block until the move ends; return the measured position (m)."""
        ...

    def done(self) -> bool:
        """True once the axis no longer moves."""
        ...


@runtime_checkable
class Stage(Protocol):
    """A multi-axis closed-loop positioning controller; axes are channel numbers."""

    name: str
    limits: StageLimits
    clock: Clock

    @property
    def axes(self) -> tuple[int, ...]:
        """Channel numbers this stage drives."""
        ...

    @property
    def min_velocity(self) -> float:
        """Slowest speed limit (m/s) `set_velocity` accepts."""
        ...

    def move_to(self, axis: int, position: float) -> MoveHandle:
        """Start an absolute move (m); refused before motion beyond the soft limits."""
        ...

    def move_by(self, axis: int, delta: float) -> MoveHandle:
        """Start a relative move (m) from the current target."""
        ...

    def move_many(self, targets: Mapping[int, float]) -> None:
        """Start absolute moves on several axes at once (all checked before any moves)."""
        ...

    def read_and_move(self, targets: Mapping[int, float], axes: Sequence[int],
                      velocities: Mapping[int, float] | None = None) -> dict[int, Reading]:
        """Read `axes`, then set `velocities` and start `targets`, in one round trip."""
        ...

    def position(self, axis: int) -> float:
        """Measured position (m)."""
        ...

    def status(self, axis: int) -> AxisStatus:
        """Moving / referenced / fault state of one axis."""
        ...

    def read(self, axes: Sequence[int]) -> dict[int, Reading]:
        """Positions and statuses of several axes."""
        ...

    def stop(self, axis: int) -> None:
        """Halt one axis where it is."""
        ...

    def stop_all(self) -> None:
        """Halt every axis of this stage."""
        ...

    def set_velocity(self, axis: int, velocity: float) -> None:
        """Closed-loop speed limit (m/s)."""
        ...

    def velocity(self, axis: int) -> float:
        """Closed-loop speed limit (m/s)."""
        ...

    def set_acceleration(self, axis: int, acceleration: float) -> None:
        """Closed-loop acceleration limit (m/s²)."""
        ...

    def acceleration(self, axis: int) -> float:
        """Closed-loop acceleration limit (m/s²)."""
        ...

    def set_soft_limits(self, axis: int, low: float, high: float) -> None:
        """Host-side position window (m); moves outside it are refused."""
        ...

    def soft_limits(self, axis: int) -> tuple[float, float]:
        """Host-side position window (m)."""
        ...

    def travel_range(self, axis: int) -> tuple[float, float]:
        """Positions (m) the stage can reach once referenced."""
        ...

    def reference(self, axis: int, backward: bool = False) -> MoveHandle:
        """Start the search of the reference mark (first towards negative positions when
        `backward`); the position becomes 0 there."""
        ...

    def is_referenced(self, axis: int) -> bool:
        """True once the axis knows its physical position."""
        ...

    def set_keepalive(self, timeout: float | None) -> bool:
        """Arm the controller's keep-alive (stop all when silent `timeout` s); False if absent."""
        ...

    def close(self) -> None:
        """Release the link."""
        ...


@runtime_checkable
class SupportsSnap(Protocol):
    """What the station needs of a camera (see `microdex.vision`): `snap() -> Frame`."""

    def snap(self) -> Any:
        """Take one frame."""
        ...
