"""Benchmark: the paper_220 plan timed with other shares of the acceleration for the turning
fingers' axes (`timing.TURNING_SHARE`, 0.9) and run on the default simulated station for
seeds 0..N-1, as `microdex run PLAN --seed S` runs it (bench_robust_station.py): grasp to
place, execution against its lower bound, and how many seeds end at the target, with the
first failures. Not timed: it asks what a faster turn costs on the digital twin.

    .venv/bin/python benchmarks/bench_turning_share.py [--seeds 300] [--shares 0.6,0.75,0.9]
        [--options]   # with the four [task] options of the fast plans (bench_plan.OPTIONS)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from bench_plan import OPTIONS
from bench_robust_station import station_failures

ROOT = Path(__file__).resolve().parents[1]


def run(share: float, options: tuple[str, ...], seeds: range
        ) -> tuple[tuple[float, float, float], dict[int, str]]:
    """(grasp to place, execution, its lower bound) of the plan at `share`, and the seeds of
    `seeds` whose station run fails, each with its failure."""
    import microdex.planning.timing as timing
    from microdex.io import load_scene
    from microdex.planning import plan

    timing.TURNING_SHARE = share  # this job's own process plans at this share only
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    p = plan(scene, dataclasses.replace(scene.task, **dict.fromkeys(options, True)))
    t0, t1 = p.manipulation_span()
    return (t1 - t0, p.execution_time_s, p.execution_time_lower_bound_s), \
        station_failures(p, seeds)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seeds", type=int, default=300)
    ap.add_argument("--shares", default="0.6,0.75,0.9")
    ap.add_argument("--options", action="store_true")
    args = ap.parse_args()
    shares = [float(x) for x in args.shares.split(",")]
    options = OPTIONS if args.options else ()
    workers = os.cpu_count() or 1
    print(f"{workers} cores, load average {os.getloadavg()[0]:.1f} at start")
    with ProcessPoolExecutor(workers, max_tasks_per_child=1) as pool:  # a process a job
        jobs = {(s, k): pool.submit(run, s, options, range(k, args.seeds, workers))
                for s in shares for k in range(workers)}
        for s in shares:
            parts = [jobs[s, k].result() for k in range(workers)]
            g2p, run_s, bound = parts[0][0]
            failed = {seed: why for _, f in parts for seed, why in f.items()}
            print(f"TURNING_SHARE {s}: grasp to place {g2p:.3f} s, execution {run_s:.3f} s "
                  f"({run_s / bound:.3f}x its bound); {args.seeds - len(failed)}/{args.seeds} "
                  "seeds end at the target")
            for seed, why in sorted(failed.items())[:10]:
                print(f"    seed {seed}: {why}")


if __name__ == "__main__":
    main()
