"""A closed-loop run of the Station panel (`POST /api/station/runs` with `closed_loop`):
`microdex.station.closed_loop.ClosedLoopRun`, the code path of `microdex run PLAN
--closed-loop`, in a background thread.

The supervisor drives its own simulated plant (as the command line does), not the connected
station's stages; while it runs and after it (until the next run), the axes are the
plant's commanded bases and the camera its last frame. Its progress is the plan's phases
played, the frames, the corrections with the pose error each one corrected, the adhesion
measured at detachment and the stop reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from microdex.errors import InputError
from microdex.planning import Plan
from microdex.station.closed_loop import OPERATOR_STOP, ClosedLoopOutcome, ClosedLoopRun
from microdex.web.background import BackgroundJob, Outcome

UM = 1e6


def phases_reached(plan: Plan, played: list[dict[str, Any]]) -> int:
    """How many of the plan's phases the supervisor has played, in order: its own moves
    (tare, squeeze, lift steps, corrections) between them are skipped."""
    names = [ph.name for ph in plan.phases]
    k = 0
    for ph in played:
        if k < len(names) and ph["name"] == names[k]:
            k += 1
    return k


def summary(log: list[dict[str, Any]], phase: str | None, frames: int) -> dict[str, Any]:
    """The supervisor's measurements for the page: each correction's pose error, the
    squeezes, the μ the friction probe let it use, the adhesion measured at detachment, the
    re-plan's forces, the stop reason."""
    out: dict[str, Any] = {"frames": frames, "phase": phase, "corrections": [], "squeezes": 0,
                           "friction_mu": None, "adhesion_kPa": None, "grasp_force_uN": None,
                           "stopped": None}
    for r in log:
        kind = r["kind"]
        if kind == "correct":
            out["corrections"].append({"t": r["t"], "error_um": r["error_um"],
                                       "error_deg": r["error_deg"]})
        elif kind == "squeeze":
            out["squeezes"] += 1
        elif kind == "friction":
            out["friction_mu"] = r["used"]
        elif kind == "detached":
            out["adhesion_kPa"] = r["adhesion_kPa"]
        elif kind == "replan" and "grasp_force_uN" in r:  # the re-plan for the adhesion
            out["grasp_force_uN"] = r["grasp_force_uN"]
        elif kind == "stop":
            out["stopped"] = r["reason"]
    return out


@dataclass(kw_only=True)
class ClosedLoopJob(BackgroundJob):
    """One closed-loop run of a plan on the simulated station, in a background thread."""

    plan_id: str
    plan: Plan
    log_path: Path
    seed: int = 0
    twin: Any = None  # none: the supervisor's plant is the simulation, its frames the camera
    loop: ClosedLoopRun = field(init=False)
    kind = "closed-loop"

    def __post_init__(self) -> None:
        self.loop = ClosedLoopRun(self.plan, self.log_path, self.seed)

    def _run(self) -> Outcome:
        out = self.loop.run()
        self.trace = out.trace
        status = "completed" if out.status == "ok" else "fault"
        return status, out.reason or None, self._result(out)

    def _result(self, out: ClosedLoopOutcome) -> dict[str, Any]:
        """The run's result for the page; `object` None when nothing was commanded."""
        obj = None
        if out.trace is not None:
            o = out.trace.outcome
            obj = {"success": o.success, "cause": o.cause,
                   "text": out.trace.describe().splitlines()[0]}
        return {"status": out.status, "error": out.reason, "frames": out.frames,
                "corrections": out.corrections, "duration_s": out.duration,
                "stop": None if out.run.stopped is None else {"reason": out.run.stopped},
                "object": obj}

    def emergency_stop(self, reason: str = OPERATOR_STOP) -> None:
        """Stop before the supervisor's next move or frame, the stages at rest."""
        self.loop.stop(reason)

    def positions_um(self) -> list[float] | None:
        """The plant's last commanded bases (µm), finger by finger, x then y."""
        try:
            base = self.loop.plant.position()
        except InputError:  # not moved yet
            return None
        return [float(q) * UM for q in base.reshape(-1)]

    def progress(self) -> dict[str, Any]:
        """The share of the plan's phases played (fraction), run time, the plant's bases
        (µm) and the supervisor's measurements so far."""
        sup = self.loop.supervisor
        played = list(sup.phases)
        frac = phases_reached(self.plan, played) / max(len(self.plan.phases), 1)
        return {"fraction": frac, "elapsed_s": time.time() - self.started,
                "positions_um": self.positions_um(),
                "closed_loop": {**summary(list(sup.log), played[-1]["name"] if played else
                                          None, self.loop.plant.frames),
                                "t_s": self.loop.plant.now()}}

    def plan_time(self) -> float:
        """The plan time at the end of the phases played (s)."""
        t = self.plan.samples.t
        return float(t[0] + self.progress()["fraction"] * (t[-1] - t[0]))

    def image(self) -> np.ndarray | None:
        """The supervisor's last camera frame (None before the first)."""
        return self.loop.plant.image
