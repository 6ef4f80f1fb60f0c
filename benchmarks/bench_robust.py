"""Benchmark: the time of `microdex plan examples/paper_220um.toml --robust` (the default
search on the paper's uncertainty) on 2 local processes and on a Dask LocalCluster of 2
single-threaded workers; optionally the chosen plan on the simulated station for seeds
0..N-1 and against the nominal plan on the same draws.

`robust_plan` is what the command calls (its printing aside). Each executor runs
`--repeat` times, alternating, and the medians are printed with the load average (the
machine is shared: the load, not the code, sets much of the time).

    .venv/bin/python benchmarks/bench_robust.py [--repeat 3] [--station-seeds 100]
        [--compare 1000] [--save robust_220.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from microdex.campaign import run_campaign
from microdex.campaign.robust import RobustResult, robust_plan, summary
from microdex.campaign.source import load_campaign
from microdex.io import load_scene
from microdex.planning import plan

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "campaign_paper_220.toml"


def _dask() -> tuple[Any, str]:
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return cluster, cluster.scheduler_address


def station_successes(p: Any, seeds: int) -> list[int]:
    """The seeds (0..seeds-1) of the simulated station where `microdex run` fails."""
    from microdex.station.clock import ManualClock
    from microdex.station.station import station_from_url
    from microdex.station.twin import DigitalTwin

    failed = []
    for seed in range(seeds):
        st = station_from_url("sim", clock=ManualClock(), seed=seed)
        if not DigitalTwin(p.scene, st, refresh=0).run(p, period=0.01).trace.outcome.success:
            failed.append(seed)
    return failed


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--station-seeds", type=int, default=0)
    ap.add_argument("--compare", type=int, default=0,
                    help="trials of the spec's seed for the robust and the nominal plan")
    ap.add_argument("--save", default="")
    args = ap.parse_args()
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    times: dict[str, list[float]] = {"2 processes": [], "dask LocalCluster(2)": []}
    cluster, address = (None, "") if args.no_dask else _dask()
    last: RobustResult | None = None
    try:
        for _ in range(args.repeat):
            for name in times:
                if name.startswith("dask") and cluster is None:
                    continue
                load = os.getloadavg()[0]
                t = time.perf_counter()
                last = robust_plan(scene, SPEC, workers=2, scheduler=address
                                   if name.startswith("dask") else None)
                times[name].append(time.perf_counter() - t)
                print(f"{name}: {times[name][-1]:.1f} s (load {load:.1f}); {summary(last)}")
    finally:
        if cluster is not None:
            cluster.close()
    for name, ts in times.items():
        if ts:
            print(f"median {name}: {statistics.median(ts):.1f} s over {len(ts)} runs")
    assert last is not None
    if args.save:
        print(f"saved {last.plan.save(args.save)}")
    if args.station_seeds:
        failed = station_successes(last.plan, args.station_seeds)
        print(f"station: {args.station_seeds - len(failed)}/{args.station_seeds} seeds "
              f"succeed; failed: {failed}")
    if args.compare:
        spec = replace(load_campaign(SPEC).spec, trials=args.compare)
        for label, p in (("robust", last.plan), ("nominal", plan(scene))):
            r = run_campaign(scene, spec, plan=p, workers=2, progress=False)
            lo, hi = r.interval
            print(f"{label}: {r.successes}/{r.completed} "
                  f"= {r.success_rate:.1%} ({lo:.1%}-{hi:.1%}); causes {r.causes}")


if __name__ == "__main__":
    main()
