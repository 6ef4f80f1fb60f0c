"""Benchmark: median planning time of the paper's reference case at 180 and 720 degrees and
of a quarter turn placed by a tumble over a corner (90 degrees, 100 um), against an earlier
commit measured in the same run; with `--range`, every multiple of 90 degrees up to three
turns on both example squares (this tree only). `--cpu` times each plan by the CPU time of
its thread instead of the wall clock (steadier on a loaded machine) and prints the best
call too.

The earlier commit (`--before`, default the planner before the speed-up of issue 15) is
checked out in a temporary git worktree; each round plans in a fresh process on each side,
the sides alternating so that the shared machine's load hits both alike. Printed: the
medians over every call of every round, and the ratios before / after.
Targets: 180 deg <= 1 ms, 720 deg <= 10 ms.

`--instructions` counts instead the instructions each plan executes, under valgrind's
callgrind (collection switched on around the timed calls only, by a two-line C library
built with gcc for the run): a count the machine's load does not change, for a change too
small to show in times on a loaded machine (one process per side, both at once; minutes).
`--options` plans with the four `[task]` options of the fast plans on both sides.
`--numba` imports numba first in every measuring process, on both sides: a process that has
loaded it (a simulation, a campaign's worker, the web server) times its plans in compiled
code (planning/fast_timing.py), one that has not (`microdex plan`) in numpy.

    .venv/bin/python benchmarks/bench_plan.py [--rounds 3] [--repeat 20] [--cpu] [--range]
    .venv/bin/python benchmarks/bench_plan.py --instructions [--repeat 5]
    .venv/bin/python benchmarks/bench_plan.py --options --before 576aac1 [--instructions]
    .venv/bin/python benchmarks/bench_plan.py --numba [--cpu | --instructions]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from medians import median_time, tree_at

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
BEFORE = "c0a7c0c"  # the planner before the hot-path work of issue 15
CASES = (("180 deg", 180, 0.0, 1), ("720 deg", 720, 0.0, 4),
         ("90 deg placed (tumble), 100 um", 90, 100e-6, 1))  # name, degrees, dx, repeat / k

OPTIONS = ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
           "blend_lift_and_place")
"""The `[task]` options that `--options` sets on every plan (docs/planner.md)."""

MEASURE = """
import dataclasses, json, math, sys, time
if sys.argv[6] == "numba":
    import numba
