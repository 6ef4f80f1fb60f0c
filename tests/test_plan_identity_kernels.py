"""Both ways of computing a plan give the recorded plans (tests/data/plan_reference.json,
as test_plan_identity.py checks them): in numpy, as a process that has not loaded numba
plans (`microdex plan`), and with the compiled kernels (microdex.kernels), as one that has
(a simulation, a campaign's worker, the web server). The test session itself may have
loaded numba (test_plan_identity.py then sees the compiled plans only), so each case is
fingerprinted here both ways."""

from __future__ import annotations

import json

import pytest
from plan_fingerprint import CASES, REFERENCE, fingerprint

REF = json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_way_gives_the_recorded_plan(kernels_path: str, name: str) -> None:
    got = fingerprint(name)
    for key in sorted(set(REF[name]) | set(got)):
        assert got.get(key) == REF[name].get(key), f"{name} ({kernels_path}): {key} changed"
