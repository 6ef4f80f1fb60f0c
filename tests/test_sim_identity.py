"""The speed-ups of the simulator's and the campaign's hot paths (issue 15) give the same
numbers as the code before them: fingerprints (sample counts, events, final poses, sums of
every trace array, modes, verdicts, a seeded campaign's table) recorded with that code in
tests/data/sim_reference.json (regenerate only for a deliberate change of the physics or
the plans: re-recorded for TURNING_SHARE 0.6 -> 0.9, the same samples, event kinds, final
poses and verdicts, the event times earlier and the rect_300x150 trace sums within 3e-9
relative, from the event bisection's time tolerance on shorter steps). Floats are compared
to 1e-12 relative; today's code reproduces them exactly."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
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


def test_compiled_blocks_carry_most_samples(monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner's paper_220 plan is stepped mostly in compiled blocks (sim/fast.py): the
    speed of the simulator rests on it, and a change of `fast.blockable` that sent every
    sample back to Python would keep the numbers but lose the speed."""
    from microdex.planning import plan
    from microdex.sim import fast, simulate_plan

    p = plan(_paper220_scene())
    rows = [0]
    run_block = fast.run_block

    def counted(*args: Any) -> Any:
        got = run_block(*args)
        rows[0] += len(got[0])
        return got

    monkeypatch.setattr(fast, "run_block", counted)
    tr = simulate_plan(p, seed=3)
    held = int(np.sum(tr.substrate != "stuck") + np.sum(np.any(tr.mode != "free", axis=1)
                                                         & (tr.substrate == "stuck")))
    assert rows[0] >= 0.8 * held, (rows[0], held, len(tr.t))


def test_noise_recursion_is_the_ornstein_uhlenbeck_step() -> None:
    """fast.recursion: e[0] = k[0], e[t] = rho e[t-1] + sqrt(1 - rho^2) k[t]; with constant
    rho its variance stays that of the kicks (the stationary process of
    perturb.travel_correlated_error), and rho = 0 passes the kicks through."""
    from microdex.sim.fast import recursion

    rng = np.random.default_rng(1)
    kick = rng.normal(0.0, 1.0, size=(20000, 2))
    rho = np.full((19999, 2), 0.9)
    err = recursion(rho, np.sqrt(1 - rho**2), kick)
    assert err[0].tolist() == kick[0].tolist()
    assert err[1, 0] == 0.9 * kick[0, 0] + math.sqrt(1 - 0.81) * kick[1, 0]
    assert abs(err.std() - 1.0) < 0.05
    lag1 = np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]
    assert abs(lag1 - 0.9) < 0.02
    zero = recursion(np.zeros_like(rho), np.ones_like(rho), kick)
    assert np.array_equal(zero, kick)


def _paper220_scene() -> Any:
    from microdex.io import load_scene

    return load_scene(Path(__file__).resolve().parents[1] / "examples" / "paper_220um.toml")
