"""The planner's stability checks take the paper's worst case for the finger pull-off
(§II.C, issue 11 finding 2): no pull-off on the holding fingers, the full pull-off on the
finger that leaves. Against closed forms computed here from the plan's contact points."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.errors import PlanningError
from microdex.planning import Plan, plan

MU = 0.25


def plan_720(a_fo: float) -> Plan:
    sc = paper220()
    return plan(dataclasses.replace(
        sc, task=dataclasses.replace(sc.task, rotation=math.radians(720)),
        contact=dataclasses.replace(sc.contact, finger_pull_off=a_fo)))


@pytest.fixture(scope="module")
def plans() -> dict[float, Plan]:
    return {a: plan_720(a) for a in (0.0, 20e-6, 30e-6)}


def check(p: Plan, rule: str) -> tuple[float, float]:
    c = next(c for c in p.checks if c.rule == rule)
    return c.value, c.limit


def closed_form_5(p: Plan) -> float:
    """max |y_c2 - y_c1| / L over the two-finger rotations, eq. (5): two forces only, both
    along C1C2, and no adhesion on the holding fingers."""
    s = p.samples
    th = s.object_pose[:, 2][:, None]
    rel = s.contact_point - s.object_pose[:, None, :2]
    x = np.cos(th) * rel[..., 0] + np.sin(th) * rel[..., 1]
    y = -np.sin(th) * rel[..., 0] + np.cos(th) * rel[..., 1]
    worst = 0.0
    for ph in p.phases:
        if ph.name != "rotate":
            continue
        for j in np.flatnonzero((s.t >= ph.t_start) & (s.t <= ph.t_end)):
            on = np.flatnonzero(np.isfinite(x[j]))
            assert len(on) == 2
            a, b = on
            worst = max(worst, abs(y[j, b] - y[j, a]) / abs(x[j, b] - x[j, a]))
    return worst


def test_holding_fingers_count_no_pull_off(plans: dict[float, Plan]) -> None:
    r = closed_form_5(plans[0.0])
    assert 0.2 < r < MU
    for p in plans.values():
        assert check(p, "rotation friction cone")[0] == pytest.approx(r, rel=1e-9)
    # the regrasp cone: the holders' |T| / N is the same whatever the pull-off
    reg = {a: check(p, "regrasp friction cone")[0] for a, p in plans.items()}
    assert reg[20e-6] == pytest.approx(reg[0.0], rel=1e-12)
    assert reg[30e-6] == pytest.approx(reg[0.0], rel=1e-12)


def test_the_leaving_finger_pulls_with_its_full_pull_off(plans: dict[float, Plan]) -> None:
    """Worst case of the regrasp: the leaving fibre pulls the object towards itself with the
    whole A_fo; if its same-side holder keeps its force, the opposite holder loses A_fo of
    normal force and keeps its tangential force r F_r: r F_r / (F_r - A_fo) <= mu, i.e.
    A_fo <= F_r (1 - r / mu) with r of (5)."""
    f_r = paper220().task.rotation_force
    for a, p in plans.items():
        value, limit = check(p, "regrasp pull-off disturbance")
        assert value == a
        assert limit == pytest.approx(f_r * (1 - closed_form_5(p) / MU), rel=1e-9)
    limit = check(plans[0.0], "regrasp pull-off disturbance")[1]
    assert 30e-6 < limit < 31e-6
    with pytest.raises(PlanningError, match="regrasp pull-off disturbance"):
        plan_720(31e-6)