from microdex.io import load_scene
from microdex.planning import plan
scene = load_scene(sys.argv[1])
repeat = int(sys.argv[2])
clock = time.thread_time if sys.argv[4] == "cpu" else time.perf_counter
options = dict.fromkeys(json.loads(sys.argv[5]), True)
out = {}
for name, degrees, dx, fewer in json.loads(sys.argv[3]):
    task = dataclasses.replace(scene.task, rotation=math.radians(degrees), translation=(dx, 0.0),
                               **options)
    p = plan(scene, task)  # warm up imports and caches
    times = []
    for _ in range(max(repeat // fewer, 3)):
        t0 = clock()
        plan(scene, task)
        times.append(clock() - t0)
    out[name] = {"times": times, "samples": len(p.samples.t),
                 "execution": p.execution_time_s, "bound": p.execution_time_lower_bound_s}
print(json.dumps(out))
"""


COUNTED = """
import ctypes, dataclasses, json, math, sys
if sys.argv[6] == "numba":
    import numba
from microdex.io import load_scene
from microdex.planning import plan
collect = ctypes.CDLL(sys.argv[4])
scene = load_scene(sys.argv[1])
repeat = int(sys.argv[2])
options = dict.fromkeys(json.loads(sys.argv[5]), True)
for name, degrees, dx, fewer in json.loads(sys.argv[3]):
    task = dataclasses.replace(scene.task, rotation=math.radians(degrees), translation=(dx, 0.0),
                               **options)
    plan(scene, task)  # warm up imports and caches, not counted
    collect.toggle()
    for _ in range(max(repeat // fewer, 1)):
        plan(scene, task)
    collect.toggle()
    collect.dump()  # this case's count, to its own file
"""
TOGGLE_C = """#include <valgrind/callgrind.h>
void toggle(void) { CALLGRIND_TOGGLE_COLLECT; }
void dump(void) { CALLGRIND_DUMP_STATS; }
"""


def median_ms(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of `repeat` calls of `fn`, ms (bench_inputs.py)."""
    return median_time(fn, repeat) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--before", default=BEFORE, help="git revision to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=20, help="plans of 180 deg per round")
    ap.add_argument("--cpu", action="store_true", help="time by the thread's CPU time")
    ap.add_argument("--range", action="store_true", help="also plan the angle ranges")
    ap.add_argument("--instructions", action="store_true",
                    help="count instructions under callgrind instead of timing")
    ap.add_argument("--options", action="store_true",
                    help="plan with the four [task] options of the fast plans (OPTIONS) on "
                         "both sides (--before must know them)")
    ap.add_argument("--numba", action="store_true",
                    help="import numba first in the measuring processes (both sides)")
    args = ap.parse_args()
    numba = "numba" if args.numba else "numpy"
    options = list(OPTIONS) if args.options else []
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    if args.instructions:
        instructions(args.before, min(args.repeat, 5), options, numba)
        return
    with tree_at(ROOT, args.before) as old:
        sides = {"before": old, "after": ROOT}
        got: dict[str, dict[str, list[float]]] = {s: {} for s in sides}
        info: dict[str, dict[str, float]] = {}
        for k in range(args.rounds):  # the sides in turn, each first every other round
            for side, tree in sorted(sides.items(), reverse=k % 2 == 1):
                for name, res in _measure(tree, args.repeat, args.cpu, options, numba).items():
                    got[side].setdefault(name, []).extend(res.pop("times"))
                    if side == "after":  # the plan of this checkout is described
                        info[name] = res
    for name, *_ in CASES:
        b, a = (statistics.median(got[s][name]) * 1e3 for s in ("before", "after"))
        i = info[name]
        low = [min(got[s][name]) * 1e3 for s in ("before", "after")]
        best = f"; best {low[0]:.2f} -> {low[1]:.2f} ms" if args.cpu else ""
        print(f"  plan paper_220 {name}: before {b:7.2f} ms, after {a:7.2f} ms  (x{b / a:.2f}; "
              f"{len(got['after'][name])} calls each{best}), {i['samples']:.0f} samples, "
              f"execution {i['execution']:.2f} s (lower bound {i['bound']:.2f} s)")
    print(f"  load average {os.getloadavg()[0]:.1f} at the end (shared machine: compare ratios)")
    if args.range:
        for example in ("paper_220um", "su8_400um"):
            angle_range(example)


def _measure(tree: Path, repeat: int, cpu: bool, options: list[str], numba: str
             ) -> dict[str, dict[str, list[float]]]:
    """One round on the sources of `tree`, in a fresh process (CPU time when `cpu`)."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    out = subprocess.run([sys.executable, "-c", MEASURE, str(EXAMPLES / "paper_220um.toml"),
                          str(repeat), json.dumps(CASES), "cpu" if cpu else "wall",
                          json.dumps(options), numba], env=env,
                         check=True, capture_output=True, text=True).stdout
    res: dict[str, dict[str, list[float]]] = json.loads(out.strip().splitlines()[-1])
    return res


def instructions(before: str, repeat: int, options: list[str], numba: str) -> None:
    """Instructions per plan of each case, before and after, from callgrind's counts."""
    missing = [tool for tool in ("valgrind", "gcc") if shutil.which(tool) is None]
    if missing or not Path("/usr/include/valgrind/callgrind.h").exists():
        sys.exit(f"--instructions needs valgrind, gcc and valgrind/callgrind.h "
                 f"(missing: {', '.join(missing) or 'callgrind.h'})")
    with tempfile.TemporaryDirectory() as tmp, tree_at(ROOT, before) as old:
        lib = Path(tmp) / "libcollect.so"
        (Path(tmp) / "collect.c").write_text(TOGGLE_C)
        subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib),
                        str(Path(tmp) / "collect.c")], check=True)
        runs = {}
        for side, tree in (("before", old), ("after", ROOT)):
            env = {**os.environ, "PYTHONPATH": str(tree / "src")}
            runs[side] = subprocess.Popen(
                ["valgrind", "--tool=callgrind", "--cache-sim=no", "--branch-sim=no",
                 "--collect-atstart=no", f"--callgrind-out-file={tmp}/{side}.%p",
                 sys.executable, "-c", COUNTED, str(EXAMPLES / "paper_220um.toml"),
                 str(repeat), json.dumps(CASES), str(lib), json.dumps(options), numba],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        counts = {}
        for side, run in runs.items():
            if run.wait() != 0:
                sys.exit(f"callgrind run of the {side} side failed")
            counts[side] = _dumped(Path(tmp), side)
    for k, (name, _, _, fewer) in enumerate(CASES):
        calls = max(repeat // fewer, 1)
        b, a = (counts[s][k] / calls / 1e6 for s in ("before", "after"))
        print(f"  plan paper_220 {name}: before {b:8.2f} M instructions, after {a:8.2f} M "
              f"(x{b / a:.3f}; {calls} calls each)")


def _dumped(folder: Path, side: str) -> list[int]:
    """The instruction counts of one run's dumps, in order (the `totals:` line of each
    numbered dump file; the file written at the process's end, nothing collected, left
    out)."""
    found = []
    for path in folder.glob(f"{side}.*.*"):
        totals = [line for line in path.read_text().splitlines()
                  if line.startswith(("totals:", "summary:"))]
        found.append((int(path.name.rsplit(".", 1)[1]), int(totals[0].split()[1])))
    return [n for _, n in sorted(found)]


def angle_range(name: str, turns: int = 3) -> None:
    """Plan every multiple of 90° in ±turns·360°, with and without a 100 µm translation;
    multiples of 180° are released, the others end held."""
    from microdex.errors import PlanningError
    from microdex.io import load_scene
    from microdex.planning import plan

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
    main()
