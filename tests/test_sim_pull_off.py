"""The paper's worst-case finger pull-off (issue 11, finding 2): adhesion holds a fibre on
down to N = -A_fo but widens no friction cone, so the holding fingers count no pull-off and
the finger that leaves pulls with its full pull-off. The simulator's thresholds then match
(2) at the lift and (5) at the regrasp."""

from __future__ import annotations

import dataclasses
import math

import pytest
from test_sim_sequences import paper220

from microdex.errors import InputError
from microdex.planning import Plan, plan
from microdex.sim import Perturbation, Trace, simulate_plan
from microdex.sim.geometry import geometry_of


@pytest.fixture(scope="module")
def plan_220() -> Plan:
    return plan(paper220())


@pytest.fixture(scope="module")
def plan_720() -> Plan:
    sc = paper220()
    return plan(dataclasses.replace(sc, task=dataclasses.replace(sc.task,
                                                                 rotation=math.radians(720))))


def test_friction_limit_counts_no_pull_off_in_the_worst_case() -> None:
    g = geometry_of(paper220())
    w = geometry_of(paper220(), worst_case=True)
    assert g.friction_limit(0, 100e-6) == pytest.approx(0.25 * 120e-6)
    assert w.friction_limit(0, 100e-6) == pytest.approx(0.25 * 100e-6)
    assert w.friction_limit(0, -5e-6) == 0.0  # pulled on: held by adhesion, no friction
    assert g.friction_limit(0, -5e-6) == pytest.approx(0.25 * 15e-6)


def test_lift_threshold_follows_eq_2_in_the_worst_case(plan_220: Plan) -> None:
    # (2): N = 450 uN holds the 220 uN pull-off when mu >= 220 / 900 = 0.2444
    below = simulate_plan(plan_220, perturb=Perturbation(friction=0.24), pull_off="worst_case")
    assert not below.outcome.success and below.outcome.cause == "slip_start"
    lift = next(p for p in below.phases if p["name"] == "lift")
    assert below.outcome.failure is not None
    assert lift["t_start"] <= below.outcome.failure.t <= lift["t_end"]
    above = simulate_plan(plan_220, perturb=Perturbation(friction=0.247), pull_off="worst_case")
    assert above.outcome.success
    # the cone model credits 20 uN of pull-off to the holding fingers: mu = 0.24 lifts
    assert simulate_plan(plan_220, perturb=Perturbation(friction=0.24)).outcome.success


def test_regrasp_threshold_follows_eq_5_in_the_worst_case(plan_720: Plan) -> None:
    # (5) for the plan's regrasps gives mu >= 0.2325; a 5 kPa substrate keeps the lift's (2)
    # threshold (0.122) out of the way
    cone = next(c for c in plan_720.checks if c.rule == "regrasp friction cone")
    assert cone.value == pytest.approx(0.2325, abs=5e-4)

    def run(mu: float, mode: str) -> Trace:
        return simulate_plan(plan_720, perturb=Perturbation(friction=mu, substrate_adhesion=5e3),
                             pull_off=mode)

    low = run(0.23, "worst_case")
    assert not low.outcome.success and low.outcome.failure is not None
    reg = [p for p in low.phases if p["name"] == "regrasp"]
    assert any(p["t_start"] <= low.outcome.failure.t <= p["t_end"] for p in reg)
    assert run(0.235, "worst_case").outcome.success
    assert run(0.22, "cone").outcome.success  # the finding: the cone model holds below (5)


def test_pull_off_model_is_checked(plan_220: Plan) -> None:
    with pytest.raises(InputError, match=r"pull_off.*cone, worst_case"):
        simulate_plan(plan_220, pull_off="paper")
