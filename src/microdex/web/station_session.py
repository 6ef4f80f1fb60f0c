"""The station session behind the Station panel: connection, runs in threads, camera.

A run is `microdex.station.Executor.run(plan)` in a background thread, logging to a run
log in the server's run folder. While it runs the executor owns the controller link, so
live positions come from the run log's `measured` records (flushed per record), never
from a second reader on the link.

On the simulated station the run also drives `microdex.station.twin.DigitalTwin`: the
object is simulated under the *measured* bases (live every `TWIN_REFRESH` ticks, then for
the whole run at its end) and the synthetic camera shows the simulated tips and object.
On a controller the camera is the station's own when it has one, else the synthetic camera
of `microdex.vision` with the supports at the measured bases, the fibre tips at the
measured bases minus the plan's bending f/k (1) and the object at the plan's intended pose.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from microdex.errors import InputError, MicrodexError
from microdex.mechanics import stiffness
from microdex.mechanics.supports import support_triangles
from microdex.model import FINGER_COUNT, Pose, StationLayout
from microdex.planning import Plan
from microdex.station import (
    Clock,
    ExecutionFault,
    Executor,
    SimStage,
    Station,
    station_from_url,
)
from microdex.web.background import BackgroundJob, Outcome
from microdex.web.closed_loop_job import ClosedLoopJob

SCHEMES = ("sim", "mcs", "mcs2")
UM = 1e6
TWIN_REFRESH = 50  # ticks between live updates of the twin (each simulates the ticks since)


def is_simulated(station: Station) -> bool:
    """True when every stage of the station is the simulated one."""
    return all(isinstance(s, SimStage) for s in station.stages)


def make_twin(plan: Plan, station: Station) -> Any:
    """A digital twin of the plan's scene on a simulated station, ready for `on_measured`."""
    from microdex.station.twin import DigitalTwin

    twin = DigitalTwin(plan.scene, station, refresh=TWIN_REFRESH)
    # our executor feeds the twin through Executor(on_measured=...): the emergency stop
    # must be able to reach it
    twin.follow(plan)
    return twin


def default_factory(url: str, clock: Clock | None = None) -> Station:
    """A station from "sim", "mcs://HOST:PORT" or "mcs2://HOST:PORT" (nothing else), on
    `clock` (default: the wall clock)."""
    rule = "must be sim, mcs://HOST:PORT or mcs2://HOST:PORT (PORT 1..65535)"
    parts = urlsplit(url)
    scheme = parts.scheme or url
    if scheme not in SCHEMES or (scheme == "sim" and url != "sim"):
        raise InputError("station url", url, rule)
    if scheme != "sim":
        try:
            port = parts.port
        except ValueError:
            port = None
        if not parts.hostname or port is None or not 1 <= port <= 65535 or parts.path \
                or parts.query or parts.fragment or parts.username or parts.password:
            raise InputError("station url", url, rule)
    return station_from_url(url, clock=clock)


