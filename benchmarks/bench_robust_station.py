"""Benchmark: `microdex run` of a plan on the default simulated station for seeds 0..N-1 (the
count that succeed, and each failure's cause, time, finger and phase from its run).

The plan is a plan file, or else the robust paper_220 plan made here (`microdex plan
examples/paper_220um.toml --robust`, 2 processes). What runs per seed is what `microdex run
PLAN --seed S` runs on the `sim` station: the plan executed on the station (manual clock,
control period 0.01 s) and its digital twin simulating the object under the measured bases.

    .venv/bin/python benchmarks/bench_robust_station.py [PLAN.json] [--seeds 100]
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def station_failures(p: Any, seeds: range) -> dict[int, str]:
    """The seeds where the station run of `p` fails, with the failure's first line."""
    from microdex.station.clock import ManualClock
    from microdex.station.station import station_from_url
    from microdex.station.twin import DigitalTwin

    failed = {}
    for seed in seeds:
        st = station_from_url("sim", clock=ManualClock(), seed=seed)
        trace = DigitalTwin(p.scene, st, refresh=0).run(p, period=0.01).trace
        if not trace.outcome.success:
            failed[seed] = f"{trace.describe().splitlines()[0]} ({_phase(p, trace)})"
    return failed


def _phase(p: Any, trace: Any) -> str:
    t = trace.outcome.failure.t if trace.outcome.failure is not None else float("nan")
    return next((ph.name for ph in p.phases if ph.t_start <= t <= ph.t_end), "?")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("plan", nargs="?", default="")
    ap.add_argument("--seeds", type=int, default=100)
    args = ap.parse_args()
    if args.plan:
        from microdex.io import load_plan

        p = load_plan(args.plan)
    else:
        from microdex.campaign.robust import robust_plan, summary

        r = robust_plan(ROOT / "examples" / "paper_220um.toml", workers=2)
        print(f"{summary(r)} (load {os.getloadavg()[0]:.1f})")
        p = r.plan
    load, t = os.getloadavg()[0], time.perf_counter()
    failed = station_failures(p, range(args.seeds))
    for seed, why in failed.items():
        print(f"seed {seed}: {why}")
    causes = Counter(why.split(" at ")[0] for why in failed.values())
    print(f"station: {args.seeds - len(failed)}/{args.seeds} seeds succeed; failed "
          f"{sorted(failed)}; {dict(causes)}; {time.perf_counter() - t:.0f} s "
          f"(load {load:.1f} to {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
