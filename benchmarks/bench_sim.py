"""Benchmark: simulate the whole paper_220 sequence (Fig. 11) and print the median time.

The sequence is the hand-written one of tests/test_sim_sequences.py (approach, pick-up,
90 deg rotation, regrasp, 90 deg rotation, lowering, release, retract; 5 ms samples),
so the benchmark does not depend on the planner. Target: under 100 ms per sequence.
The planner's plan is also simulated with each fibre law ([model] fibre): the elastica's
target is within 1.5x of the linear law's time; and with each face model ([model] face).

    .venv/bin/python benchmarks/bench_sim.py [--repeat 15]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_sim_sequences import paper220, paper_sequence  # noqa: E402

from microdex.model import ModelOptions  # noqa: E402
from microdex.sim import Perturbation, Trace, simulate_bases, simulate_plan  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    scene = paper220()
    run = paper_sequence(scene)
    cases = {
        "nominal": Perturbation(),
        "stage noise 0.2 um": Perturbation(stage_noise=0.2e-6),
    }
    print(f"paper_220 full sequence: {len(run.t)} samples, {run.t[-1]:.1f} s of motion")
    for name, pert in cases.items():
        report(name, args.repeat, lambda k, pert=pert: simulate_bases(
            run.t, run.base, scene, perturb=pert, seed=k, target_pose=run.target,
            allowed_slip=run.allowed_slip))
    try:  # the planner's own plan, when there is a planner
        from microdex.planning import plan
    except ImportError:
        return
    p = plan(scene)
    print(f"planner's paper_220 plan: {len(p.samples.t)} samples")
    report("planned", args.repeat, lambda k: simulate_plan(p, seed=k))
    slip = Perturbation(friction=0.22)  # slips at the lift and runs on to the end
    report("planned, mu 0.22", args.repeat, lambda k: simulate_plan(p, perturb=slip, seed=k))
    elastic = dataclasses.replace(scene, model=ModelOptions("elastica"))
    pe = plan(elastic)
    report("planned, elastica", args.repeat, lambda k: simulate_plan(pe, seed=k))
    # the ratio from alternated runs, so that the shared machine's load hits both alike
    times: dict[str, list[float]] = {"linear": [], "elastica": []}
    for k in range(args.repeat):
        for name, pl in (("linear", p), ("elastica", pe)):
            t0 = time.perf_counter()
            simulate_plan(pl, seed=k)
            times[name].append(time.perf_counter() - t0)
    ratio = statistics.median(times["elastica"]) / statistics.median(times["linear"])
    print(f"  elastica / linear time (alternated runs, medians): {ratio:.2f} (target <= 1.5)")
    # a face that can peel ([model] face) tests its moment at every sample on the substrate
    peel = dataclasses.replace(scene, model=ModelOptions(face="peel"))
    noise = Perturbation(stage_noise=0.2e-6)
    faces: dict[str, list[float]] = {"rigid": [], "peel": []}
    for k in range(args.repeat):
        for name, sc in (("rigid", scene), ("peel", peel)):
            t0 = time.perf_counter()
            simulate_plan(p, sc, perturb=noise, seed=k)
            faces[name].append(time.perf_counter() - t0)
    ratio = statistics.median(faces["peel"]) / statistics.median(faces["rigid"])
    print(f"  peel / rigid face time, planned, stage noise 0.2 um (alternated runs, medians): "
          f"{ratio:.2f}")


def report(name: str, repeat: int, sim: Callable[[int], Trace]) -> float:
    """Time `repeat` runs, print the median, the rate and the outcome; return the median."""
    times = []
    tr = None
    for k in range(repeat):
        t0 = time.perf_counter()
        tr = sim(k)
        times.append(time.perf_counter() - t0)
    assert tr is not None
    med = statistics.median(times)
    print(f"  {name:20s} median {med * 1e3:7.1f} ms  min {min(times) * 1e3:7.1f} ms  "
          f"{len(tr.t) / med:9.0f} samples/s  events {len(tr.events):3d}  "
          f"outcome {'success' if tr.outcome.success else tr.outcome.cause}")
    return med


if __name__ == "__main__":
    main()
