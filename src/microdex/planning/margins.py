"""Margins against the stages' relative positioning error: (2) and the cone (5) of the
grips, and the supports' gaps, checked as warnings (the plan is made, and says so before
anything moves)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.design import rules
from microdex.mechanics import stiffness
from microdex.mechanics.fibre import scene_fibre_law
from microdex.model import Scene
from microdex.planning.checks import Check

Array = NDArray[np.float64]


def relative_error(scene: Scene) -> float:
    """Two standard deviations of the two gripping stages' relative error, 2 sqrt(2) sigma."""
    return rules.stage_relative_error(scene.stages.sigma)


def secant_stiffness(scene: Scene, force: float) -> float:
    """The fibre law's F / |d| at `force` (k for the linear law), fibre law (1)."""
    law = scene_fibre_law(scene)
    if law.kind == "linear" or force <= 0:
        return stiffness(scene.finger)
    return force / float(law.bending(force))


def demanded_grasp_force(scene: Scene, margin: float = 1.0) -> float:
    """Normal grasp force per finger that lifts despite the stages' relative error, from (2):
    margin F_ad / (2 mu) + k e (1 / (2 mu) + 1 / 2), with the secant stiffness at that force
    (a fixed point for a non-linear law, found by iteration)."""
    error, mu, pull_off = relative_error(scene), scene.contact.friction, scene.substrate_pull_off()
    n, k = 0.0, stiffness(scene.finger)
    for _ in range(50):  # the secant stiffness varies slowly with the force: converges fast
        prev, n = n, rules.grasp_normal_force_with_errors(pull_off, mu, k, error, margin)
        if abs(n - prev) <= 1e-12 * n:
            break
        k = secant_stiffness(scene, n)
    return n


def stage_error_checks(scene: Scene, grasp_force: float, rotation_force: float,
                       cone_margin: Array | None, regrasps: bool,
                       support_gap: float) -> list[Check]:
    """Warnings when a margin is below what the relative stage error demands: the grasp
    force against (2) with errors, the least gap of two supports (m) against e itself (two
    tip holders on their own stages), the rotation grip's least cone margin mu N - |T| (N,
    `cone_margin`, None without rotation) against k e (1 + mu) / 2 (5), and with regrasps
    that margin against the finger pull-off mu A plus the same term (5)."""
    mu, e = scene.contact.friction, relative_error(scene)
    checks = [Check("grasp force with stage error", "(2)", grasp_force,
                    demanded_grasp_force(scene), "N", upper=False, warning=True),
              Check("support clearance with stage error", "", support_gap, e, "m",
                    upper=False, warning=True)]
    if cone_margin is None or cone_margin.size == 0:
        return checks
    demand = rules.stage_error_margin(secant_stiffness(scene, rotation_force), mu, e)
    least = float(cone_margin.min())
    checks.append(Check("rotation cone margin with stage error", "(5)", least, demand, "N",
                        upper=False, warning=True))
    if regrasps:
        checks.append(Check("regrasp margin with stage error", "(5)", least,
                            mu * scene.contact.finger_pull_off + demand, "N",
                            upper=False, warning=True))
    return checks


def margin_warnings(doc: dict[str, Any]) -> list[str]:
    """One line per failed warning check of a plan document (its "checks" list)."""
    out = []
    checks = doc.get("checks")
    for c in checks if isinstance(checks, list) else []:
        if not (isinstance(c, dict) and c.get("warning") is True and c.get("ok") is False):
            continue
        chk = Check(str(c.get("rule")), str(c.get("equation")), _num(c.get("value")),
                    _num(c.get("limit")), str(c.get("unit", "")), c.get("upper") is not False,
                    True)
        out.append(f"{' '.join(filter(None, (chk.rule, chk.equation)))}: {chk.message()}")
    return out


def _num(x: Any) -> float:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else float("nan")
