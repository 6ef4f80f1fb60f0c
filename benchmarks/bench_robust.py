"""Benchmark: the time of `microdex plan examples/paper_220um.toml --robust` (the default
search on the paper's uncertainty) on 2 local processes and on a Dask LocalCluster of 2
single-threaded workers, against the search of an older revision in the same run;
optionally the chosen plan on the simulated station for seeds 0..N-1 and against the
nominal plan on the same draws.

`robust_plan` is what the command calls (its printing aside). `--baseline REV` loads
campaign/robust.py of git revision REV (default c0a7c0c, before the search kept its pool)
beside today's, both on today's `default_space`; every (code, executor) pair runs
`--repeat` times, alternating, and the medians are printed with the ratio old / new and
the load average of each run (the machine is shared: the load, not the code, sets much of
the time).

    .venv/bin/python benchmarks/bench_robust.py [--repeat 3] [--baseline REV | --no-baseline]
        [--no-dask] [--station-seeds 100] [--compare 1000] [--save robust_220.json]
    .venv/bin/python benchmarks/bench_robust.py --pool-starts [--repeat 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any

from bench_robust_station import station_failures

from microdex.campaign import run_campaign
from microdex.campaign.robust import RobustResult, default_space, robust_plan, summary
from microdex.campaign.source import load_campaign
from microdex.io import load_scene
from microdex.planning import plan

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "campaign_paper_220.toml"
BASELINE = "c0a7c0c"  # the search that started a pool and shipped a payload per rung


def _dask() -> tuple[Any, str]:
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return cluster, cluster.scheduler_address


def _baseline(rev: str) -> Callable[..., RobustResult]:
    """`robust_plan` of campaign/robust.py at git revision `rev` (on today's package)."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:src/microdex/campaign/"
                           "robust.py"], check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "robust_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("robust_baseline", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["robust_baseline"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module.robust_plan


def pool_starts(scene: Any, repeat: int) -> None:
    """Three rungs of 2 trials on a new pool each (the old search) and on one kept pool."""
    from microdex.campaign.execute import execute, local_pool
    from microdex.campaign.worker import Payload

    p = plan(scene)
    payload = Payload(p, replace(load_campaign(SPEC).spec, trials=100), (p,) * 23)
    runs: dict[str, list[tuple[float, float]]] = {"a pool per rung": [], "one kept pool": []}
    for _ in range(repeat):
        for name, runs_of in runs.items():
            load, t = os.getloadavg()[0], time.perf_counter()
            kept = name == "one kept pool"
            with local_pool(payload, 2) if kept else nullcontext() as pool:
                for _rung in range(3):  # without a kept pool, each call starts its own
                    execute(payload, workers=2, progress=False, indices=[4, 5], pool=pool)
            runs_of.append((time.perf_counter() - t, load))
    for name, got in runs.items():
        loads = ", ".join(f"{ld:.1f}" for _, ld in got)
        print(f"pool start-up, {name}: median {statistics.median(w for w, _ in got):.2f} s "
              f"for 3 rungs of 2 trials (load {loads})")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--baseline", default=BASELINE, help="git revision of the old search")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--station-seeds", type=int, default=0)
    ap.add_argument("--compare", type=int, default=0,
                    help="trials of the spec's seed for the robust and the nominal plan")
    ap.add_argument("--save", default="")
    ap.add_argument("--pool-starts", action="store_true",
                    help="only time the pool's start-up: a pool per rung against one kept")
    args = ap.parse_args()
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    if args.pool_starts:
        pool_starts(scene, args.repeat)
        return
    codes = {"new": robust_plan}
    if not args.no_baseline:
        codes[f"old {args.baseline}"] = _baseline(args.baseline)
    space = default_space(scene)  # today's: the old code searches the same candidates
    cluster, address = (None, "") if args.no_dask else _dask()
    executors = {"2 processes": None} | ({} if cluster is None else
                                         {"dask LocalCluster(2)": address})
    times: dict[tuple[str, str], list[tuple[float, float]]] = {
        (c, e): [] for c in codes for e in executors}
    last: RobustResult | None = None
    try:
        for _ in range(args.repeat):
            for (code, name), runs in times.items():
                load = os.getloadavg()[0]
                t = time.perf_counter()
                r = codes[code](scene, SPEC, workers=2, scheduler=executors[name],
                                space=space)
                runs.append((time.perf_counter() - t, load))
                last = r if code == "new" else last
                print(f"{code}, {name}: {runs[-1][0]:.1f} s (load {load:.1f}); {summary(r)}")
    finally:
        if cluster is not None:
            cluster.close()
    for (code, name), runs in times.items():
        med = statistics.median(w for w, _ in runs)
        loads = ", ".join(f"{ld:.1f}" for _, ld in runs)
        ratio = ""
        if code != "new":
            new = statistics.median(w for w, _ in times[("new", name)])
            ratio = f"; old / new {med / new:.2f}"
        print(f"median {code}, {name}: {med:.1f} s over {len(runs)} runs (load {loads}){ratio}")
    assert last is not None
    if args.save:
        print(f"saved {last.plan.save(args.save)}")
    if args.station_seeds:
        failed = station_failures(last.plan, range(args.station_seeds))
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
