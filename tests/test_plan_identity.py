"""The planner's speed-ups (issue 15) give the same plans as the code before them: digests
of every example plan's samples recorded with c0a7c0c in tests/data/plan_reference.json
(python tests/plan_fingerprint.py; regenerate only for a deliberate change of the plans:
the checks' digests were, for the warning on the supports' gap against the stages' error,
every other digest unchanged; then the times of paper_220_270 and release_low_adhesion, for
a free finger's axes at TRACKING_SHARE in a curved stretch: 8.391 -> 8.378 s and 6.660 ->
6.658 s, every other digest unchanged; then every plan's times, for TURNING_SHARE 0.6 ->
0.9: paper_220 4.812 -> 4.715 s, every geometry digest unchanged).

Geometry (bases, poses, contacts, forces vs sample index, the phases, the checks) and the
time law are compared separately: a change of timing.py's time law shows in
`test_times_unchanged` alone."""

from __future__ import annotations

import json

import pytest
from plan_fingerprint import CASES, REFERENCE, fingerprint

REF = json.loads(REFERENCE.read_text())
TIMES = ("times", "execution_time_s", "execution_time_lower_bound_s")


@pytest.fixture(scope="module")
def now() -> dict[str, dict[str, object]]:
    return {name: fingerprint(name) for name in CASES}


def test_every_case_recorded() -> None:
    assert sorted(REF) == sorted(CASES)
    assert sum("refused" not in v for v in REF.values()) >= 10


@pytest.mark.parametrize("name", sorted(CASES))
def test_geometry_unchanged(now: dict[str, dict[str, object]], name: str) -> None:
    got, ref = now[name], REF[name]
    for key in sorted(set(ref) - set(TIMES)):
        assert got.get(key) == ref[key], f"{name}: {key} changed"


@pytest.mark.parametrize("name", sorted(CASES))
def test_times_unchanged(now: dict[str, dict[str, object]], name: str) -> None:
    got, ref = now[name], REF[name]
    for key in TIMES:
        assert got.get(key) == ref.get(key), f"{name}: {key} changed (timing.py's time law?)"
