"""Benchmark: the simulator's and the campaign's hot paths (issue 15) against an earlier
commit, measured in the same run.

The earlier commit (`--before`, default the code before the speed-up) is checked out in a
temporary git worktree; each round runs the same measurement in a fresh process on each
side, the sides alternating so that the shared machine's load hits both alike. Printed:
medians of simulating the planner's paper_220 plan, of one trial of
examples/campaign_paper_220.toml (run inline), of drawing a campaign's figures (the five PNGs
of campaign.html, matplotlib already loaded), and with `--campaign N` the wall time of the
whole `microdex campaign` command (N trials, 2 workers); the ratios before / after.
Targets: simulate <= 10 ms, campaign >= 150 trials/s on 2 workers (whole command, 1000).

    .venv/bin/python benchmarks/bench_speed.py [--rounds 3] [--campaign 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from medians import tree_at

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "7228075"  # the commit before the hot-path work of issue 15

MEASURE = """
import json, statistics, sys, time
from pathlib import Path

from microdex.campaign.source import load_campaign
from microdex.campaign.worker import Payload, run_trial
from microdex.planning import plan
from microdex.sim import simulate_plan
root = Path(sys.argv[1])
src = load_campaign(root / "examples" / "campaign_paper_220.toml")
p = plan(src.scene)
simulate_plan(p, seed=0)
sim, sim_cpu = [], []
for k in range(int(sys.argv[2])):
    t0, c0 = time.perf_counter(), time.process_time()
    simulate_plan(p, seed=k)
    sim.append(time.perf_counter() - t0); sim_cpu.append(time.process_time() - c0)
pay = Payload(p, src.spec)
run_trial(pay, 0)
trial, trial_cpu = [], []
for k in range(int(sys.argv[3])):
    t0, c0 = time.perf_counter(), time.process_time()
    run_trial(pay, k)
    trial.append(time.perf_counter() - t0); trial_cpu.append(time.process_time() - c0)
from microdex.campaign import run_campaign
from microdex.campaign.report import figures
res = run_campaign(src.scene, src.spec.with_overrides(trials=20), workers=1, progress=False,
                   plan=p)
figures(res)  # matplotlib loaded and warmed
t0 = time.perf_counter(); figures(res); report = time.perf_counter() - t0
print(json.dumps({"sim": statistics.median(sim), "trial": statistics.median(trial),
                  "sim_cpu": statistics.median(sim_cpu),
                  "trial_cpu": statistics.median(trial_cpu), "report": report}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--before", default=BEFORE, help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--sims", type=int, default=15, help="simulations per round")
    ap.add_argument("--trials", type=int, default=40, help="campaign trials per round")
    ap.add_argument("--campaign", type=int, default=0,
                    help="also time the whole campaign command with this many trials")
    args = ap.parse_args()
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    with tree_at(ROOT, args.before) as old:
        sides = {"before": old, "after": ROOT}
        got: dict[str, dict[str, list[float]]] = {s: {} for s in sides}
        for _ in range(args.rounds):
            for side, tree in sides.items():
                for key, v in _measure(tree, args).items():
                    got[side].setdefault(key, []).append(v)
    med = {s: {k: statistics.median(v) for k, v in d.items()} for s, d in got.items()}
    b, a = med["before"], med["after"]
    print(f"  simulate paper_220 plan: before {b['sim'] * 1e3:6.1f} ms, after "
          f"{a['sim'] * 1e3:6.1f} ms  (x{b['sim'] / a['sim']:.2f}; target <= 10 ms)")
    print(f"  campaign trial (inline): before {b['trial'] * 1e3:6.1f} ms, after "
          f"{a['trial'] * 1e3:6.1f} ms  (x{b['trial'] / a['trial']:.2f})")
    print(f"  the same in CPU time (less sensitive to the load): simulate {b['sim_cpu'] * 1e3:.1f}"
          f" -> {a['sim_cpu'] * 1e3:.1f} ms, trial {b['trial_cpu'] * 1e3:.1f} -> "
          f"{a['trial_cpu'] * 1e3:.1f} ms")
    print(f"  campaign figures (5 PNGs): before {b['report']:5.2f} s, after "
          f"{a['report']:5.2f} s  (x{b['report'] / a['report']:.2f}; matplotlib loaded)")
    if args.campaign:
        n = args.campaign
        print(f"  whole campaign command, {n} trials, 2 workers: before "
              f"{n / b['command']:6.1f} trials/s, after {n / a['command']:6.1f} trials/s  "
              f"(x{b['command'] / a['command']:.2f}; target >= 150); the figures are "
              f"{100 * a['report'] / a['command']:.0f} % of it after")
        print(f"  its CPU time (parent and workers): before {b['command_cpu']:.1f} s, after "
              f"{a['command_cpu']:.1f} s  (x{b['command_cpu'] / a['command_cpu']:.2f})")
    print(f"  load average {os.getloadavg()[0]:.1f} at the end (shared machine: compare ratios)")


def _measure(tree: Path, args: argparse.Namespace) -> dict[str, float]:
    """One round on the sources of `tree`, in fresh processes."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    out = subprocess.run([sys.executable, "-c", MEASURE, str(ROOT), str(args.sims),
                          str(args.trials)], env=env, check=True, capture_output=True,
                         text=True).stdout
    res: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    if args.campaign:
        with tempfile.TemporaryDirectory() as tmp:
            c0 = _children_cpu()
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "microdex", "campaign",
                            str(ROOT / "examples" / "campaign_paper_220.toml"), "--trials",
                            str(args.campaign), "--workers", "2", "-o", f"{tmp}/c"],
                           env=env, check=True, capture_output=True)
            res["command"] = time.perf_counter() - t0
            res["command_cpu"] = _children_cpu() - c0
    return res


def _children_cpu() -> float:
    """User and system CPU time of the finished child processes and theirs (s)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    main()
