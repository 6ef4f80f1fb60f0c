"""Wall time and peak memory of reading large input files, before and after the fifth
inputs audit, measured in the same run (each command a fresh process; medians of
`--rounds`):

- a bare plan at the default samples budget (200,000 samples, 82 MB): runs;
- a plan file of 20 million times (180 MB): refused by the samples budget;
- a plan file of 200 MB of spaces: refused (no samples);
- a scene file followed by 200 MB of spaces: refused (after: larger than 16 MiB).

    python benchmarks/bench_input_files.py [--before REV] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from medians import tree_at

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "54dc417"  # main before the fifth inputs audit


def write_cases(d: Path) -> dict[str, list[str]]:
    """The input files (written by a process of their own: a child forked from a parent
    that held them counts the parent's memory as its own peak) and the command that reads
    each."""
    subprocess.run([sys.executable, __file__, "--write", str(d)], check=True)
    return {"bare plan at the budget (82 MB), runs": ["run", str(d / "at_budget.json"),
                                                      "--dry-run"],
            "20 million times (180 MB), refused": ["run", str(d / "times.json"), "--dry-run"],
            "200 MB of spaces (plan), refused": ["run", str(d / "spaces.json"), "--dry-run"],
            "scene + 200 MB of spaces": ["design", str(d / "spaces.toml")]}


def write_files(d: Path) -> None:
    """Write the input files of `write_cases` into `d`."""
    n = 200_000
    pair = [1.234567890123e-4, -2.34567890123e-4]
    bare = {"format": "microdex.plan", "samples": {
        "t": [i * 1e-3 for i in range(n)], "base": [[pair] * 3] * n,
        "object_pose": [[*pair, 0.123456789]] * n, "contact_point": [[pair, None, pair]] * n,
        "force": [[pair] * 3] * n}}
    (d / "at_budget.json").write_text(json.dumps(bare))
    with open(d / "times.json", "w") as f:
        f.write('{"format": "microdex.plan", "samples": {"t": [')
        f.write(",".join("0.000001" for _ in range(20_000_000)) + "]}}")
    (d / "spaces.json").write_text('{"format": "microdex.plan"' + " " * 200_000_000 + "}")
    scene = (ROOT / "examples" / "paper_220um.toml").read_text()
    (d / "spaces.toml").write_text(scene + "\n" + " " * 200_000_000 + "\n")


def measure(tree: Path, args: list[str]) -> tuple[float, float, int]:
    """(wall s, peak resident MB, exit code) of `microdex ARGS` on the code of `tree`."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "microdex", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_maxrss / 1024, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=BEFORE, help="revision to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--write", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.write is not None:
        write_files(args.write)
        return
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    with tempfile.TemporaryDirectory() as tmp, tree_at(ROOT, args.before) as old:
        cases = write_cases(Path(tmp))
        for name, cmd in cases.items():
            got: dict[str, list[tuple[float, float, int]]] = {"before": [], "after": []}
            for _ in range(args.rounds):
                for side, tree in (("before", old), ("after", ROOT)):
                    got[side].append(measure(tree, cmd))
            (bw, bm, bc), (aw, am, ac) = (
                (statistics.median(w for w, _, _ in v), statistics.median(m for _, m, _ in v),
                 v[-1][2]) for v in got.values())
            print(f"  {name:40s} before {bw:5.1f} s {bm:6.0f} MB (exit {bc}), after "
                  f"{aw:5.1f} s {am:6.0f} MB (exit {ac})  (time x{bw / aw:.1f}, "
                  f"memory x{bm / am:.1f})")
    print(f"  load average {os.getloadavg()[0]:.1f} at the end (shared machine: compare ratios)")


if __name__ == "__main__":
    main()
