"""A digital twin: a plan executed on the simulated station moves a simulated object.

The executor streams the plan to the simulated stages; every measured tick is mapped back
to the work frame (through the calibration) and the quasi-static simulator is run on those
*measured* bases, never on the plan's intended object pose. The twin's camera (`camera()`)
shows the fibres at their simulated tips and the object at its simulated pose as the
scene's `[camera]` would: frames exposed at its rate, delivered its latency later, with its
noise, blur and magnification.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.sim import Trace, simulate_plan
from microdex.sim.simulate import GrowingRun
from microdex.station.errors import StationError
from microdex.station.executor import Executor
from microdex.station.results import ExecutionResult
from microdex.station.station import Station

if TYPE_CHECKING:
    from microdex.station.twin_camera import TwinCamera, TwinState
    from microdex.vision import CameraModel, Optics


@dataclass(frozen=True)
class LiveStates:
    """The simulated object under the measured ticks so far: times (N,), poses (N, 3),
    tips and bases (N, 3, 2), as in a `Trace`."""

    t: np.ndarray
    obj_pose: np.ndarray
    tip: np.ndarray
    base: np.ndarray


@dataclass(frozen=True)
class TwinRun:
    """The execution on the stages and the simulated object under the measured bases."""

    execution: ExecutionResult
    trace: Trace


class DigitalTwin:
    """Couples a simulated station to the simulator; `view()` feeds a synthetic camera.

    `scene` is the simulated world: the plan's own scene, or another one (a typical rather
    than worst-case adhesion, say) to see how the plan fares in it. `refresh` is how many
    measured ticks pass between two updates of the live object state; 0 turns live updates
    off. The live state is one simulation grown with the ticks (`sim.GrowingRun`: an update
    simulates only the ticks since the last one), the states that `simulate` of all the
    ticks goes through.
    """

    def __init__(self, scene: Scene, station: Station, refresh: int = 25) -> None:
        self.scene = scene
        self.station = station
        self.refresh = refresh
        self._t: list[float] = []
        self._q: list[np.ndarray] = []
        self._t0: float | None = None
        self._plan_t0 = 0.0
        self._lock = threading.Lock()
        self._live: Trace | LiveStates | None = None
        self._truth = GrowingRun(scene)
        self._grown = 0  # measured ticks simulated by `_truth`
        self._growing = threading.Lock()  # `_truth` is grown by one thread at a time
        self._phases: list[Any] = []
        self._busy = threading.Event()

    def on_measured(self, t: float, q: np.ndarray) -> None:
        """Executor hook: record one tick of the six measured actuator positions."""
        with self._lock:
            if self._t0 is None:
                self._t0 = t
            self._append(self._plan_t0 + t - self._t0, q)
            due = self.refresh > 0 and len(self._t) % self.refresh == 0
        if due and not self._busy.is_set():
            # off the control thread: a re-simulation must never delay a tick
            self._busy.set()
            threading.Thread(target=self._refresh, daemon=True, name="microdex-twin").start()

    def record(self, t: float, q: np.ndarray) -> None:
        """Record the six measured actuator positions `q` at plan time `t` (s)."""
        with self._lock:
            self._append(t, q)

    def _append(self, t: float, q: np.ndarray) -> None:  # under the lock
        self._t.append(float(t))
        self._q.append(np.array(q, dtype=float))

    def _refresh(self) -> None:
        try:
            live = self.live_states()
            if live is not None:
                self._adopt(live)
        finally:
            self._busy.clear()

    def live_states(self) -> LiveStates | None:
        """The simulated states under the ticks measured so far (None before two ticks),
        the growing simulation first extended by the ticks since its last update."""
        with self._growing:
            t, base = self.measured_bases(since=self._grown)  # the ticks not simulated yet
            if self._grown + len(t) < 2:
                return None
            if len(t):
                self._truth.extend(t, base)
                self._grown += len(t)
            rec = self._truth.record
            return LiveStates(np.asarray(rec.t), rec.pose, rec.tip, rec.bases)

    def _adopt(self, trace: Trace | LiveStates) -> Trace | LiveStates:
        """Make `trace` the live one unless a longer one already is (a refresh started
        earlier may end later); return the live trace."""
        with self._lock:
            if self._live is None or trace.t[-1] >= self._live.t[-1]:
                self._live = trace
            return self._live

    def now(self) -> float:
        """The newest measured tick's time on the plan's clock (s)."""
        with self._lock:
            if not self._t:
                raise StationError("digital twin: no measured tick yet")
            return self._t[-1]

    def state_at(self, t: float) -> TwinState:
        """The simulated state at plan time `t`, interpolated in the live trace (which is
        re-simulated first if it does not reach `t` yet); `t` after the newest measured tick
        is a StationError."""
        from microdex.station.twin_camera import trace_state

        live = self._live
        if live is None or live.t[-1] < t:
            newest = self.now()
            if t > newest + 1e-9:
                raise StationError(f"digital twin: no state at {t:.6g} s yet (newest "
                                   f"measured tick {newest:.6g} s)")
            fresh = self.live_states()
            if fresh is None:
                raise StationError("digital twin: fewer than two measured ticks to simulate")
            live = self._adopt(fresh)
        return trace_state(live, t)

    def measured_bases(self, since: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Times (N,) on the plan's clock and measured bases (N, 3, 2) in the work frame (of
        the ticks from `since` on)."""
        with self._lock:
            t = np.asarray(self._t[since:], dtype=float)
            q = np.asarray(self._q[since:], dtype=float).reshape(-1, 6)
        base = np.empty((len(t), FINGER_COUNT, 2))
        for f in range(FINGER_COUNT):
            act = q[:, 2 * f: 2 * f + 2]
            cal = self.station.calibration
            base[:, f] = act if cal is None else np.asarray(cal.actuator_to_work(f, act))
        return t, base

    def simulate(self) -> Trace | None:
        """Simulate the object under the bases measured so far (None before two ticks)."""
        t, base = self.measured_bases()
        if len(t) < 2:
            return None
        plan_like = SimpleNamespace(scene=self.scene, samples=SimpleNamespace(t=t, base=base),
                                    phases=self._phases)
        return simulate_plan(plan_like, check_stage_limits="measured")

    def view(self) -> Any:
        """What the synthetic camera sees now: simulated tips, object pose, supports."""
        from microdex.mechanics.supports import support_triangles
        from microdex.vision import StationView

        live = self._live
        if live is not None:
            tips = live.tip[-1]
            x, y, th = live.obj_pose[-1]
            pose = Pose(float(x), float(y), float(th))
        else:
            t, base = self.measured_bases()
            tips = base[-1] if len(t) else np.zeros((0, 2))
            pose = self.scene.initial_pose
        supports = list(support_triangles(self.scene.station, tips))
        return StationView.of(tips, self.scene.finger.radius, self.scene.body, pose, supports,
                              self.scene.substrate.level)

    def camera(self, model: CameraModel | None = None, optics: Optics | None = None,
               seed: int | None = 0) -> TwinCamera:
        """The scene's camera looking at the twin: `snap(t)` is the frame delivered by plan
        time t (default: the newest tick), exposed and timestamped at the scene's
        `CameraClock.exposure_at(t)`, of the simulated state then; rendered with the scene's
        noise, blur and magnification unless `model` or `optics` replace them."""
        from microdex.station.twin_camera import TwinCamera

        return TwinCamera(self.scene, self.state_at, self.now, model, optics, seed)

    def follow(self, plan: Any) -> None:
        """Take the plan's phases and clock, for an executor of the caller's own that feeds
        `on_measured` (one that an emergency stop must be able to reach)."""
        self._phases = list(plan.phases)
        self._plan_t0 = float(plan.samples.t[0])

    def finish(self, result: ExecutionResult) -> TwinRun:
        """Simulate the whole measured run, once the execution has ended."""
        while self._busy.is_set():
            time.sleep(0.005)
        trace = self.simulate()
        if trace is None:
            raise StationError("digital twin: fewer than two measured ticks to simulate")
        self._live = trace
        return TwinRun(result, trace)

    def run(self, plan: Any, **executor: Any) -> TwinRun:
        """Execute `plan` on the station, then simulate the whole measured run."""
        self.follow(plan)
        ex = Executor(self.station, on_measured=self.on_measured, **executor)
        return self.finish(ex.run(plan.samples.t, plan.samples.base))
