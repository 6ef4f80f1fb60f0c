"""Benchmark: the open-loop ceiling of the robust search's space. Every candidate of
`default_space` runs every one of the spec's first N draws (common random numbers); a draw
that no candidate succeeds on cannot succeed open loop for any choice of those parameters.

    .venv/bin/python benchmarks/bench_robust_ceiling.py [--draws 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from microdex.campaign.execute import execute
    from microdex.campaign.robust import candidate_plans, default_space
    from microdex.campaign.source import load_campaign
    from microdex.campaign.stats import wilson
    from microdex.campaign.worker import Payload

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    n = args.draws
    scene = load_campaign(ROOT / "examples" / "paper_220um.toml").scene
    spec = replace(load_campaign(ROOT / "examples" / "campaign_paper_220.toml").spec, trials=n)
    _, plans = candidate_plans(scene, default_space(scene))
    order = sorted(plans)
    payload = Payload(plans[order[0]], spec, tuple(plans[j] for j in order[1:]))
    load, t0 = os.getloadavg()[0], time.perf_counter()
    ex = execute(payload, workers=args.workers, progress=False,
                 indices=list(range(len(order) * n)))
    ok: dict[int, list[bool]] = {k: [] for k in range(n)}
    causes: dict[int, Counter[str]] = {k: Counter() for k in range(n)}
    for row in ex.rows:
        ok[int(row["trial"])].append(bool(row["success"]))
        causes[int(row["trial"])][str(row["cause"])] += 1
    per = [sum(1 for row in ex.rows if int(row.get("candidate", 0)) == j and row["success"])
           for j in range(len(order))]
    some = sum(any(v) for v in ok.values())
    lo, hi = wilson(some, n)
    never = Counter(causes[k].most_common(1)[0][0] for k in range(n) if not any(ok[k]))
    single = Counter(next(iter(causes[k])) for k in range(n)
                     if not any(ok[k]) and len(causes[k]) == 1)
    print(f"{len(order)} candidates x {n} draws: {time.perf_counter() - t0:.0f} s "
          f"(load {load:.1f})\nbest candidate {max(per)}/{n}; per candidate {per}\n"
          f"ceiling {some}/{n} ({some / n:.1%}, 95 % {lo:.1%}-{hi:.1%}) succeed with some "
          f"candidate\nno candidate succeeds, most common cause: {dict(never)}; every "
          f"candidate by one cause: {dict(single)}")


if __name__ == "__main__":
    main()
