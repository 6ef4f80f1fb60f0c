"""Every resting orientation of an object: each edge, the turn that puts it down, whether it
is stable, and its plan time or the rule that refuses it (`microdex plan --orientations`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from microdex.errors import PlanningError
from microdex.model import Scene, Task
from microdex.planning.assemble import plan
from microdex.planning.polygon import rest_rotation


@dataclass(frozen=True)
class Orientation:
    """The object released on `edge` after turning by `turn` (rad, in (-180°, 180°])."""

    edge: int
    turn: float
    stable: bool
    time_s: float | None  # the plan's execution time, None when refused
    refusal: str  # the refusing rule and its numbers, "" when planned

    def line(self) -> str:
        """One line: edge, turn, stable or not, plan time or refusal."""
        head = (f"edge {self.edge}: turn {math.degrees(self.turn):.6g}°, "
                f"{'stable' if self.stable else 'unstable'}, ")
        if self.time_s is not None:
            return head + f"planned in {self.time_s:.3g} s"
        return head + f"refused: {self.refusal}"


def orientations(scene: Scene, task: Task | None = None) -> list[Orientation]:
    """Plan the release on every edge (the task's translation and forces, `rest_edge` = each
    edge in the body's CCW order)."""
    base = task or scene.task
    out = []
    for k in range(len(scene.body.points)):
        t = replace(base, rest_edge=k, rotation=0.0, release=True)
        stable = scene.body.is_stable_on(k)
        try:
            out.append(Orientation(k, rest_rotation(scene.body, k), stable,
                                   plan(scene, t).execution_time_s, ""))
        except PlanningError as e:
            out.append(Orientation(k, rest_rotation(scene.body, k), stable, None, str(e)))
    return out
