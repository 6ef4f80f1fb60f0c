"""Grasp to place of paper_220 at 180° against 1.0 s (issue 15): the planner's time over the
options that exist (rotation and grasp force, park distance, clearance), its path's bound,
and the independent bounds of tests/test_planning_g2p_bound.py (the planner's family at any
forces; any plan at rest only where a contact changes). First, `[task] overlap_free_moves`
(and with `relax_while_rising` too), `simultaneous_hand_over` alone, `blend_lift_and_place`
alone and all four against the default in the same run (paper_220 at 180° and 720°,
su8_400): grasp to place, execution and its lower bound, and the median wall time of `plan`;
then all but the blend at larger rotation forces. Not timed otherwise: the plans' durations.

    .venv/bin/python benchmarks/bench_g2p.py [overlap]
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from bench_timing import pieces, sample_bounds, span_bound  # noqa: E402
from medians import median_time  # noqa: E402
from test_planning_g2p_bound import contact_bound, sequential_bound  # noqa: E402

from microdex.errors import InputError, PlanningError  # noqa: E402
from microdex.io import load_scene  # noqa: E402
from microdex.model import Scene, Task  # noqa: E402
from microdex.planning import plan  # noqa: E402
from microdex.planning.timing import contact_events, rest_points  # noqa: E402

FORCES_UN = [(450, 150), (450, 225), (450, 337), (550, 400), (None, 337)]
"""(grasp force or auto, rotation force) in µN; 600 µN breaks (13a), F_r 400 µN at 450 µN
the regrasp peak."""


def grasp_to_place(scene: Scene, task: Task) -> tuple[float, float, float]:
    """The plan's grasp-to-place time, its path's bound over that span, and the bound of the
    same path stopped only at its contact events (corners rounded: a different path)."""
    p = plan(scene, task)
    t0, t1 = p.manipulation_span()
    segs = pieces(scene, task)
    stops = sample_bounds(segs, rest_points(segs))
    q = p.samples.base.reshape(len(p.samples.t), -1)
    events = sample_bounds(segs, contact_events(segs))
    return (t1 - t0, span_bound(q, p.samples.t, stops, (t0, t1), scene),
            span_bound(q, p.samples.t, events, (t0, t1), scene))


OVERLAP_CASES = [("paper_220um", 180), ("paper_220um", 720), ("su8_400um", 180)]


VARIANTS = [("default", False, False, False, False), ("overlapped", True, False, False, False),
            ("overlapped + relaxed", True, True, False, False),
            ("hand-over", False, False, True, False), ("blended", False, False, False, True),
            ("overlapped + relaxed + hand-over", True, True, True, False),
            ("overlapped + relaxed + blended", True, True, False, True),
            ("all four", True, True, True, True)]
"""(label, overlap_free_moves, relax_while_rising, simultaneous_hand_over,
blend_lift_and_place)"""


def overlap_figures() -> None:
    """Each case by default, with `[task] overlap_free_moves`, with `relax_while_rising`
    too, with `simultaneous_hand_over` or `blend_lift_and_place` alone and with the others,
    planned in the same run."""
    for name, degrees in OVERLAP_CASES:
        scene = load_scene(ROOT / "examples" / f"{name}.toml")
        rows = []
        for label, on, relax, together, blend in VARIANTS:
            task = dataclasses.replace(scene.task, rotation=math.radians(degrees),
                                       overlap_free_moves=on, relax_while_rising=relax,
                                       simultaneous_hand_over=together,
                                       blend_lift_and_place=blend)
            p = plan(scene, task)
            t0, t1 = p.manipulation_span()
            took = median_time(lambda sc=scene, t=task: plan(sc, t), 5)
            run, bound = p.execution_time_s, p.execution_time_lower_bound_s
            rows.append((t1 - t0, run, bound, took))
            print(f"{name} {degrees}°, {label}: grasp to place "
                  f"{t1 - t0:.3f} s, execution {run:.3f} s (lower bound {bound:.3f} s, "
                  f"{run / bound:.3f}x); plan {took * 1e3:.1f} ms (median of 5)")
        (g0, e0, _, c0), *others = rows
        for (label, *_), (g1, e1, _, c1) in zip(VARIANTS[1:], others, strict=True):
            print(f"  {label} / default: grasp to place {g1 / g0:.3f}, execution "
                  f"{e1 / e0:.3f}, plan time {c1 / c0:.2f}")


def larger_rotation_force() -> None:
    """paper_220 at 180° with all three options at F_r 225-400 µN (F_g 450 µN): without the
    4/3 F_r peak a larger F_r passes the regrasp's check; the strokes' bases come closer
    (m >= L + 2R_d - 2F_r/k) but each hand-over moves gap + F_r/k."""
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    for fr in (225, 300, 337, 400):
        for together in (False, True):
            task = dataclasses.replace(scene.task, rotation=math.pi, overlap_free_moves=True,
                                       relax_while_rising=True, simultaneous_hand_over=together,
                                       rotation_force=fr * 1e-6)
            try:
                p = plan(scene, task)
            except PlanningError as e:
                print(f"F_r {fr} µN, simultaneous_hand_over = {str(together).lower()}: "
                      f"refused ({e})")
                continue
            t0, t1 = p.manipulation_span()
            print(f"F_r {fr} µN, simultaneous_hand_over = {str(together).lower()}: grasp to "
                  f"place {t1 - t0:.3f} s, execution {p.execution_time_s:.3f} s (lower bound "
                  f"{p.execution_time_lower_bound_s:.3f} s)")


def main() -> None:
    overlap_figures()
    larger_rotation_force()
    if sys.argv[1:] == ["overlap"]:
        return
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    best = None
    for (fg, fr), park, gap in itertools.product(FORCES_UN, (20e-6, 80e-6), (5e-6, 15e-6)):
        sc = dataclasses.replace(scene, station=dataclasses.replace(
            scene.station, park_distance=park, clearance=gap))
        task = dataclasses.replace(scene.task, rotation_force=fr * 1e-6,
                                   grasp_force=None if fg is None else fg * 1e-6)
        try:
            took, bound, events = grasp_to_place(sc, task)
        except (InputError, PlanningError) as e:
            print(f"F_g {fg} µN, F_r {fr} µN, park {park * 1e6:.0f} µm, clearance "
                  f"{gap * 1e6:.0f} µm: refused ({e})")
            continue
        print(f"F_g {fg or 'auto'} µN, F_r {fr} µN, park {park * 1e6:.0f} µm, clearance "
              f"{gap * 1e6:.0f} µm: grasp to place {took:.3f} s (path bound {bound:.3f} s; "
              f"stopping only at contact events {events:.3f} s)")
        if best is None or took < best[0]:
            best = (took, bound, fg, fr, park, gap)
    assert best is not None
    print(f"best: {best[0]:.3f} s (path bound {best[1]:.3f} s) at F_g {best[2] or 'auto'} µN, "
          f"F_r {best[3]} µN, park {best[4] * 1e6:.0f} µm, clearance {best[5] * 1e6:.0f} µm")
    print(f"bound of the planner's family: {sequential_bound(scene, math.pi, 450e-6, 225e-6):.3f}"
          f" s at 450/225 µN, {sequential_bound(scene, math.pi):.3f} s at any forces; any plan "
          f"at rest only at contact changes: {contact_bound(scene, math.pi):.3f} s")


if __name__ == "__main__":
    main()
