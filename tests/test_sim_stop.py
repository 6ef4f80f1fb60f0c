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


def _slip(t: float, finger: int, held: bool) -> dict[str, object]:
    return {"t": t, "kind": "slip_start", "finger": finger, "normal": 1e-4,
            "tangential": 5e-5, "limit": 4e-5, "held": held, "lift": 0.0}


@pytest.mark.parametrize("events", [
    [],  # nothing: never
    [{"t": 0.1, "kind": "contact_made", "finger": 1, "edge": 0, "abscissa": 0.0}],
    [_slip(0.1, 2, True)],  # a held object's slip: after the grace
    [_slip(0.1, 2, True), _slip(0.3, 1, True)],  # the earlier one counts
    [_slip(0.1, 2, False)],  # on the substrate: no time limit
    [{"t": 0.1, "kind": "overload", "finger": 1, "stress": 5e9, "yield": 4.5e9,
      "force": 1e-4}],  # a failure: at once
], ids=["none", "contact", "held slip", "two slips", "resting slip", "overload"])
def test_first_stop_of_a_run_of_samples_is_that_of_asking_at_each(
        events: list[dict[str, object]]) -> None:
    """`FailureWatch.first` (asked once for samples that add no event) answers as the watch
    asked after every sample does."""
    from microdex.sim.simulate import LET_GO_GRACE, FailureWatch

    ts = [0.1 + 0.01 * k for k in range(80)]  # past 0.1 + LET_GO_GRACE
    assert ts[-1] > 0.1 + LET_GO_GRACE
    one, each = FailureWatch(None), FailureWatch(None)
    want = next((q for q, t in enumerate(ts) if each(events, t)), None)
    assert one.first(events, ts) == want
    if events and events[0]["kind"] == "slip_start" and events[0]["held"]:
        assert want is not None and ts[want] - 0.1 > LET_GO_GRACE >= ts[want - 1] - 0.1