class LogTail:
    """Follow a JSON-lines run log: the latest measured positions, the plan time reached
    (that of the latest command) and the plan's time span."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = ""
        self.t0: float | None = None
        self.t1: float | None = None
        self.q: list[float] | None = None
        self.tau: float | None = None
        self.events: list[dict[str, Any]] = []
        self._lock = threading.Lock()

    def poll(self) -> None:
        """Read what was appended since the last poll (from any thread)."""
        with self._lock:
            self._poll()

    def _poll(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("r", encoding="utf-8") as f:
            f.seek(self._offset)
            chunk = f.read()
            self._offset = f.tell()
        lines = (self._partial + chunk).split("\n")
        self._partial = lines.pop()
        for line in lines:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            kind = rec.get("type")
            if kind == "measured":
                self.q = rec.get("q")
            elif kind == "command":
                self.tau = rec.get("tau")
            elif kind == "trajectory":
                self.t0, self.t1 = rec.get("t0"), rec.get("t1")
            elif kind in ("event", "final"):
                self.events.append(rec)


@dataclass(kw_only=True)
class RunJob(BackgroundJob):
    """One execution of a plan on the station, in a background thread."""

    plan_id: str
    plan: Plan
    executor: Executor
    log_path: Path
    twin: Any = None
    tail: LogTail = field(init=False)
    kind = "run"

    def __post_init__(self) -> None:
        self.tail = LogTail(self.log_path)

    def _run(self) -> Outcome:
        try:
            return "completed", None, _result(self.executor.run(self.plan))
        except ExecutionFault as e:
            return "fault", str(e), _result(e.result)

    def _completed(self, result: dict[str, Any] | None) -> dict[str, Any] | None:
        """With the twin's simulated object, however the run ended."""
        if self.twin is None:
            return result
        return {**(result or {}), "object": self._simulate_object()}

    def _simulate_object(self) -> dict[str, Any] | None:
        """The twin's object under the whole measured run (after the run: no tick to delay)."""
        try:
            self.trace = self.twin.simulate()
        except MicrodexError as e:
            return {"success": False, "cause": str(e), "text": str(e)}
        if self.trace is None:
            return None
        o = self.trace.outcome
        return {"success": o.success, "cause": o.cause,
                "text": self.trace.describe().splitlines()[0]}

    def progress(self) -> dict[str, Any]:
        """Fraction done, run time and the latest measured positions (µm)."""
        self.tail.poll()
        tl = self.tail
        frac = 0.0
        if tl.tau is not None and tl.t0 is not None and tl.t1 is not None and tl.t1 > tl.t0:
            # the plan time, not the clock: a stalled loop resumes the plan where it was
            frac = min(1.0, max(0.0, (tl.tau - tl.t0) / (tl.t1 - tl.t0)))
        return {"fraction": frac, "elapsed_s": time.time() - self.started,
                "positions_um": None if tl.q is None else [q * UM for q in tl.q]}

    def plan_time(self) -> float:
        """The plan time the run has reached (s)."""
        p = self.progress()
        t = self.plan.samples.t
        return float(t[0] + p["fraction"] * (t[-1] - t[0]))


Job = RunJob | ClosedLoopJob
"""A run of the Station panel: the executor's (open loop) or the supervisor's."""


def _result(res: Any) -> dict[str, Any]:
    stop = res.stop
    return {"status": res.status, "ticks": res.ticks, "duration_s": res.duration,
            "achieved_period_s": res.achieved_period, "error": res.error,
            "tracking_um": {a.axis: {"rms": a.rms * UM, "max": a.max * UM}
                            for a in res.tracking},
            "stop": None if stop is None else {
                "reason": stop.reason, "latency_s": stop.latency,
                "real_latency_s": stop.real_latency, "failures": list(stop.failures)}}


KEPT_RUNS = 16  # finished runs a session keeps in memory


