"""Execution time of planned manipulations against their lower bound (issue 15).

For paper_220 at 180° (and 720°, and su8_400): the planned execution time and its lower
bound, grasp to place and its bound, the bound if the plan stopped only at contact events
(corners rounded: a different path, so not a bound on this plan, but on any plan with its
contact changes and axis travels), the rest-to-rest minimum-jerk law the pieces had before
(each piece max(15/8 L/v, sqrt(10/sqrt(3) L/a)) over its largest axis travel L), the
previous law of the curved stretches (half the acceleration kept for turning, `half_share`)
measured in the same run, and the time the time law takes (median). Then the spread of the
ratio over the example scenes at every rotation they plan. With `toppra` installed, the
curved stretches (the rotations) are also timed by TOPP-RA on the same samples.
"""

import dataclasses
import itertools
import math
import time
from pathlib import Path

import numpy as np
from medians import median_time

from microdex.errors import InputError, PlanningError
from microdex.io import load_scene
from microdex.model import Scene, Task
from microdex.planning import plan
from microdex.planning.planner import build_sequence
from microdex.planning.segments import Segment
from microdex.planning.timing import (
    TRACKING_SHARE,
    _slowdown,
    contact_events,
    plan_times,
    rest_points,
    stretch_bound,
    stretch_times,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def pieces(scene: Scene, task: Task) -> list[Segment]:
    """The planner's pieces as the plan keeps them (assemble.plan)."""
    return [s for i, s in enumerate(build_sequence(scene, task).segments)
            if i == 0 or np.ptp(s.base, axis=0).max() > 0]


def sample_bounds(segs: list[Segment], stops: np.ndarray) -> np.ndarray:
    ends = np.cumsum([len(s.s) - (i > 0) for i, s in enumerate(segs)]) - 1
    return np.concatenate([[0], ends[stops]])


def span_bound(q: np.ndarray, t: np.ndarray, bounds: np.ndarray, span: tuple[float, float],
               scene: Scene) -> float:
    """Lower bound of the stretches that lie within the time span."""
    inside = [(i, j) for i, j in itertools.pairwise(bounds)
              if t[i] >= span[0] - 1e-12 and t[j] <= span[1] + 1e-12]
    return sum(stretch_bound(q[i:j + 1], np.array([0, j - i]), scene.stages) for i, j in inside)


def minimum_jerk_time(segs: list[Segment], scene: Scene) -> float:
    v, a = scene.stages.velocity, scene.stages.acceleration
    total = 0.0
    for s in segs:
        travel = float(np.abs(np.diff(s.base.reshape(len(s.s), -1), axis=0)).sum(axis=0).max())
        total += max(15 / 8 * travel / v, math.sqrt(10 / math.sqrt(3) * travel / a))
    return total


def report(name: str, scene: Scene, task: Task) -> None:
    p = plan(scene, task)
    segs = pieces(scene, task)
    t = p.samples.t
    q = p.samples.base.reshape(len(t), -1)
    span = p.manipulation_span()
    stops = sample_bounds(segs, rest_points(segs))
    events = sample_bounds(segs, contact_events(segs))
    g2p_bound = span_bound(q, t, stops, span, scene)
    g2p_events = span_bound(q, t, events, span, scene)
    cost = median_time(lambda: plan_times(segs, scene.stages), 30)
    exe, low = p.execution_time_s, p.execution_time_lower_bound_s
    before = half_share(q, stops, scene)
    print(f"{name}: execution {exe:.3f} s, lower bound {low:.3f} s, ratio {exe / low:.3f} "
          f"(previous curve law {before:.3f} s, {before / low:.3f}); grasp to place "
          f"{span[1] - span[0]:.3f} s (bound {g2p_bound:.3f} s; stopping only at contact "
          f"events {g2p_events:.3f} s); {len(stops) - 1} rest-to-rest stretches of "
          f"{len(segs)} pieces; rest-to-rest minimum jerk {minimum_jerk_time(segs, scene):.3f}"
          f" s; time law {cost * 1e3:.2f} ms median")
    toppra_compare(segs, stops, scene)


def half_share(q: np.ndarray, stops: np.ndarray, scene: Scene) -> float:
    """The plan's duration with its curved stretches timed by the previous law: the speed
    capped at sqrt(a/2 / |dr/dsigma|) (r the unit step in the max norm), sigma speeding up
    and braking at a/2 towards and away from the caps, then the finite-difference slowdown;
    the straight stretches as the plan times them."""
    timed = dataclasses.replace(scene.stages, acceleration=scene.stages.acceleration
                                * TRACKING_SHARE)
    v, a = timed.velocity, timed.acceleration
    dt = np.diff(stretch_times(q, stops, timed))
    for i, j in itertools.pairwise(stops):
        step = np.diff(q[i:j + 1], axis=0)
        dsig = np.abs(step).max(axis=1)
        along = np.concatenate([[0.0], np.cumsum(dsig)])
        if np.abs(q[i:j + 1] - q[i] - np.outer(along / along[-1], q[j] - q[i])).max() \
                <= 1e-9 * along[-1]:
            continue  # straight
        r = step / dsig[:, None]
        bend = np.zeros(len(along))
        bend[1:-1] = np.abs(np.diff(r, axis=0)).max(axis=1) / (0.5 * (dsig[1:] + dsig[:-1]))
        cap = np.minimum(v * v, a / 2 / np.where(bend > 0, bend, 1e-300))
        cap[[0, -1]] = 0.0
        x = (cap[None, :] + a * np.abs(along[:, None] - along[None, :])).min(axis=1)
        law = 2 * dsig / (np.sqrt(x[1:]) + np.sqrt(x[:-1]))
        dt[i:j] = law * _slowdown(law, step.T, np.array([0, j - i]), timed)[0]  # axis by step
    return float(dt.sum())


def spread() -> None:
    """The ratio to the lower bound over every example scene at every rotation it plans."""
    ratios = []
    for path in sorted(EXAMPLES.glob("*.toml")):
        try:
            scene = load_scene(path)
        except InputError:
            continue  # a campaign or design file, not a scene
        for deg in (None, 90, 180, 270, 360, 540, 720):
            task = scene.task if deg is None else dataclasses.replace(
                scene.task, rotation=math.radians(deg))
            try:
                p = plan(scene, task)
            except (InputError, PlanningError):
                continue  # not plannable at this rotation
            ratios.append(p.execution_time_s / p.execution_time_lower_bound_s)
    print(f"{len(ratios)} plans of {EXAMPLES.name}/*.toml at 90°-720°: ratio to the bound "
          f"{min(ratios):.3f}-{max(ratios):.3f}, median {float(np.median(ratios)):.3f}, "
          f"{sum(r <= 1.1 for r in ratios)} within 1.1")


def toppra_compare(segs: list[Segment], stops: np.ndarray, scene: Scene) -> None:
    """The curved stretches timed by TOPP-RA (if installed) against the closed form."""
    try:
        import toppra
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        return
    toppra.setup_logging("WARNING")
    q_all = np.concatenate([s.base.reshape(len(s.s), -1)[1 if i else 0:]
                            for i, s in enumerate(segs)])
    v, a = scene.stages.velocity, scene.stages.acceleration
    ours = theirs = cost = 0.0
    curved = 0
    for i, j in itertools.pairwise(stops):
        q = q_all[i:j + 1]
        sig = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(q, axis=0)).max(axis=1))])
        off = q - q[0] - (q[-1] - q[0]) * (sig / sig[-1])[:, None]
        if np.abs(off).max() <= 1e-9 * sig[-1]:  # straight: the closed form is optimal
            continue
        curved += 1
        ours += float(stretch_times(q, np.array([0, len(q) - 1]), scene.stages)[-1])
        t0 = time.perf_counter()
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.tile([-v, v], (6, 1))),
                            constraint.JointAccelerationConstraint(np.tile([-a, a], (6, 1)))],
                           toppra.SplineInterpolator(sig, q), gridpoints=sig)
        _, sd, _ = inst.compute_parameterization(0, 0)
        cost += time.perf_counter() - t0
        theirs += float((2 * np.diff(sig) / (sd[1:] + sd[:-1])).sum())
    print(f"  {curved} curved stretches at the full limits: closed form {ours:.3f} s, TOPP-RA "
          f"{theirs:.3f} s (its finite-difference limits unchecked) in {cost * 1e3:.1f} ms")


if __name__ == "__main__":
    paper = load_scene(EXAMPLES / "paper_220um.toml")
    report("paper_220 180 deg", paper, paper.task)
    report("paper_220 720 deg", paper,
           dataclasses.replace(paper.task, rotation=math.radians(720)))
    su8 = load_scene(EXAMPLES / "su8_400um.toml")
    report("su8_400 default", su8, su8.task)
    spread()
