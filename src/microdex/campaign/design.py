"""Trial design: what trial k of a campaign draws, and the `Perturbation` it simulates.

Trial k lies in sweep cell k // trials (row-major grid) and is its (k % trials)-th
replicate. Each varied parameter of trial k draws from its own stream
`SeedSequence(seed, spawn_key=(d, crc32(name)))` - a child of `SeedSequence(seed)` keyed by
the trial's draw index d and the parameter - so a trial's values depend only on the seed, d
and the parameter's name: not on the executor, the workers, the chunking or the other
parameters. d is k, except along a sweep of `closed_loop`, where a cell takes the draws of
the cell with the sweep's first value (`_draw_index`).
The random directions of `calibration_error` and `tilt` and the simulator's seed (stage
noise) have streams of their own.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from microdex.campaign.dists import Fixed
from microdex.campaign.params import PARAMETERS
from microdex.campaign.spec import CampaignSpec
from microdex.model import FINGER_COUNT, Scene
from microdex.sim import Perturbation

__all__ = ["Trial", "drawn_values", "perturbation", "stream", "trial"]

DIRECT = ("friction", "substrate_adhesion", "substrate_friction", "finger_pull_off",
          "young_modulus", "yield_strength", "radius", "length", "side", "stage_noise")


def stream(seed: int, index: int, name: str) -> np.random.Generator:
    """The random stream of parameter `name` in trial `index` of a campaign seeded `seed`."""
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, key)))


@dataclass(frozen=True)
class Trial:
    """Trial `index`: its sweep `cell`, its parameter `values` (SI), simulator seed and the
    index `draw` its random draws come from (`_draw_index`)."""

    index: int
    cell: int
    values: dict[str, float]
    sim_seed: int
    draw: int


def trial(spec: CampaignSpec, index: int) -> Trial:
    """The parameter values of trial `index` (0 <= index < spec.total_trials)."""
    if not 0 <= index < spec.total_trials:
        raise IndexError(index)
    cell = index // spec.trials
    draw = _draw_index(spec, cell, index)
    sim_seed = int(stream(spec.seed, draw, "simulate").integers(0, 2**63 - 1))
    return Trial(index, cell, _values(spec, cell, draw), sim_seed, draw)


def drawn_values(spec: CampaignSpec, index: int) -> dict[str, float]:
    """`trial(spec, index).values` alone (what a resume checks its rows against)."""
    if not 0 <= index < spec.total_trials:
        raise IndexError(index)
    cell = index // spec.trials
    return _values(spec, cell, _draw_index(spec, cell, index))


def _values(spec: CampaignSpec, cell: int, draw: int) -> dict[str, float]:
    """The swept values of `cell`, then each varied parameter's draw of index `draw` (a
    fixed value draws nothing: its stream is not made)."""
    values: dict[str, float] = {}
    for s, v in zip(spec.sweep, spec.cells[cell], strict=True):
        values[s.parameter] = float(v)
    for name, dist in spec.vary:
        v = dist.value if isinstance(dist, Fixed) else dist.sample(stream(spec.seed, draw, name))
        values[name] = PARAMETERS[name].check(f"campaign.vary.{name}", v)
    return values


def _draw_index(spec: CampaignSpec, cell: int, index: int) -> int:
    """The index whose random draws trial `index` takes: its own, except along a sweep of
    `closed_loop`, where open and closed loop take the same draws (those of the cell with
    the axis at its first value), so that they are compared on common random numbers."""
    axes = [s.parameter for s in spec.sweep]
    if "closed_loop" not in axes:
        return index
    coords = list(spec.cells[cell])
    coords[axes.index("closed_loop")] = spec.sweep[axes.index("closed_loop")].values[0]
    return spec.cells.index(tuple(coords)) * spec.trials + index % spec.trials


def _directions(seed: int, index: int, name: str) -> np.ndarray:
    """One unit vector per finger, uniform in direction: (3, 2)."""
    phi = stream(seed, index, name + ".direction").uniform(0.0, 2 * math.pi, FINGER_COUNT)
    return np.stack([np.cos(phi), np.sin(phi)], axis=1)


def perturbation(scene: Scene, spec: CampaignSpec, t: Trial) -> Perturbation:
    """The simulator's Perturbation of trial `t` on the nominal `scene`.

    Physical parameters override the scene's values; `calibration_error` e offsets each
    finger's base by e in a random direction of its own; `tilt` a offsets each fibre tip by
    H_d sin(a) (H_d of the trial) in a random direction of its own; `stage_offset` s adds a
    constant N(0, s^2) offset per finger and axis to the bases; `stage_noise` is the
    per-sample, per-axis sigma of an independent stage error.
    """
    v = t.values
    kw: dict[str, object] = {k: v[k] for k in DIRECT if k in v}
    offset = np.zeros((FINGER_COUNT, 2))
    if "calibration_error" in v:
        offset += v["calibration_error"] * _directions(spec.seed, t.draw, "calibration_error")
    if "stage_offset" in v:
        offset += v["stage_offset"] * stream(spec.seed, t.draw, "stage_offset.normal").normal(
            0.0, 1.0, (FINGER_COUNT, 2))
    if "calibration_error" in v or "stage_offset" in v:
        kw["base_offset"] = tuple(tuple(float(c) for c in row) for row in offset)
    if "tilt" in v:
        h = v.get("length", scene.finger.length)
        off = h * math.sin(v["tilt"]) * _directions(spec.seed, t.draw, "tilt")
        kw["tilt"] = tuple(tuple(float(c) for c in row) for row in off)
    return Perturbation(**kw)  # type: ignore[arg-type]
