"""Median planning time of the paper's reference case at 180 and 720 degrees and of a
quarter turn placed by a tumble over a corner (90 degrees, 100 um), then the range: every
multiple of 90 degrees up to three turns, on both example squares."""

import dataclasses
import math
import statistics
import time
from collections import Counter
from pathlib import Path

from medians import median_time

from microdex.errors import PlanningError
from microdex.io import load_scene
from microdex.planning import plan

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def median_ms(fn, repeat: int) -> float:
    return median_time(fn, repeat) * 1e3


def reference_case() -> None:
    scene = load_scene(EXAMPLES / "paper_220um.toml")
    plan(scene)  # warm up imports and caches
    for degrees, repeat in ((180, 30), (720, 5)):
        task = dataclasses.replace(scene.task, rotation=math.radians(degrees))
        p = plan(scene, task)
        ms = median_ms(lambda t=task: plan(scene, t), repeat)
        print(f"plan paper_220 {degrees:4d} deg: median {ms:7.2f} ms over {repeat} runs, "
              f"{len(p.samples.t)} samples, execution {p.execution_time_s:.2f} s "
              f"(lower bound {p.execution_time_lower_bound_s:.2f} s)")
    task = dataclasses.replace(scene.task, rotation=math.radians(90), translation=(100e-6, 0.0))
    p = plan(scene, task)
    ms = median_ms(lambda: plan(scene, task), 30)
    print(f"plan paper_220   90 deg placed (tumble), 100 um: median {ms:7.2f} ms over 30 runs, "
          f"{len(p.samples.t)} samples, execution {p.execution_time_s:.2f} s")


def angle_range(name: str, turns: int = 3) -> None:
    """Plan every multiple of 90° in ±turns·360°, with and without a 100 µm translation;
    multiples of 180° are released, the others end held."""
    scene = load_scene(EXAMPLES / f"{name}.toml")
    outcomes: Counter[str] = Counter()
    planned: list[int] = []
    times = []
    for degrees in range(-360 * turns, 360 * turns + 1, 90):
        for dx in (0.0, 100e-6):
            task = dataclasses.replace(scene.task, rotation=math.radians(degrees),
                                       translation=(dx, 0.0), release=degrees % 180 == 0)
            t0 = time.perf_counter()
            try:
                ok = all(c.ok for c in plan(scene, task).checks)
                outcomes["planned" if ok else "failed its checks"] += 1
                if ok:
                    planned.append(degrees)
            except PlanningError as e:
                outcomes[f"refused by {e.rule} {e.equation}".strip()] += 1
            times.append(time.perf_counter() - t0)
    span = f"{min(planned)}..{max(planned)} deg" if planned else "none"
    print(f"range {name}: {dict(outcomes)}; planned {span}; "
          f"median {statistics.median(times) * 1e3:.1f} ms per request")


if __name__ == "__main__":
    reference_case()
    for example in ("paper_220um", "su8_400um"):
        angle_range(example)
