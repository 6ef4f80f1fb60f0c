"""The speed-ups of the simulator's and the campaign's hot paths (issue 15) give the same
numbers as the code before them: fingerprints (sample counts, events, final poses, sums of
every trace array, modes, verdicts, a seeded campaign's table) recorded with that code in
tests/data/sim_reference.json (regenerate only for a deliberate change of the physics).
Floats are compared to 1e-12 relative; today's code reproduces them exactly."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from speed_fingerprint import CASES, campaign_rows, fingerprint, trace_of

REF = json.loads((Path(__file__).parent / "data" / "sim_reference.json").read_text())
REL = 1e-12


def same(a: Any, b: Any, path: str = "") -> None:
    """Assert that two fingerprints agree: floats to REL, everything else exactly."""
    if isinstance(a, float) or isinstance(b, float):
        assert a is not None and b is not None, path
        assert math.isclose(a, b, rel_tol=REL, abs_tol=1e-300), f"{path}: {a!r} != {b!r}"
    elif isinstance(a, dict):
        assert sorted(a) == sorted(b), path
        for k in a:
            same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same(x, y, f"{path}[{i}]")
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("name", CASES)
def test_trace_unchanged(name: str) -> None:
    tr, bases = trace_of(name)
    ref = REF[name]
    assert bases == ref["bases"], (
        f"{name}: the planner's bases changed, so the simulator cannot be compared: if that "
        "change is deliberate, record the reference again (python tests/speed_fingerprint.py)")
    same(fingerprint(tr, bases), ref, name)


def test_campaign_table_unchanged() -> None:
    same(campaign_rows(), REF["campaign"], "campaign")


def test_fingerprint_sees_a_change() -> None:
    """The comparison is sharp: a change of 1e-9 relative in one float is caught."""
    ref = REF["sequence"]
    bumped = json.loads(json.dumps(ref))
    bumped["final"][0] *= 1 + 1e-9
    with pytest.raises(AssertionError):
        same(bumped, ref)
