"""The planner's paper_220 plan, judged by the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_sim_paper220 import check_invariants
from test_sim_sequences import paper220

from microdex.planning import plan
from microdex.sim import Trace, simulate_plan, task_target

SCENE = paper220()


@pytest.fixture(scope="module")
def trace() -> Trace:
    return simulate_plan(plan(SCENE))


def test_planned_sequence_succeeds(trace: Trace) -> None:
    assert trace.outcome.success, trace.outcome
    assert abs(math.degrees(trace.outcome.final_pose.theta) - 180.0) < 0.5
    target = task_target(SCENE)
    assert math.hypot(trace.outcome.final_pose.x - target.x,
                      trace.outcome.final_pose.y - target.y) < 5e-6
    rot = [(p["t_start"], p["t_end"]) for p in trace.phases if p["name"] == "rotate"]
    assert rot
    assert not [e for e in trace.events_of("slip_start") if any(a <= e.t <= b for a, b in rot)]


def test_planned_sequence_forces(trace: Trace) -> None:
    detach = trace.events_of("substrate_detach")
    assert len(detach) == 1
    peak_y = trace.force[trace.t <= detach[0].t, 1:, 1].max(axis=0)
    assert peak_y == pytest.approx([SCENE.substrate_pull_off() / 2] * 2, rel=0.10)
    grasp = np.zeros(len(trace.t), dtype=bool)
    for p in trace.phases:
        if p["name"] in ("grasp", "lift"):
            grasp |= (trace.t >= p["t_start"]) & (trace.t <= p["t_end"])
    fx = np.abs(trace.force[grasp, 1:, 0]).max()
    assert fx == pytest.approx(450e-6, rel=0.05)
    check_invariants(trace)
