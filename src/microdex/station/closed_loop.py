"""A closed-loop run with its run log (issue 13): the one code path of `microdex run PLAN
--closed-loop` and of the web page's closed-loop runs.

The supervisor (`microdex.closedloop.Supervisor`) plays the plan on `StoppablePlant`, the
simulated plant with the camera and the vision estimator, or on a station's stages
(`StationPlant`, with the digital twin's camera), and hands every measurement and
correction to the run log as it goes. An operator's stop is honoured before the next move or
frame: neither is made, the stages hold where the last move left them at rest, and the run
ends as a supervisor's stop with the reason `OPERATOR_STOP`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.closedloop import GaveUp, SimPlant, SupervisedRun, Supervisor
from microdex.closedloop.plant import OPERATOR_STOP, Stoppable, frame_seed
from microdex.closedloop.verdict import supervised_trace
from microdex.errors import InputError
from microdex.io.runlog import FORMAT, VERSION, RunLog, versions
from microdex.planning import Plan
from microdex.sim import Perturbation, Trace
from microdex.station.signals import Release, deferred, stop_all_shielded
from microdex.station.station import Station
from microdex.station.station_plant import StationPlant

CORRECTIONS = ("correct", "squeeze")  # the log records that moved the fingers to correct
NOT_MOVED = "not moved (the run stopped before its first move)"


def sim_only(field: str, station: str) -> InputError:
    """The web page's refusal of a closed loop on anything but the simulated station."""
    return InputError(field, station, "runs on the simulated station (sim) only here: the "
                                      "command line runs it on stages (--camera twin)")


def not_with(option: str, flag: str) -> InputError:
    """The refusal of an option that a closed-loop run (`flag`) has no use for."""
    return InputError(option, "given", f"cannot be combined with {flag} (the supervisor "
                                       "times its own moves by its camera's frames)")


class StoppablePlant(Stoppable, SimPlant):
    """`SimPlant` that honours a stop request before each move and each frame: the stages
    hold still one frame period where the last rest-to-rest move left them, and the
    supervisor stops (`GaveUp`). It keeps the last image it rendered."""

    def _halt_if_stopped(self) -> None:
        if not self.stop_requested:
            return
        with contextlib.suppress(InputError):  # stopped before the first move: no hold
            here = self.position()
            super().move(np.array([self.now() + 1.0 / self.clock.rate]), here[None])
        raise GaveUp(self.stop_reason or OPERATOR_STOP)

    def move(self, t: Any, base: Any) -> None:
        self._halt_if_stopped()
        super().move(t, base)

    def frame(self) -> tuple[NDArray[np.generic], Any, float]:
        self._halt_if_stopped()
        image, stage, exposure = super().frame()
        self.image = image
        return image, stage, exposure


@dataclass(frozen=True)
class ClosedLoopOutcome:
    """A finished closed-loop run: what the supervisor did, the simulator's judgement of
    it (None when it stopped before its first move: nothing to simulate), and the final
    record's status ("ok" or "fault") and reason."""

    run: SupervisedRun
    trace: Trace | None
    status: str
    reason: str
    frames: int

    @property
    def corrections(self) -> int:
        return sum(1 for r in self.run.log if r["kind"] in CORRECTIONS)

    @property
    def duration(self) -> float:
        """The time of the last commanded sample (s; 0 when nothing was commanded)."""
        return float(self.run.t[-1]) if self.run.t.size else 0.0

    def summary(self) -> str:
        """One line: frames, corrections, duration and the simulated object's outcome."""
        what = NOT_MOVED if self.trace is None else self.trace.describe().splitlines()[0]
        return (f"closed loop: {self.frames} frames, {self.corrections} corrections, "
                f"{self.duration:.3f} s; simulated object: {what}")


class ClosedLoopRun:
    """`plan` (a full plan) under the supervisor, logged to `log` (JSON lines; None: no
    file): on the simulated station with stage errors drawn from `seed`, or on `station`
    (a `StationPlant`: the executor's options in `executor`, frames from the digital twin's
    camera with its noise drawn from `seed`)."""

    def __init__(self, plan: Plan, log: Path | None, seed: int = 0,
                 station: Station | None = None, **executor: Any) -> None:
        sc = plan.scene
        self.seed = seed
        self.station_name = "sim" if station is None else station.name
        self.plant: StoppablePlant | StationPlant
        if station is None:
            self.plant = StoppablePlant(sc, Perturbation(stage_noise=sc.stages.sigma),
                                        seed=seed, frame_seed=frame_seed(seed))
        else:
            self.plant = StationPlant(sc, station, frame_seed(seed), **executor)
        self.log_path = log
        self.runlog = RunLog(None)  # opened by `run`, under its signal handling
        self.supervisor = Supervisor(plan, self.plant,
                                     on_log=lambda r: self.runlog.write("closed_loop", **r))

    def stop(self, reason: str = OPERATOR_STOP) -> None:
        """Ask the run to stop at its next frame (from any thread)."""
        self.plant.request_stop(reason)

    def _stop_stages(self) -> str:
        """Stop every axis of the station after an exception or a signal: its plant stops
        them on a failure of its own moves and frames, not on one while the supervisor
        looks or plans between them. "; stop failed: ..." or ""."""
        return stop_all_shielded(self.plant) if isinstance(self.plant, StationPlant) else ""

    def run(self) -> ClosedLoopOutcome:
        """Supervise the run; the log ends with its `final` record whatever happens (an
        exception is re-raised after it)."""
        with deferred() as release:  # a signal from the log's opening on is raised below
            self.runlog = log = RunLog(self.log_path)
            return self._supervise(log, release)

    def _supervise(self, log: RunLog, release: Release) -> ClosedLoopOutcome:
        """`run` once its log is open: header, the supervisor, the final record."""
        status, reason = "fault", "interrupted"
        try:
            log.write("header", format=FORMAT, version=VERSION)
            log.write("config", station=self.station_name, mode="closed_loop", seed=self.seed)
            log.write("versions", versions=versions())
            release()  # a signal held since the log opened: the header is written
            run = self.supervisor.run()
            # a stop before the first move (while the supervisor plans) commanded nothing
            trace = supervised_trace(self.plant, run) if run.t.size else None
            ok = run.stopped is None and trace is not None and trace.outcome.success
            status = "ok" if ok else "fault"
            reason = run.stopped or ("" if ok else "object: " + (
                NOT_MOVED if trace is None else str(trace.outcome.cause)))
            return ClosedLoopOutcome(run, trace, status, reason, self.plant.frames)
        except BaseException as e:  # the final record says what ended the run
            reason = (str(e) or type(e).__name__) + self._stop_stages()
            raise
        finally:
            log.write("final", sync=True, t=self.plant.now(), status=status, error=reason,
                      frames=self.plant.frames)
            log.close()
