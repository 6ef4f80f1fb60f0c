"""Benchmark: campaign throughput (trials per second) with 1 and 2 local workers, with and
without the output folder's incremental writing (one Parquet part per finished chunk).

Runs the same seeded campaign on the paper_220 nominal plan (planned once) `--repeat` times
per worker count and mode, the two modes alternating (so that they share the machine's
load), and prints the medians. The default spec keeps to parameters where a
trial takes 0.1-0.7 s (friction >= 0.25, adhesion, yield strength, small calibration error,
0.05 um stage noise), so the figure measures the campaign machinery and the simulator's
ordinary speed, not its rare slow cases. 1 worker runs inline; 2 workers start a process
pool (the start-up is included: it is part of what a user waits for).

    .venv/bin/python benchmarks/bench_campaign.py [--trials 64] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from microdex.campaign import (
    CampaignFolder,
    CampaignResult,
    run_campaign,
    spec_from_table,
    tables_equal,
)
from microdex.io import load_scene
from microdex.model import Scene
from microdex.planning import Plan, plan

ROOT = Path(__file__).resolve().parents[1]
SPEC = {
    "seed": 11,
    "vary": {
        "friction": {"dist": "uniform", "low": 0.25, "high": 0.4},
        "substrate_adhesion": {"dist": "uniform", "low": "1 kPa", "high": "10 kPa"},
        "yield_strength": {"dist": "uniform", "low": "3 GPa", "high": "7 GPa"},
        "calibration_error": {"dist": "uniform", "low": "0 um", "high": "4 um"},
        "stage_noise": "0.05 um",
    },
}


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--trials", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    nominal = plan(scene)
    spec = {**SPEC, "trials": args.trials}
    print(f"campaign on paper_220: {args.trials} trials, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f} at start")
    tables = []
    for workers in (1, 2):
        rates: dict[bool, list[float]] = {False: [], True: []}
        for _ in range(args.repeat):
            for parts in (False, True):
                r, wall = _timed(scene, spec, workers, nominal, parts)
                rates[parts].append(r.completed / wall)
                tables.append(r.table)
        for parts in (False, True):
            v = rates[parts]
            print(f"  {workers} worker{'s' if workers > 1 else ' '}, "
                  f"{'parts written' if parts else 'no folder    '}: median "
                  f"{statistics.median(v):6.2f} trials/s  (runs: "
                  + ", ".join(f"{x:.2f}" for x in v) + ")")
    same = all(tables_equal(tables[0], t) for t in tables[1:])
    print(f"  identical tables across runs and worker counts: {same}")
    print(f"  load average {os.getloadavg()[0]:.1f} at the end (shared machine: compare ratios)")


def _timed(scene: Scene, spec: dict[str, Any], workers: int, nominal: Plan,
           parts: bool) -> tuple[CampaignResult, float]:
    """One campaign and its wall time; with `parts`, into a fresh output folder (the final
    files, the same in both modes, are not written)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        if not parts:
            r = run_campaign(scene, spec, workers=workers, plan=nominal, progress=False)
            return r, time.perf_counter() - t0
        with CampaignFolder.open(Path(tmp) / "c", spec_from_table(spec)) as f:
            r = run_campaign(scene, spec, workers=workers, plan=nominal, progress=False,
                             on_rows=f.append)
        return r, time.perf_counter() - t0


if __name__ == "__main__":
    main()
