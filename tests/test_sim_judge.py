"""What is a failure follows from the physics and the scene, not from the plan's phase names
(issue 11, finding 5)."""

from __future__ import annotations

import dataclasses

import pytest
from test_sim_sequences import paper220

from microdex.planning import Plan, plan
from microdex.sim import Perturbation, simulate_plan


@pytest.fixture(scope="module")
def plan_220() -> Plan:
    return plan(paper220())


def renamed(p: Plan, name: str) -> Plan:
    return dataclasses.replace(p, phases=tuple(dataclasses.replace(ph, name=name)
                                               for ph in p.phases))


@pytest.mark.parametrize("mu, cause", [(0.25, None), (0.22, "slip_start")])
def test_renaming_phases_changes_no_verdict(plan_220: Plan, mu: float, cause: str | None
                                            ) -> None:
    pert = Perturbation(friction=mu)
    verdicts = []
    for p in (plan_220, renamed(plan_220, "release"), renamed(plan_220, "phase")):
        tr = simulate_plan(p, perturb=pert)
        f = tr.outcome.failure
        verdicts.append((tr.outcome.success, tr.outcome.cause, None if f is None else f.t))
    assert verdicts[0][1] == cause
    assert verdicts[1] == verdicts[0] and verdicts[2] == verdicts[0]


def test_a_fibre_sliding_off_a_resting_object_is_no_failure(plan_220: Plan) -> None:
    """The release slides both fibres down the edges of the resting object and opens them:
    each slip ends with its contact lost (`letting_go`), also when the run stops early."""
    tr = simulate_plan(plan_220)
    slips = [e for e in tr.events_of("slip_start") if e.finger is not None]
    assert tr.outcome.success
    release = next(p for p in tr.phases if p["name"] == "release")
    on_rest = [e for e in slips if release["t_start"] <= e.t <= release["t_end"]]
    assert len(on_rest) == 2 and not any(e.values["held"] for e in on_rest)
    assert simulate_plan(plan_220, stop_at_failure=True).outcome.success


def test_a_holder_lost_as_the_object_drops_is_not_let_go() -> None:
    """A holding fibre that slips and then snaps off a corner at the instant the object is
    dropped did not let go of anything: its slip is the failure (the regrasp of
    test_sim_paper220's weak rotation force)."""
    from microdex.model import Pose
    from microdex.sim.outcome import judge
    from microdex.sim.trace import Event

    slip = Event(8.2, "slip_start", 2, {"normal": 12e-6, "held": True, "lift": 0.0})
    lost = Event(8.8, "contact_lost", 2, {"held": True, "contacts_left": 2})
    drop = Event(8.8, "dropped", None, {})
    out = judge([slip, lost, drop], Pose(0, 0, 0), True, None, None)
    assert out.failure == slip
    # the same loss with the grasp kept is a fibre let go: the drop later is the failure
    later = Event(9.5, "dropped", None, {})
    assert judge([slip, lost, later], Pose(0, 0, 0), True, None, None).failure == later
