"""No substrate adhesion (issue 11, finding 3): the plan has strictly increasing times and
the resting, squeezed object does not flip between attached and detached."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.planning import plan
from microdex.sim import Perturbation, simulate_plan


@pytest.mark.parametrize("adhesion", [0.0, 1e-3])
def test_plan_and_simulation_without_substrate_adhesion(adhesion: float) -> None:
    sc = paper220()
    sc = dataclasses.replace(sc, substrate=dataclasses.replace(sc.substrate, adhesion=adhesion))
    p = plan(sc)
    assert np.all(np.diff(p.samples.t) > 0)
    tr = simulate_plan(p)
    kinds = [e.kind for e in tr.events if e.finger is None]
    assert kinds == ["substrate_detach", "substrate_attach"]  # the lift and the landing
    assert tr.outcome.success, tr.outcome.cause


def test_nominal_plan_lands_once_on_a_substrate_without_adhesion() -> None:
    tr = simulate_plan(plan(paper220()), perturb=Perturbation(substrate_adhesion=1e-3))
    assert [e.kind for e in tr.events if e.finger is None] == ["substrate_detach",
                                                               "substrate_attach"]
    assert tr.outcome.success
