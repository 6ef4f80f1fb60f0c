"""Stopping a run at its first failure gives the verdict of the full run."""

import pytest

from microdex.planning import Plan
from microdex.sim import Perturbation, simulate


@pytest.mark.parametrize("perturb", [
    Perturbation(),
    Perturbation(yield_strength=3.0e9),
    Perturbation(finger_pull_off=300e-6),
    Perturbation(base_offset=((0.0, 0.0), (0.0, 8e-6), (0.0, 0.0))),
], ids=["nominal", "weak fibre", "sticky fibre", "offset finger 2"])
def test_same_verdict_as_the_full_run(paper_220_plan: Plan, perturb: Perturbation) -> None:
    cut = simulate(paper_220_plan, perturb=perturb, stop_at_failure=True)
    full = simulate(paper_220_plan, perturb=perturb)
    assert cut.outcome.success == full.outcome.success
    assert cut.outcome.cause == full.outcome.cause
    if full.outcome.failure is not None:
        assert cut.outcome.failure is not None
        assert cut.outcome.failure.t == pytest.approx(full.outcome.failure.t)
    else:
        assert cut.outcome.final_pose == full.outcome.final_pose


def test_a_slip_stops_the_run_early(paper_220_plan: Plan) -> None:
    cut = simulate(paper_220_plan, perturb=Perturbation(friction=0.15), stop_at_failure=True)
    assert cut.outcome.cause == "slip_start"
    # cut soon after the slip: on the resting object the watch waits for the slide to end
    # (here as the fibres round the top corners, 0.32 s later) or for the contact to go, since
    # a fibre may slide off a resting object (the release); a held object's slip gets 0.25 s
    assert cut.t[-1] < cut.outcome.failure.t + 0.5
