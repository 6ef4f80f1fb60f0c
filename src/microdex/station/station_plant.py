"""The closed loop's plant on a real station (issue 13): every move the supervisor commands
is played by the safe executor (validation against the stages' limits, following-error and
link checks, stop-all on any fault); frames come from the digital twin's camera, which
simulates the object under the stages' *measured* positions (for an emulated controller: a
hardware camera would need the station's camera calibration as the supervisor's
`StageCameraMap`, which is not wired yet).

The supervisor's clock is the plan's: each measured tick is placed on it at the plan time
the executor played at that tick, so the pauses the supervisor spends planning or
estimating between two moves are not part of the simulated run (the stages hold still).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.closedloop.plant import OPERATOR_STOP, Commands, Stoppable, identity_calibration
from microdex.closedloop.supervisor import GaveUp
from microdex.model import Scene
from microdex.sim import Trace, simulate_bases
from microdex.station.errors import StationError
from microdex.station.executor import ExecutionFault, Executor
from microdex.station.station import Station
from microdex.station.twin import DigitalTwin
from microdex.vision.camera_clock import scene_camera

Array = NDArray[np.float64]
STALE_TOLERANCE = 0.5
"""How far (frame periods) a frame may be exposed before the rest it should show: the
camera's clock rounding; a frame older than that is one delivered before the move (the
camera stopped delivering), never one of the stages at rest."""


class StationPlant(Stoppable, Commands):
    """The `Plant` Protocol over a `Station`: moves through an `Executor` (its options in
    `executor`), frames from the digital twin's camera (noise seed `frame_seed`). Any
    failure stops every axis before it is raised."""

    def __init__(self, scene: Scene, station: Station, frame_seed: int = 0,
                 **executor: Any) -> None:
        super().__init__()
        self.scene = scene
        self.station = station
        self.limits = scene.stages
        self.clock = scene_camera(scene)[0]
        self.calibration = identity_calibration(scene)
        self.executor_options = executor
        self.twin = DigitalTwin(scene, station, refresh=0)
        self.camera = self.twin.camera(seed=frame_seed)
        self._last: tuple[float, Array] | None = None  # the last reading recorded: t, q
        self.frames = 0
        self._live: Executor | None = None  # the executor of the move being played

    def request_stop(self, reason: str = OPERATOR_STOP) -> None:
        """Stop now (from any thread): a move being played is stopped by its executor's
        emergency stop, every axis at once; no move or frame is begun after it."""
        super().request_stop(reason)
        live = self._live
        if live is not None:
            live.emergency_stop(reason)

    def _halt_if_stopped(self) -> None:
        if self.stop_requested:
            self.stop_all()
            raise GaveUp(self.stop_reason or OPERATOR_STOP)

    def stop_all(self) -> list[str]:
        """Stop every axis; the failures to stop (empty when all stopped)."""
        return self.station.stop_all()

    def measured(self) -> tuple[Array, Array]:
        """The executor's measured ticks on the plan clock: t (M,), base (M, 3, 2) in W."""
        return self.twin.measured_bases()

    def move(self, t: Array, base: Array) -> None:
        """Play samples t (n,) of bases (n, 3, 2), after the last one, on the stages."""
        self._halt_if_stopped()
        ta, ba = self._following(t, base)
        if not len(ta):
            return
        if self._base:  # from where the stages rest
            seg_t, seg_b = np.r_[self._t[-1], ta], np.concatenate([self._base[-1][None], ba])
        elif len(ta) == 1:
            seg_t, seg_b = np.r_[ta[0] - 1e-3, ta], np.concatenate([ba, ba])
        else:
            seg_t, seg_b = ta, ba
        self._execute(seg_t, seg_b)
        self._append(ta, ba)

    def _execute(self, t: Array, base: Array) -> None:
        """One rest-to-rest segment through the executor; its ticks go to the twin, each
        reading at the plan time the executor was playing then (after a stall it resumes
        the plan where the stages are, so the plan's clock is the readings' clock)."""
        first: list[float] = []
        last_q: list[Array] = []
        t0, t1 = float(t[0]), float(t[-1])

        def on_measured(_: float, q: Array) -> None:
            last_q[:] = [q]

        def on_progress(tau: float) -> None:
            if not first:
                first.append(tau)
            tp = t0 + tau - first[0]
            if last_q and tp <= t1 and (self._last is None or tp > self._last[0]):
                self._record(tp, last_q[0])

        ex = Executor(self.station, on_measured=on_measured, on_progress=on_progress,
                      **self.executor_options)
        self._live = ex
        try:
            if self.stop_requested:  # asked as the executor was made: it may have missed it
                ex.emergency_stop(self.stop_reason or OPERATOR_STOP)
            ex.run(t, base)
        except BaseException as e:
            self.stop_all()
            if self.stop_requested and isinstance(e, ExecutionFault):  # the operator's stop
                raise GaveUp(self.stop_reason or OPERATOR_STOP) from None
            raise
        finally:
            self._live = None
        if last_q and (self._last is None or self._last[0] < t1):
            self._record(t1, last_q[0])

    def _record(self, t: float, q: Array) -> None:
        self._last = (t, q)
        self.twin.record(t, q)

    def frame(self) -> tuple[NDArray[np.generic], Array, float]:
        """The first frame exposed after the stages came to rest: the image, the commanded
        stage positions (W) and its exposure time (plan clock). StationError (every axis
        stopped) if the camera's newest frame is older than the rest: no new frame came."""
        self._halt_if_stopped()
        try:
            image, exposure = self._snap()
        except BaseException:
            self.stop_all()
            raise
        self.frames += 1
        self.image = image
        return image, self.position(), exposure

    def _snap(self) -> tuple[NDArray[np.generic], float]:
        rest = self.now()
        delivery = self.clock.next_delivery(rest + self.clock.latency)
        if delivery > rest:  # the stages hold still until then: the twin sees it
            self._t.append(delivery)
            self._base.append(self.position())
            if self._last is not None:
                self._record(delivery, self._last[1])
        got = self.camera.snap(delivery)
        exposed = float(got.timestamp)
        if exposed < rest - STALE_TOLERANCE / self.clock.rate:
            raise StationError(f"camera: the newest frame was exposed at {exposed:.3f} s, "
                               f"before the stages came to rest at {rest:.3f} s: it stopped "
                               f"delivering frames (none to measure the object by)")
        return got.image, exposed

    def simulate(self, **options: Any) -> Trace:
        """The object's run under the measured bases (`simulate_bases` options): the
        verdict of a run on an emulated station. The stages' limits are not checked on
        them: the executor held the commanded samples to the limits, the stages cannot
        exceed their own, and the readings sit on the plan's clock at the tick they were
        asked for, not when they were taken, so a rate between two of them on a loaded
        host is not the stages' (it flagged 1 mm/s approaches as `stage_limit`)."""
        options["check_stage_limits"] = False
        t, base = self.measured()
        return simulate_bases(t, base, self.scene, **options)

