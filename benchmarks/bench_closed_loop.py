"""The closed loop's cost: the estimator per camera frame, the supervisor's own decisions
per frame (everything but the plant and the estimator), and whole supervised runs against
the open-loop simulation of the same plan (medians, ratios measured in one run).

A supervised paper_220 run on the simulated station, 4 µm of calibration error per finger,
stage noise; the plant (the simulator's re-simulation and the synthetic camera's rendering)
is timed apart, since a real station replaces it.

Run: .venv/bin/python benchmarks/bench_closed_loop.py
"""

from __future__ import annotations

import math
import os
import statistics
import time
from typing import Any

import numpy as np
from medians import median_time

from microdex.closedloop import SimPlant, Supervisor
from microdex.closedloop.observe import observe
from microdex.closedloop.supervisor import model_observer
from microdex.examples_data import shipped_path
from microdex.io.scene_file import load_scene
from microdex.mechanics.fibre import scene_fibre_law
from microdex.planning import plan
from microdex.sim import Perturbation, simulate


def _perturbation(scene: Any) -> Perturbation:
    phi = np.random.default_rng(1).uniform(0, 2 * math.pi, 3)
    offset = tuple((4e-6 * math.cos(a), 4e-6 * math.sin(a)) for a in phi)
    return Perturbation(base_offset=offset, stage_noise=scene.stages.sigma)


class _TimedPlant(SimPlant):
    """The simulated plant, its own time (the re-simulation of each frame) counted apart."""

    spent = 0.0

    def _exposed(self) -> Any:
        t0 = time.perf_counter()
        try:
            return super()._exposed()
        finally:
            self.spent += time.perf_counter() - t0


def main() -> None:
    scene = load_scene(shipped_path("paper_220um.toml"))
    nominal = plan(scene)
    pert = _perturbation(scene)
    law = scene_fibre_law(scene)

    plant = SimPlant(scene, pert, seed=0)
    plant.move(nominal.samples.t[:400] + 1e-3, nominal.samples.base[:400])
    image, stage, exposure = plant.frame()
    estimate = median_time(lambda: observe(image, stage, exposure, plant.calibration, scene, law,
                                           np.zeros((3, 2)), 0.0), 15)

    overhead, runs, frames = [], [], []
    for seed in range(3):
        timed = _TimedPlant(scene, pert, seed=seed)
        t0 = time.perf_counter()
        Supervisor(nominal, timed, observer=model_observer).run()
        wall = time.perf_counter() - t0
        runs.append(wall)
        frames.append(timed.frames)
        overhead.append((wall - timed.spent) / timed.frames)
    open_loop = median_time(lambda: simulate(nominal, perturb=pert, seed=0), 3)

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"estimator per 1024 × 768 frame (pose, tips, forces): {estimate * 1e3:.1f} ms median")
    print(f"supervisor's decisions per frame (no plant, model observer): "
          f"{statistics.median(overhead) * 1e3:.2f} ms median")
    print(f"supervised run (model observer, {statistics.median(frames):.0f} frames): "
          f"{statistics.median(runs):.2f} s median; open-loop simulation {open_loop:.3f} s; "
          f"ratio {statistics.median(runs) / open_loop:.0f}×")


if __name__ == "__main__":
    main()
