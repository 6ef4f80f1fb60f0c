"""Plans to and from plan files (JSON, format "microdex.plan", version 1).

The one plan reader: `load_plan` and `plan_from_json` check every field (io.plan_file) and
build the planner's plain `Plan`; `save_plan` writes it atomically (complete or not at all).
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from microdex.atomic import write_json_atomic
from microdex.errors import InputError
from microdex.io.plan_file import (
    PLAN_FORMAT,
    PLAN_VERSION,
    PlanFile,
    check_plan_document,
    load_plan_file,
)
from microdex.io.scene_file import scene_to_dict
from microdex.planning.checks import Check
from microdex.planning.plan import Phase, Plan, Samples
from microdex.planning.summary import GaitSummary


def plan_to_json(plan: Plan) -> dict[str, Any]:
    """The versioned plan file of `plan` as a JSON-ready mapping."""
    scene_dict = scene_to_dict(plan.scene)
    contact = [[None if math.isnan(c[0]) else [float(c[0]), float(c[1])] for c in row]
               for row in plan.samples.contact_point]
    return {
        "format": PLAN_FORMAT,
        "version": PLAN_VERSION,
        "scene": scene_dict,
        "task": scene_to_dict(replace(plan.scene, task=plan.task))["task"],
        "phases": [{"name": p.name, "t_start": p.t_start, "t_end": p.t_end,
                    "fingers": list(p.fingers)} for p in plan.phases],
        "samples": {
            "t": plan.samples.t.tolist(),
            "base": plan.samples.base.tolist(),
            "object_pose": plan.samples.object_pose.tolist(),
            "contact_point": contact,
            "force": plan.samples.force.tolist(),
        },
        "execution_time_s": plan.execution_time_s,
        "execution_time_lower_bound_s": plan.execution_time_lower_bound_s,
        "manipulation_range": plan.ranges(),
        "manipulation_time_s": float(np.subtract(*plan.manipulation_span()[::-1])),
        "gait": plan.gait.to_json(),
        "checks": [c.to_json() for c in plan.checks],
        **({} if plan.robust is None else {"robust": copy.deepcopy(plan.robust)}),
    }


def save_plan(plan: Plan, path: str | Path) -> Path:
    """Write the plan file atomically (complete or not at all)."""
    return write_json_atomic(path, plan_to_json(plan))


def load_plan(path: str | Path) -> Plan:
    """Read a plan file written by `save_plan`, checked completely (io.plan_file); a
    malformed file is an InputError naming the field, the value and the rule."""
    return plan_from_file(load_plan_file(path))


def plan_from_json(d: Any) -> Plan:
    """Rebuild a Plan from its JSON mapping, checking every field as `load_plan` does."""
    if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise InputError("plan.format", got, f"must be '{PLAN_FORMAT}'")
    return plan_from_file(check_plan_document(d))


def plan_from_file(f: PlanFile) -> Plan:
    """The Plan of a checked plan file (no check repeated)."""
    phases = tuple(Phase(*p) for p in f.phases)
    checks = tuple(Check(*c) for c in f.checks)
    samples = Samples(f.t, f.base, f.object_pose, f.contact_point, f.force)
    return Plan(f.scene, f.scene.task, phases, samples, checks, f.execution_time_s,
                f.execution_time_lower_bound_s, GaitSummary.from_json(f.gait), f.robust)
