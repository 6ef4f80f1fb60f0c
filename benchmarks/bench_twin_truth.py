"""The simulated station's truth under a closed loop: the supervisor reads the plant after
every move (about 50 frames a run), and `SimPlant` grows one simulation with the commands
(`GrowingRun`) where it used to simulate everything commanded so far again for each frame.

Supervised trials of `examples/campaign_closed_loop.toml`'s first draws, run with the
growing plant and with a plant that re-simulates each frame (the code before, kept here as
the baseline), alternating; CPU-time medians and their ratio, and a check that both
commanded the same bases and reached the same verdict.

Run: .venv/bin/python benchmarks/bench_twin_truth.py [--trials 8]
"""

from __future__ import annotations

import argparse
import bisect
import statistics
import time
from dataclasses import replace

import numpy as np

from microdex.campaign.design import perturbation, trial
from microdex.campaign.source import load_campaign
from microdex.closedloop import SimPlant, Supervisor
from microdex.closedloop.plant import frame_seed
from microdex.closedloop.supervisor import model_observer
from microdex.closedloop.verdict import supervised_trace
from microdex.examples_data import shipped_path
from microdex.model import Pose
from microdex.planning import plan
from microdex.sim import simulate_bases


class ResimulatingPlant(SimPlant):
    """The baseline: each frame simulates everything commanded so far from the start."""

    def _exposed(self) -> tuple[Pose, np.ndarray, np.ndarray, float]:
        rest = self.now()
        delivery = self.clock.next_delivery(rest + self.clock.latency)
        exposure = delivery - self.clock.latency
        if delivery > rest:
            self.move(np.array([delivery]), self.position()[None])
        t, base = self.commanded()
        truth = simulate_bases(t, base, self.scene, perturb=self.perturb, seed=self.seed)
        self.frames += 1
        j = bisect.bisect_right(truth.t.tolist(), exposure) - 1
        return Pose(*map(float, truth.obj_pose[j])), truth.tip[j], truth.base[j], exposure


def supervised(kind: type[SimPlant], p, pert, seed: int) -> tuple[float, SimPlant, bool]:
    """CPU seconds of one supervised run on a plant of `kind`, the plant, the verdict."""
    start = time.process_time()
    plant = kind(p.scene, pert, seed=seed, frame_seed=frame_seed(seed))
    run = Supervisor(p, plant, observer=model_observer).run()  # a campaign's observer
    ok = supervised_trace(plant, run, stop_at_failure=True).outcome.success
    return time.process_time() - start, plant, ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8)
    args = ap.parse_args()
    src = load_campaign(shipped_path("campaign_closed_loop.toml"))
    spec = replace(src.spec, sweep=(), closed_loop=True)
    p = plan(src.scene)
    grown, again, frames = [], [], []
    for k in range(args.trials):
        t = trial(spec, k)
        pert = perturbation(p.scene, spec, t)
        a, plant_a, ok_a = supervised(SimPlant, p, pert, t.sim_seed)
        b, plant_b, ok_b = supervised(ResimulatingPlant, p, pert, t.sim_seed)
        same = ok_a == ok_b and all(np.array_equal(x, y) for x, y in
                                    zip(plant_a.commanded(), plant_b.commanded(), strict=True))
        if not same:
            raise SystemExit(f"trial {k}: the two plants' runs differ")
        grown.append(a)
        again.append(b)
        frames.append(plant_a.frames)
    g, r = statistics.median(grown), statistics.median(again)
    print(f"{args.trials} supervised trials, {statistics.median(frames):.0f} frames each "
          f"(median); identical commands and verdicts")
    print(f"  CPU per trial, median: re-simulated each frame {r:.3f} s, grown {g:.3f} s "
          f"(x{r / g:.2f})")


if __name__ == "__main__":
    main()