class Session:
    """The connected station, its runs and its camera."""

    def __init__(self, url: str, station: Station) -> None:
        self.url = url
        self.station = station
        self.lock = threading.Lock()
        self.run: Job | None = None
        self.runs: dict[str, Job] = {}
        self._camera: Any = None

    def add(self, run_id: str, job: Job) -> None:
        """`job` becomes the current run; of the finished ones only the last `KEPT_RUNS`
        stay known (each holds its plan, and a closed-loop one its plant and last frame; the
        run logs stay on disk)."""
        self.run = job
        self.runs[run_id] = job
        for old in [k for k, j in self.runs.items() if not j.running][:-KEPT_RUNS]:
            del self.runs[old]

    @property
    def busy(self) -> bool:
        return self.run is not None and self.run.running

    def axes(self) -> list[dict[str, Any]]:
        """Every axis: label, position (µm), moving, fault — read now unless a run streams;
        since a closed-loop run, its plant's (the supervisor drives the simulated plant,
        not these stages)."""
        run = self.run
        if run is not None and (run.running or isinstance(run, ClosedLoopJob)):
            q = run.positions_um() if isinstance(run, ClosedLoopJob) \
                else run.progress()["positions_um"]
            return [{"axis": a.label, "position_um": None if q is None else q[j],
                     "moving": run.running, "fault": None}
                    for j, a in enumerate(self.station.axes)]
        out = []
        with self.lock:
            for a in self.station.axes:
                r = a.stage.read([a.channel])[a.channel]
                out.append({"axis": a.label, "position_um": r.position * UM,
                            "moving": r.status.moving, "fault": r.status.fault})
        return out

    def positions(self) -> np.ndarray:
        """Measured base positions (3, 2) in m."""
        return np.array([[a["position_um"] or 0.0 for a in self.axes()[2 * i:2 * i + 2]]
                         for i in range(FINGER_COUNT)]) / UM

    def stop_all(self, answer: Callable[[dict[str, Any]], None] | None = None
                 ) -> dict[str, Any]:
        """Emergency stop: through the executor when a run streams, else every stage now
        (and a closed-loop run's plant, whether its thread is up yet or not).

        `answer` gets the outcome once every axis has been told to stop: a run then still
        ends (its log, the stages' speeds) in its thread, and `ending` says so."""
        t0 = time.perf_counter()
        run = self.run
        out: dict[str, Any] = {}

        def told(failures: list[str], ending: bool) -> None:
            out.update(stopped=not failures, failures=failures,
                       latency_s=time.perf_counter() - t0, ending=ending,
                       run_id=None if run is None else run.id)
            if answer is not None:
                answer(dict(out))

        if isinstance(run, RunJob) and run.status == "running":  # its thread may not be up
            run.executor.emergency_stop("emergency stop (operator)",
                                        lambda r: told(list(r.failures), run.running))
        elif isinstance(run, ClosedLoopJob):  # running, or about to: its thread may not
            run.emergency_stop()  # be up yet; its plant holds before its next move or frame
            with self.lock:  # and the connected stages, which it does not drive, stop too
                told(self.station.stop_all(), run.running)
        else:
            with self.lock:
                told(self.station.stop_all(), False)
        return out

    def close(self) -> None:
        run = self.run
        if run is not None and run.running:
            self.stop_all()
            if run.thread is not None:
                run.thread.join(timeout=10.0)
        self.station.close()

    def snap_png(self) -> bytes:
        """One camera frame as PNG bytes."""
        import cv2

        run = self.run
        image = run.image() if isinstance(run, ClosedLoopJob) else None
        if image is None:
            cameras = self.station.cameras
            image = (next(iter(cameras.values())) if cameras else self.camera()).snap().image
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise MicrodexError("camera frame could not be encoded as PNG")
        return bytes(buf)

    def camera(self) -> Any:
        if self._camera is None:
            from microdex.vision import CameraModel, SyntheticCamera

            model = CameraModel(width=320, height=240, magnification=2.5,
                                origin_px=(159.5, 200.0))  # 1.86 µm/px: cheap to render
            self._camera = SyntheticCamera(self.view, model=model, seed=0)
        return self._camera

    def view(self) -> Any:
        """What the synthetic camera sees now."""
        from microdex.vision import StationView

        run = self.run
        if run is not None and run.trace is not None:
            return _trace_view(run.trace, run.plan)
        if run is not None and run.twin is not None:
            return run.twin.view()
        tips = self.positions()
        plan = run.plan if run is not None else None
        layout = plan.scene.station if plan is not None else StationLayout()
        supports = list(support_triangles(layout, tips))
        if plan is None:
            return StationView.of(tips=tips, supports=supports)
        s = plan.samples
        k = min(int(np.searchsorted(s.t, run.plan_time() if run else 0.0)), len(s.t) - 1)
        x, y, th = s.object_pose[k]
        tips = tips - s.force[k] / stiffness(plan.scene.finger)  # the plan's bending, eq. (1)
        return StationView.of(tips=tips, tip_radius=plan.scene.finger.radius,
                              body=plan.scene.body, pose=Pose(float(x), float(y), float(th)),
                              supports=supports)


def _trace_view(trace: Any, plan: Plan) -> Any:
    """The last state of a simulated run, as the synthetic camera sees it."""
    from microdex.vision import StationView

    tips = trace.tip[-1]
    x, y, th = trace.obj_pose[-1]
    sc = plan.scene
    supports = list(support_triangles(sc.station, trace.base[-1]))
    return StationView.of(tips=tips, tip_radius=sc.finger.radius, body=sc.body,
                          pose=Pose(float(x), float(y), float(th)), supports=supports,
                          substrate_level=sc.substrate.level)


def read_run_log(path: Path, everything: bool = False, limit: int = 2000) -> list[dict[str, Any]]:
    """The run log's records (all of them, or all but `measured` / `command`)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if everything or rec.get("type") not in ("measured", "command"):
            out.append(rec)
    return out[-limit:]
