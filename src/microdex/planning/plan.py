"""The Plan: timed finger-base trajectories with the intended state, phases and checks.

Plain data: its file is written and read by `microdex.io.plans`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.model import FINGER_COUNT, Pose, Scene, Task
from microdex.planning.checks import Check
from microdex.planning.summary import GaitSummary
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
    gait: GaitSummary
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
                                   "y_um": float(np.ptp(b[:, i, 1]) * 1e6)}
                for i in range(FINGER_COUNT)}

    def __repr__(self) -> str:
        dx, dy = self.task.translation
        failed = [c.rule for c in self.checks if not c.ok and not c.warning]
        warned = [c.rule for c in self.checks if not c.ok and c.warning]
        checks = ("failed: " + ", ".join(failed) if failed else
                  "warning: " + ", ".join(warned) if warned else "all checks ok")
        regrasps = len(self.gait.regrasps)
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
        bases = [(self.samples.base[:, i], FINGER_COLOURS[i]) for i in range(FINGER_COUNT)]
        return html_block(phases, checks, svg_figure(outlines, bases))

    def to_json(self) -> dict[str, Any]:
        """The versioned plan file as a JSON-ready mapping (`microdex.io.plans.plan_to_json`)."""
        from microdex.io.plans import plan_to_json

        return plan_to_json(self)

    def save(self, path: str | Path) -> Path:
        """Write the plan file atomically (`microdex.io.plans.save_plan`)."""
        from microdex.io.plans import save_plan

        return save_plan(self, path)
