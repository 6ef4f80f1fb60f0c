"""Fingerprints of planner outputs, for test_plan_identity.py: the planner's speed-ups
(issue 15) must give the same plans as the code before them (c0a7c0c).

The geometry (samples vs index: bases, object poses, contacts, forces; the phase order and
fingers; the checks) and the time law (sample times, phase times, execution time and its
bound) are digested separately, so that a change of the time law (timing.py) shows as
such and leaves the geometry comparable."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from microdex.errors import PlanningError
from microdex.io import load_scene
from microdex.planning import plan

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "plan_reference.json"
# (example, rotation in degrees or None for the scene's task, translation x in um, release)
CASES: dict[str, tuple[str, float | None, float, bool | None]] = {
    "paper_220": ("paper_220um", None, 0.0, None),
    "paper_220_0": ("paper_220um", 0.0, 0.0, None),
    "paper_220_90_tumble": ("paper_220um", 90.0, 100.0, None),
    "paper_220_90_held": ("paper_220um", 90.0, 0.0, False),
    "paper_220_-180": ("paper_220um", -180.0, 0.0, None),
    "paper_220_360_100um": ("paper_220um", 360.0, 100.0, None),
    "paper_220_720": ("paper_220um", 720.0, 0.0, None),
    "paper_220_270": ("paper_220um", 270.0, 0.0, None),
    "su8_400": ("su8_400um", None, 0.0, None),
    "su8_400_540": ("su8_400um", 540.0, 0.0, None),
    "rect_300x150": ("rect_300x150um", None, 0.0, None),
    "hexagon_120": ("hexagon_120um", None, 0.0, None),
    "pentagon_house": ("pentagon_house", None, 0.0, None),
    "release_low_adhesion": ("release_low_adhesion", None, 0.0, None),
}


def _digest(*arrays: Any) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def fingerprint(name: str) -> dict[str, Any]:
    """Digests of the plan of case `name` (geometry, times), or the refusal's rule."""
    example, degrees, dx_um, release = CASES[name]
    scene = load_scene(ROOT / "examples" / f"{example}.toml")
    task = scene.task
    if degrees is not None:
        task = dataclasses.replace(task, rotation=math.radians(degrees))
    if dx_um:
        task = dataclasses.replace(task, translation=(dx_um * 1e-6, 0.0))
    if release is not None:
        task = dataclasses.replace(task, release=release)
    try:
        p = plan(scene, task)
    except PlanningError as e:
        return {"refused": f"{e.rule} {e.equation}".strip()}
    s = p.samples
    checks = [[c.rule, c.equation, c.value, c.limit, c.unit, c.upper, c.warning]
              for c in p.checks]
    return {
        "samples": len(s.t),
        "phases": [[ph.name, list(ph.fingers)] for ph in p.phases],
        "geometry": _digest(s.base, s.object_pose, s.contact_point, s.force),
        "base_sum": float(np.abs(s.base).sum()),
        "checks": _digest(np.array([c[2:4] for c in checks], dtype=float)),
        "check_rules": [c[0] for c in checks],
        "gait": json.loads(json.dumps(dataclasses.asdict(p.gait))),
        "times": _digest(s.t, np.array([[ph.t_start, ph.t_end] for ph in p.phases])),
        "execution_time_s": p.execution_time_s,
        "execution_time_lower_bound_s": p.execution_time_lower_bound_s,
    }


def record(path: Path = REFERENCE) -> None:
    """Write the reference of every case (only with the code the speed-ups are compared
    against, or after a deliberate change of the plans)."""
    ref = {name: fingerprint(name) for name in CASES}
    path.write_text(json.dumps(ref, indent=1) + "\n")


if __name__ == "__main__":
    record()
