"""The simulated stage, the default backend: a `BaseStage` over `SimController` physics."""

from __future__ import annotations

from collections.abc import Sequence

from microdex.model.parts import StageLimits
from microdex.station.base import BaseStage
from microdex.station.clock import Clock
from microdex.station.controller_physics import ChannelState, ControllerRefused, SimController
from microdex.station.errors import ConnectionLost, MotionFault, StationError
from microdex.station.interfaces import AxisStatus, Reading


def status_of(state: ChannelState) -> AxisStatus:
    """Backend-neutral status of a simulated channel."""
    fault = None
    if state.failed:
        fault = "movement failed (positioner stalled)"
    elif state.end_stop:
        fault = "end stop reached"
    return AxisStatus(moving=state.moving, referenced=state.referenced, fault=fault)


class SimStage(BaseStage):
    """Simulated closed-loop stage; pass a `SimController` to share physics or faults."""

    def __init__(self, controller: SimController | None = None, *,
                 channels: Sequence[int] | None = None, limits: StageLimits | None = None,
                 clock: Clock | None = None, seed: int = 0, referenced: bool = False,
                 name: str = "sim") -> None:
        if controller is None:
            n = max(channels) + 1 if channels else 6
            controller = SimController(n, limits=limits, clock=clock, seed=seed,
                                       referenced=referenced)
        self.controller = controller
        chans = channels if channels is not None else range(controller.n_channels)
        super().__init__(list(chans), limits=controller.limits, clock=controller.clock,
                         name=name)
        self._closed = False

    def _link(self) -> SimController:
        if self._closed:
            raise ConnectionLost(f"{self.name}: stage is closed")
        if not self.controller.link_ok():
            raise ConnectionLost(f"{self.name}: lost connection to the controller")
        self.controller.touch()
        return self.controller

    def _call(self, fn: object, *args: object) -> None:
        try:
            fn(*args)  # type: ignore[operator]
        except ControllerRefused as e:
            kind = MotionFault if e.kind == "failed" else StationError
            raise kind(f"{self.name}: {e}") from None

    def _raw_move(self, targets: dict[int, float]) -> None:
        ctrl = self._link()
        for axis, target in targets.items():
            self._call(ctrl.move_to, axis, target)

    def _raw_read(self, axes: list[int]) -> dict[int, Reading]:
        ctrl = self._link()
        out = {}
        for a in axes:
            st = ctrl.state(a)
            out[a] = Reading(st.position, status_of(st))
        return out

    def _raw_stop(self, axes: list[int]) -> None:
        ctrl = self._link()
        if sorted(axes) == list(range(ctrl.n_channels)):
            ctrl.stop_all()
        else:
            for a in axes:
                ctrl.stop(a)

    def _raw_set_velocity(self, axis: int, velocity: float) -> None:
        self._call(self._link().set_velocity, axis, velocity)

    def _raw_set_acceleration(self, axis: int, acceleration: float) -> None:
        self._call(self._link().set_acceleration, axis, acceleration)

    def _raw_reference(self, axis: int, backward: bool) -> None:
        self._call(self._link().reference, axis, backward)

    def _raw_keepalive(self, timeout: float | None) -> bool:
        self._link().set_keepalive(timeout)
        return True

    def close(self) -> None:
        """Detach from the controller; later calls raise ConnectionLost."""
        self._closed = True
