"""Signals during `microdex run` on the MCS and MCS2 emulators: how soon every axis is
stopped, how far the axes go past the last commanded plan position, and what the log and
the exit status say; medians over a few runs of each case, at the default 10 ms period
unless told (a loaded host's link check may refuse it).

Run: .venv/bin/python benchmarks/bench_signals.py [REPEATS [PERIOD_S]]
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from microdex.station import SimController, read_log
from microdex.station.emulators import Mcs2Emulator, McsEmulator

CLI = [sys.executable, "-c", "from microdex.cli import app; app()"]
EMULATORS = {"mcs": McsEmulator, "mcs2": Mcs2Emulator}
CASES = {"SIGTERM": [(signal.SIGTERM, 0.0)], "SIGHUP": [(signal.SIGHUP, 0.0)],
         "2x SIGINT 0 ms": [(signal.SIGINT, 0.0), (signal.SIGINT, 0.0)],
         "2x SIGINT 5 ms": [(signal.SIGINT, 0.0), (signal.SIGINT, 0.005)]}


def write_plan(path: Path, duration: float = 3.0, amplitude: float = 300e-6) -> Path:
    """The tests' gentle 6-axis plan: cosine ramps, peak 157 um/s."""
    t = np.linspace(0.0, duration, 301)
    s = 0.5 * (1 - np.cos(np.pi * t / duration))
    base = np.zeros((t.size, 3, 2))
    for f in range(3):
        base[:, f, 0] = (f - 1) * 300e-6 + amplitude * s
        base[:, f, 1] = 50e-6 + 0.5 * amplitude * s * (f + 1) / 3
    path.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    return path


def one_run(kind: str, sent: list[tuple[int, float]], plan: Path, log: Path, period: float
            ) -> dict[str, float]:
    ctrl = SimController(6, referenced=True, seed=7)
    with EMULATORS[kind](ctrl) as emu:
        proc = subprocess.Popen([*CLI, "run", str(plan), "--station",
                                 f"{kind}://127.0.0.1:{emu.port}", "--log", str(log),
                                 "--period", str(period)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        mid = int(1.5 / period)
        while not (log.exists() and log.read_text().count('"type": "command"') >= mid):
            if proc.poll() is not None:
                raise SystemExit(f"{kind}: the run ended early: {proc.communicate()[1]}")
            time.sleep(0.002)
        t_signal = time.perf_counter()
        for signum, gap in sent:
            t_next = time.perf_counter() + gap
            while time.perf_counter() < t_next:
                pass
            os.kill(proc.pid, signum)
        proc.communicate(timeout=60)
        records = read_log(log)
        stops = [min((t for t, why in ctrl.history(ch) if why == "stop" and t >= t_signal),
                     default=np.nan) for ch in range(6)]
        stopped = np.array([ctrl.position(ch) for ch in range(6)])
        moving = any(ctrl.state(ch).moving for ch in range(6))
    commands = np.array([r["plan"] for r in records if r["type"] == "command"])
    direction = np.sign(commands[-1] - commands[-2])
    step = np.abs(np.diff(commands, axis=0)).max()
    complete = records[-1]["type"] == "final" and any(r.get("kind") == "stop_all"
                                                       for r in records)
    return {"exit": proc.returncode, "latency_ms": (max(stops) - t_signal) * 1e3,
            "overrun_um": float((direction * (stopped - commands[-1])).max()) * 1e6,
            "period_um": step * 1e6, "complete": float(complete and not moving)}


def main(repeats: int = 3, period: float = 0.01) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        plan = write_plan(Path(tmp) / "plan.json")
        print(f"period {period * 1e3:.0f} ms, signal 1.5 s into a 3 s plan (peak 157 um/s), "
              f"median of {repeats}")
        print(f"{'emulator':8} {'case':15} {'exit':>5} {'stop after':>11} "
              f"{'overrun':>9} {'1 period':>9} {'log complete, stopped':>22}")
        for kind in EMULATORS:
            for c, (case, sent) in enumerate(CASES.items()):
                runs = [one_run(kind, sent, plan, Path(tmp) / f"{kind}-{c}-{i}.jsonl",
                                period)
                        for i in range(repeats)]
                med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
                print(f"{kind:8} {case:15} {med['exit']:5.0f} {med['latency_ms']:8.2f} ms "
                      f"{med['overrun_um']:+6.2f} um {med['period_um']:6.2f} um "
                      f"{sum(r['complete'] for r in runs):>19.0f}/{repeats}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 3, float(args[1]) if len(args) > 1 else 0.01)
