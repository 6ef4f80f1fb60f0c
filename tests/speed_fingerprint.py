"""Fingerprints of simulator and campaign outputs, for test_sim_identity.py: the speed-ups
of the hot paths (issue 15) must give the same numbers as the code before them."""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from test_sim_sequences import paper220, paper_sequence

from microdex.io import load_scene
from microdex.sim import Perturbation, Trace, simulate_bases, simulate_plan

ROOT = Path(__file__).resolve().parents[1]
PLANNED = ("paper_220um", "su8_400um", "rect_300x150um", "hexagon_120um")
NOISY = Perturbation(stage_noise=0.3e-6, friction=0.3)
ELASTICA = ("paper_220um_elastica", "paper_220um_elastica_noise")
"""The planner's paper_220 plan with the elastica ([model] fibre), simulated with it."""
CASES = ("sequence", "sequence_noise", "sequence_mu022",
         *PLANNED, *(f"{n}_noise" for n in PLANNED), *ELASTICA)
CAMPAIGN = {"seed": 7, "trials": 16, "vary": {
    "young_modulus": {"dist": "uniform", "low": "200 GPa", "high": "600 GPa"},
    "friction": {"dist": "uniform", "low": 0.2, "high": 0.4},
    "substrate_adhesion": {"dist": "uniform", "low": "0 kPa", "high": "10 kPa"},
    "finger_pull_off": {"dist": "uniform", "low": "0 uN", "high": "40 uN"},
    "stage_noise": "0.375 um"}}


def trace_of(name: str) -> tuple[Trace, str]:
    """The trace of case `name` and the digest of the bases it simulated."""
    if name.startswith("sequence"):
        sc = paper220()
        run = paper_sequence(sc)
        pert = {"sequence": None, "sequence_noise": Perturbation(stage_noise=0.2e-6),
                "sequence_mu022": Perturbation(friction=0.22)}[name]
        tr = simulate_bases(run.t, run.base, sc, perturb=pert, seed=1,
                            target_pose=run.target, allowed_slip=run.allowed_slip)
        return tr, _digest(run.base)
    from microdex.planning import plan

    scene = name.removesuffix("_noise").removesuffix("_elastica")
    sc = load_scene(ROOT / "examples" / f"{scene}.toml")
    if "_elastica" in name:
        sc = replace(sc, model=replace(sc.model, fibre="elastica"))
    p = plan(sc)
    if name.endswith("_noise"):
        return simulate_plan(p, seed=5, perturb=NOISY), _digest(p.samples.base)
    return simulate_plan(p, seed=3), _digest(p.samples.base)


def _digest(a: Any) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()


def _f(v: Any) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v


def fingerprint(tr: Trace, bases: str) -> dict[str, Any]:
    """Sample count, events, final pose, sums of every array, mode counts, verdict."""
    sums = {name: [_f(np.nansum(np.abs(a[..., j]))) for j in range(a.shape[-1])]
            for name, a in (("pose", tr.obj_pose), ("base", tr.base), ("tip", tr.tip),
                            ("contact", tr.contact), ("force", tr.force))}
    modes = {str(m): int(c) for m, c in zip(*np.unique(tr.mode, return_counts=True),
                                             strict=True)}
    subs = {str(m): int(c) for m, c in zip(*np.unique(tr.substrate, return_counts=True),
                                            strict=True)}
    return {"bases": bases, "samples": len(tr.t), "t_sum": float(tr.t.sum()),
            "events": [[e.kind, e.finger, e.t] for e in tr.events],
            "final": [float(v) for v in tr.obj_pose[-1]], "sums": sums, "modes": modes,
            "substrate": subs, "success": bool(tr.outcome.success),
            "cause": tr.outcome.cause, "unresolved": list(tr.unresolved)}


def campaign_rows(workers: int = 1) -> dict[str, list[Any]]:
    """The table of a small seeded campaign on paper_220's plan, column by column."""
    from microdex.campaign import run_campaign

    sc = load_scene(ROOT / "examples" / "paper_220um.toml")
    table = run_campaign(sc, CAMPAIGN, workers=workers, progress=False).table
    cols = {}
    for name in table.column_names:
        vals = table[name].to_pylist()
        cols[name] = [_f(v) if isinstance(v, float) else v for v in vals]
    return cols


def record(path: Path = ROOT / "tests" / "data" / "sim_reference.json") -> None:
    """Write the reference of every case and the campaign (only after a deliberate change of
    the planner's bases or of the physics, with the simulator otherwise unchanged)."""
    import json

    ref: dict[str, Any] = {name: fingerprint(*trace_of(name)) for name in CASES}
    ref["campaign"] = campaign_rows()
    path.write_text(json.dumps(ref, indent=1) + "\n")


if __name__ == "__main__":
    record()
