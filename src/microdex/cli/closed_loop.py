"""`microdex run PLAN --closed-loop`: the plan under the closed-loop supervisor on the
simulated station, every measurement and correction in the run log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from microdex.cli.errors import fail
from microdex.errors import InputError


def run_closed_loop(plan: Any, station: str, log: Path | None, seed: int,
                    signals: Any) -> None:
    """Supervise `plan` (a full plan) on the simulated station with the camera and the
    vision estimator; exit 1 when the supervisor stops or the object's manipulation fails."""
    from microdex.closedloop import SimPlant, Supervisor
    from microdex.closedloop.plant import frame_seed
    from microdex.closedloop.verdict import supervised_trace
    from microdex.io.runlog import FORMAT, VERSION, RunLog, versions
    from microdex.sim import Perturbation

    if plan is None:
        fail(InputError("--closed-loop", "a bare trajectory",
                        "needs a full plan (with its scene) to re-plan from measurements"),
             signals=signals)
    if station != "sim":
        fail(InputError("--closed-loop", station, "runs on the simulated station (sim) only: "
                        "no hardware plant is built yet"), signals=signals)
    sc = plan.scene
    plant = SimPlant(sc, Perturbation(stage_noise=sc.stages.sigma), seed=seed,
                     frame_seed=frame_seed(seed))
    runlog = RunLog(log)
    status, reason = "fault", "interrupted"
    try:
        runlog.write("header", format=FORMAT, version=VERSION)
        runlog.write("config", station=station, mode="closed_loop", seed=seed)
        runlog.write("versions", versions=versions())
        supervisor = Supervisor(plan, plant, on_log=lambda r: runlog.write("closed_loop", **r))
        run = supervisor.run()
        trace = supervised_trace(plant, run)
        ok = run.stopped is None and trace.outcome.success
        status = "ok" if ok else "fault"
        reason = run.stopped or ("" if ok else f"object: {trace.outcome.cause}")
        corrections = sum(1 for r in run.log if r["kind"] in ("correct", "squeeze"))
        typer.echo(f"closed loop: {plant.frames} frames, {corrections} corrections, "
                   f"{run.t[-1]:.3f} s; simulated object: {trace.describe().splitlines()[0]}")
        if run.stopped is not None:
            fail(f"closed loop stopped, all axes at rest: {run.stopped}", code=1)
        if not trace.outcome.success:
            raise typer.Exit(1)
    except BaseException as e:  # the final record says what ended the run, then it goes on
        if not isinstance(e, typer.Exit):
            reason = str(e) or type(e).__name__
        raise
    finally:
        runlog.write("final", sync=True, t=plant.now(), status=status, error=reason,
                     frames=plant.frames)
        runlog.close()
