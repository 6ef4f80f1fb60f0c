"""Start-up of whole processes (issue 15): median wall time of N runs of `import microdex`,
`microdex --help`, `microdex design examples/paper_design.toml` and `microdex plan
examples/paper_220um.toml`, then the top import-time offenders of each (`python -X
importtime`).

    python benchmarks/bench_startup.py [--runs N] [--baseline SRC]

`--baseline SRC` (a `src` folder of another checkout, e.g. a worktree of the previous
commit) is measured in the same run, alternating with this checkout: the ratio is printed.
Bytecode caches are written (as in an installed package) and warmed before timing.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = "import sys\nfrom microdex.cli import main\nsys.argv[0] = 'microdex'\nmain()"
CASES = {
    "import microdex": ["-c", "import microdex"],
    "microdex --help": ["-c", CLI, "--help"],
    "microdex design examples/paper_design.toml": ["-c", CLI, "design",
                                                   "examples/paper_design.toml"],
    "microdex plan examples/paper_220um.toml": ["-c", CLI, "plan", "examples/paper_220um.toml",
                                                "-o", "{tmp}/p.json"],
}
TARGETS = {"import microdex": 0.15, "microdex --help": 0.3}


def env_for(src: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPATH": str(src)}


def cpu() -> float:
    """CPU time (user + system, s) of the finished child processes so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def once(src: Path, args: list[str]) -> tuple[float, float]:
    """Wall and CPU time (s) of one whole process: the CPU time is what a busy host
    does not inflate (it waits for a core without counting)."""
    t0, c0 = time.perf_counter(), cpu()
    subprocess.run([sys.executable, *args], cwd=ROOT, env=env_for(src), check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, cpu() - c0


def offenders(src: Path, args: list[str], top: int) -> list[tuple[float, str]]:
    """The `top` largest cumulative import times (s) of modules imported at top level."""
    err = subprocess.run([sys.executable, "-X", "importtime", *args], cwd=ROOT,
                         env=env_for(src), capture_output=True, text=True).stderr
    rows = []
    for line in err.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            name = parts[2].rstrip()
            depth = (len(name) - len(name.lstrip())) // 2
            if depth <= 1:
                rows.append((int(parts[1]) / 1e6, name.strip()))
    return sorted(rows, reverse=True)[:top]


def measure(case: str, args: list[str], srcs: dict[str, Path], runs: int, top: int) -> None:
    """Print the median wall (and CPU) time of `runs` processes of `args` on each source
    tree, alternating, then the top import-time offenders."""
    for src in srcs.values():
        once(src, args)  # writes and warms the bytecode caches
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in srcs}
    for _ in range(runs):
        for k, src in srcs.items():
            times[k].append(once(src, args))
    med = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    line = (f"{case:44s} {med['this'] * 1e3:7.0f} ms "
            f"(CPU {statistics.median(c for _, c in times['this']) * 1e3:.0f} ms)")
    if case in TARGETS:
        line += f" (target {TARGETS[case] * 1e3:.0f} ms)"
    if "baseline" in med:
        line += (f"; baseline {med['baseline'] * 1e3:.0f} ms, "
                 f"{med['baseline'] / med['this']:.1f}x faster")
    print(line)
    for sec, name in offenders(srcs["this"], args, top):
        print(f"    {sec * 1e3:7.1f} ms  {name}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=11)
    ap.add_argument("--baseline", type=Path, default=None)
    ap.add_argument("--top", type=int, default=8)
    a = ap.parse_args()
    srcs = {"this": ROOT / "src"}
    if a.baseline is not None:
        srcs["baseline"] = a.baseline.resolve()
    print(f"load average {os.getloadavg()[0]:.2f}; {a.runs} runs each, medians")
    with tempfile.TemporaryDirectory() as tmp:  # the plan's output
        for case, args in CASES.items():
            measure(case, [arg.format(tmp=tmp) for arg in args], srcs, a.runs, a.top)


if __name__ == "__main__":
    main()
