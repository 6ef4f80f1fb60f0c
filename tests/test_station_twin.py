"""The digital twin: a plan executed on the simulated station moves a simulated object."""

import dataclasses
import math

import numpy as np
import pytest

from microdex.model import Scene
from microdex.planning import Plan
from microdex.station import ManualClock, station_from_url
from microdex.station.twin import DigitalTwin, TwinRun
from microdex.vision import detect_object_pose


def _station(scene: Scene, repeatability: float, seed: int = 0):
    limits = dataclasses.replace(scene.stages, repeatability=repeatability)
    return station_from_url("sim", clock=ManualClock(), limits=limits, seed=seed)


@pytest.fixture(scope="module")
def twin_run(paper_220: Scene, paper_220_plan: Plan) -> tuple[DigitalTwin, TwinRun]:
    twin = DigitalTwin(paper_220, _station(paper_220, 0.1e-6))
    return twin, twin.run(paper_220_plan)


def _ends_at_target(run: TwinRun, plan: Plan) -> bool:
    o = run.trace.outcome
    x, y, th = plan.target_pose
    return (o.success and math.hypot(o.final_pose.x - x, o.final_pose.y - y) < 5e-6
            and abs(o.final_pose.theta - th) < math.radians(0.5))


def test_paper_220_ends_at_the_target(twin_run, paper_220_plan: Plan) -> None:
    _, run = twin_run
    assert run.execution.status == "completed"
    assert len(run.execution.tracking) == 6
    assert max(a.rms for a in run.execution.tracking) < 2e-6
    assert _ends_at_target(run, paper_220_plan), run.trace.describe()


def test_paper_220_on_the_default_station(paper_220: Scene, paper_220_plan: Plan) -> None:
    # the station of `microdex run --station sim`: the SLC-1730's 1.5 um repeatability
    # (sigma 0.375 um); the paper's 450 uN leaves 2 % over (2), so a few seeds slip
    ends = []
    for seed in range(10):
        station = station_from_url("sim", clock=ManualClock(), limits=paper_220.stages,
                                   seed=seed)
        run = DigitalTwin(paper_220, station, refresh=0).run(paper_220_plan)
        assert run.execution.status == "completed" and len(run.execution.tracking) == 6
        ends.append(_ends_at_target(run, paper_220_plan))
    assert sum(ends) >= 8, ends


def test_twin_simulates_the_measured_bases(twin_run, paper_220_plan: Plan) -> None:
    twin, run = twin_run
    t, measured = twin.measured_bases()
    simulated = np.interp(t, run.trace.t, run.trace.base[:, 0, 0])
    assert np.allclose(simulated, measured[:, 0, 0], atol=1e-9)
    planned = np.interp(t, paper_220_plan.samples.t, paper_220_plan.samples.base[:, 1, 0])
    lag = np.abs(measured[:, 1, 0] - planned)
    assert 0 < lag.max() < 20e-6  # the stages really moved, and tracked the plan


def test_camera_shows_the_simulated_object(twin_run, paper_220: Scene) -> None:
    twin, run = twin_run
    cam = twin.camera()
    found = detect_object_pose(cam.snap().image, cam.model, paper_220.body)
    o = run.trace.outcome.final_pose
    assert math.hypot(found.pose.x - o.x, found.pose.y - o.y) < 1e-6
    period = found.period
    d = (found.pose.theta - o.theta + period / 2) % period - period / 2
    assert abs(d) < math.radians(0.5)


def test_a_world_unlike_the_plan_fails(paper_220: Scene, paper_220_plan: Plan) -> None:
    slippery = dataclasses.replace(paper_220, contact=dataclasses.replace(
        paper_220.contact, friction=0.05))
    run = DigitalTwin(slippery, _station(paper_220, 0.1e-6)).run(paper_220_plan)
    assert not run.trace.outcome.success


def test_the_live_states_are_those_of_the_finished_run(twin_run) -> None:
    """The live states grew with the ticks (25 at a time during the run, the default
    `refresh`); they are the finished run's simulation of all the ticks, bit for bit."""
    twin, run = twin_run
    live = twin.live_states()
    assert live is not None and len(live.t) == len(run.trace.t) > 400
    for name in ("t", "obj_pose", "tip", "base"):
        assert np.array_equal(getattr(live, name), getattr(run.trace, name)), name
    assert twin._grown == len(twin.measured_bases()[0])
