"""The Plan: timed finger-base trajectories with the intended state, phases and checks."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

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
from microdex.model import Pose, Scene, Task
from microdex.planning.checks import Check
from microdex.reprs import FINGER_COLOURS, OBJECT_COLOUR, deg, html_block, html_table, svg_figure

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Phase:
    """A named stretch of the plan and the fingers (1-3) in contact during it."""

    name: str
    t_start: float
    t_end: float
    fingers: tuple[int, ...]


@dataclass(frozen=True)
class Samples:
    """The plan's samples: t (N,), base (N,3,2), object_pose (N,3), contact_point and force
    (N,3,2; contact NaN where a finger is free). Work frame, SI units."""

    t: Array
    base: Array
    object_pose: Array
    contact_point: Array
    force: Array


@dataclass(frozen=True)
class Plan:
    """A complete, timed manipulation plan for the three finger bases."""

    scene: Scene
    task: Task
    phases: tuple[Phase, ...]
    samples: Samples
    checks: tuple[Check, ...]
    execution_time_s: float
    execution_time_lower_bound_s: float
    gait: dict[str, Any]
    robust: dict[str, Any] | None = None  # robust planning's record (campaign/robust.py)

    @property
    def target_pose(self) -> Array:
        """The object's intended final pose (x, y, theta)."""
        return self.samples.object_pose[-1]

    def manipulation_span(self) -> tuple[float, float]:
        """From the start of the grasp to the end of the place: the span of the paper's
        Table III (its 14 s and per-axis ranges)."""
        start = next((p.t_start for p in self.phases if p.name == "grasp"), 0.0)
        end = next((p.t_end for p in reversed(self.phases) if p.name in ("place", "translate",
                                                                          "rotate")),
                   float(self.samples.t[-1]))
        return start, end

    def ranges(self) -> dict[str, dict[str, float]]:
        """Each finger's manipulation range per axis (max - min of its base over the
        grasp-to-place span, as in the paper's Table III), micrometres."""
        t0, t1 = self.manipulation_span()
        sel = (self.samples.t >= t0) & (self.samples.t <= t1)
        b = self.samples.base[sel]
        return {f"finger{i + 1}": {"x_um": float(np.ptp(b[:, i, 0]) * 1e6),
                                   "y_um": float(np.ptp(b[:, i, 1]) * 1e6)} for i in range(3)}

    def __repr__(self) -> str:
        dx, dy = self.task.translation
        failed = [c.rule for c in self.checks if not c.ok and not c.warning]
        warned = [c.rule for c in self.checks if not c.ok and c.warning]
        checks = ("failed: " + ", ".join(failed) if failed else
                  "warning: " + ", ".join(warned) if warned else "all checks ok")
        regrasps = len(self.gait.get("regrasps", []))
        return (f"Plan(rotate {deg(self.task.rotation)}, translate ({dx * 1e6:.4g}, "
                f"{dy * 1e6:.4g}) µm; {len(self.phases)} phases, "
                f"{regrasps} regrasp{'' if regrasps == 1 else 's'}; {self.execution_time_s:.3g} s "
                f"(≥ {self.execution_time_lower_bound_s:.3g} s); {len(self.checks)} checks, "
                f"{checks}; {len(self.samples.t)} samples)")

    def _repr_html_(self) -> str:
        """Phases, checks and the finger base paths with the object at start and end."""
        phases = html_table([(p.name, f"{p.t_start:.3f}", f"{p.t_end:.3f}",
                              ", ".join(map(str, p.fingers)) or "-") for p in self.phases],
                            ("phase", "t start (s)", "t end (s)", "fingers"),
                            caption=f"Plan: {self.execution_time_s:.3g} s")
        rows = []
        for c in self.checks:
            scale, unit = c.display()
            rows.append((c.rule, c.equation, f"{c.value * scale:.4g}{unit}",
                         f"{'≤' if c.upper else '≥'} {c.limit * scale:.4g}{unit}",
                         "ok" if c.ok else "WARNING" if c.warning else "NO"))
        checks = html_table(rows, ("rule", "eq.", "value", "limit", ""), caption="Checks")
        pts = self.scene.body.points
        outlines = [(Pose(*map(float, pose)).to_world(pts), OBJECT_COLOUR)
                    for pose in (self.samples.object_pose[0], self.samples.object_pose[-1])]
        bases = [(self.samples.base[:, i], FINGER_COLOURS[i]) for i in range(3)]
        return html_block(phases, checks, svg_figure(outlines, bases))

    def to_json(self) -> dict[str, Any]:
        """The versioned plan file as a JSON-ready mapping."""
        scene_dict = scene_to_dict(self.scene)
        contact = [[None if math.isnan(c[0]) else [float(c[0]), float(c[1])] for c in row]
                   for row in self.samples.contact_point]
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "scene": scene_dict,
            "task": scene_to_dict(_with_task(self.scene, self.task))["task"],
            "phases": [{"name": p.name, "t_start": p.t_start, "t_end": p.t_end,
                        "fingers": list(p.fingers)} for p in self.phases],
            "samples": {
                "t": self.samples.t.tolist(),
                "base": self.samples.base.tolist(),
                "object_pose": self.samples.object_pose.tolist(),
                "contact_point": contact,
                "force": self.samples.force.tolist(),
            },
            "execution_time_s": self.execution_time_s,
            "execution_time_lower_bound_s": self.execution_time_lower_bound_s,
            "manipulation_range": self.ranges(),
            "manipulation_time_s": float(np.subtract(*self.manipulation_span()[::-1])),
            "gait": self.gait,
            "checks": [c.to_json() for c in self.checks],
            **({} if self.robust is None else {"robust": copy.deepcopy(self.robust)}),
        }

    def save(self, path: str | Path) -> Path:
        """Write the plan file atomically (complete or not at all)."""
        return write_json_atomic(path, self.to_json())


def _with_task(scene: Scene, task: Task) -> Scene:
    from dataclasses import replace

    return replace(scene, task=task)


def load_plan(path: str | Path) -> Plan:
    """Read a plan file written by `Plan.save`, checked completely (io.plan_file); a
    malformed file is an InputError naming the field, the value and the rule."""
    return _from_file(load_plan_file(path))


def plan_from_json(d: Any) -> Plan:
    """Rebuild a Plan from its JSON mapping, checking every field as `load_plan` does."""
    if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise InputError("plan.format", got, f"must be '{PLAN_FORMAT}'")
    return _from_file(check_plan_document(d))


def _from_file(f: PlanFile) -> Plan:
    phases = tuple(Phase(*p) for p in f.phases)
    checks = tuple(Check(*c) for c in f.checks)
    samples = Samples(f.t, f.base, f.object_pose, f.contact_point, f.force)
    return Plan(f.scene, f.scene.task, phases, samples, checks, f.execution_time_s,
                f.execution_time_lower_bound_s, f.gait, f.robust)
