"""The digital twin's camera: frames on the scene's camera clock, of the simulated state at
their exposure instant."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from microdex.model import Pose, Scene
from microdex.vision import (
    CameraModel,
    Frame,
    Optics,
    StationView,
    render,
    view_of_scene,
)
from microdex.vision.camera_clock import scene_camera


@dataclass(frozen=True, eq=False)
class TwinState:
    """The simulated state at one instant: object pose, fibre tips (3, 2), bases (3, 2)."""

    t: float
    pose: Pose
    tips: NDArray[np.float64]
    bases: NDArray[np.float64]

    def view(self, scene: Scene) -> StationView:
        """What a camera sees of this state: the object, the tips, the supports at the bases."""
        return view_of_scene(scene, self.pose, self.tips, self.bases, supports=True)


class States(Protocol):
    """Simulated states over time (a `sim.Trace`, or the twin's live states): times (N,),
    object poses (N, 3), tips and bases (N, 3, 2)."""

    @property
    def t(self) -> NDArray[np.float64]: ...
    @property
    def obj_pose(self) -> NDArray[np.float64]: ...
    @property
    def tip(self) -> NDArray[np.float64]: ...
    @property
    def base(self) -> NDArray[np.float64]: ...


def trace_state(trace: States, t: float) -> TwinState:
    """The trace's state at time `t`, linearly interpolated between its two samples around
    `t` (the first or last sample outside the trace's span)."""
    ts = trace.t
    j = int(np.searchsorted(ts, t, side="right"))
    i0, i1 = max(j - 1, 0), min(j, len(ts) - 1)
    dt = float(ts[i1] - ts[i0])
    lam = min(max((t - float(ts[i0])) / dt, 0.0), 1.0) if dt > 0 else 1.0

    def at(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray((1.0 - lam) * a[i0] + lam * a[i1], dtype=float)

    x, y, th = at(trace.obj_pose)
    return TwinState(float(t), Pose(float(x), float(y), float(th)), at(trace.tip),
                     at(trace.base))


class TwinCamera:
    """A synthetic camera on a clock: `snap(t)` is the newest frame delivered by run time
    `t`, exposed at `clock.exposure_at(t)` and showing the state at that instant.

    `state_at(t)` gives the simulated state at a run time, `now()` the run's newest time.
    """

    def __init__(self, scene: Scene, state_at: Callable[[float], TwinState],
                 now: Callable[[], float], model: CameraModel | None = None,
                 optics: Optics | None = None, seed: int | None = 0) -> None:
        self.scene = scene
        self.clock, default_model, default_optics = scene_camera(scene)
        self.model = model or default_model
        self.optics = optics or default_optics
        self._state_at = state_at
        self._now = now
        self._rng = np.random.default_rng(seed)

    def state(self, t: float | None = None) -> TwinState:
        """The state shown by the frame delivered by run time `t` (default: now)."""
        return self._state_at(self.clock.exposure_at(self._now() if t is None else t))

    def snap(self, t: float | None = None) -> Frame:
        """The newest frame delivered by run time `t` (s, default: now); its timestamp is
        its exposure instant on the run's clock."""
        state = self.state(t)
        image = render(state.view(self.scene), self.model, self.optics, self._rng)
        return Frame(image, state.t)
