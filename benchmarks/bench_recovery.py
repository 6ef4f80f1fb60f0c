"""The release recovery's cost: draw 137 of examples/campaign_closed_loop.toml (a press
release that a fibre carries away) supervised with the recovery off (the run stops at the
carry-away) and on (put back and pressed off), frames and wall time, medians of the
repeats measured in one run. The re-plans are cached after the first run.

Run: .venv/bin/python benchmarks/bench_recovery.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tomllib

from microdex.campaign.design import perturbation, trial
from microdex.campaign.spec import spec_from_table
from microdex.closedloop import SimPlant, Supervisor
from microdex.closedloop.plant import frame_seed
from microdex.closedloop.supervisor import Policy, model_observer
from microdex.examples_data import shipped_path
from microdex.io.scene_file import load_scene
from microdex.planning import plan


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    repeat = parser.parse_args().repeat
    scene = load_scene(shipped_path("paper_220um.toml"))
    nominal = plan(scene)
    table = tomllib.loads(shipped_path("campaign_closed_loop.toml").read_text(encoding="utf-8"))
    spec = spec_from_table(table["campaign"])
    t = trial(spec, 137)
    pert = perturbation(scene, spec, t)
    results: dict[str, list[tuple[float, int, str | None]]] = {"off": [], "on": []}
    for _ in range(repeat):
        for name, policy in (("off", Policy(recovery=None)), ("on", Policy())):
            plant = SimPlant(scene, pert, seed=t.sim_seed, frame_seed=frame_seed(t.sim_seed))
            t0 = time.perf_counter()
            run = Supervisor(nominal, plant, policy, model_observer).run()
            results[name].append((time.perf_counter() - t0, plant.frames, run.stopped))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for name, rows in results.items():
        wall = statistics.median(r[0] for r in rows)
        frames = statistics.median(r[1] for r in rows)
        print(f"recovery {name}: {frames:.0f} frames, {wall:.2f} s median, "
              f"stopped: {rows[-1][2] is not None}")
    on, off = (statistics.median(r[0] for r in results[k]) for k in ("on", "off"))
    print(f"ratio on / off: {on / off:.2f}×")


if __name__ == "__main__":
    main()
