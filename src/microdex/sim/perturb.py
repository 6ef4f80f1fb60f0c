"""Perturbations of a simulation: physical parameters, calibration, fibre tilt, stage noise.

Everything is explicit and seeded: the same `Perturbation` and seed give the same trace.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.model import FINGER_COUNT, Body, Scene


def _triple_pairs(field: str, value: ArrayLike | None) -> NDArray[np.float64] | None:
    if value is None:
        return None
    a = np.asarray(value, dtype=float)
    if a.shape != (FINGER_COUNT, 2):
        raise InputError(field, a.shape, f"must be ({FINGER_COUNT}, 2) metres, one row a finger")
    if not np.all(np.isfinite(a)):
        raise InputError(field, value, "must be finite numbers")
    return a


@dataclass(frozen=True)
class Perturbation:
    """Departures of the real system from the nominal scene (all SI; None = nominal).

    Physical overrides replace the scene's values (`finger_pull_off` may be one value or
    one per finger, the paper's worst case being a strong pull-off on the finger that
    leaves). `base_offset` (3, 2) is a per-finger calibration error added to every commanded
    base; `tilt` (3, 2) is the in-plane offset of each fibre tip from its base caused by a
    fibre not parallel to z (it moves the contact point off the intended one, the paper's
    cause of residual rotation at pick-up); `stage_noise` is the standard deviation (m) of
    each axis's positioning error (stage repeatability), correlated along the axis's travel
    over `noise_length` (as `station.controller_physics` models it), drawn from the simulation seed.
    `scene_map` is any further Scene -> Scene change, applied last.
    """

    friction: float | None = None
    finger_pull_off: float | tuple[float, float, float] | None = None
    substrate_adhesion: float | None = None
    substrate_friction: float | None = None
    young_modulus: float | None = None
    yield_strength: float | None = None
    radius: float | None = None
    length: float | None = None
    side: float | None = None
    base_offset: tuple[tuple[float, float], ...] | None = None
    tilt: tuple[tuple[float, float], ...] | None = None
    stage_noise: float = 0.0
    noise_length: float = 100e-6
    scene_map: Callable[[Scene], Scene] | None = None

    def __post_init__(self) -> None:
        _triple_pairs("perturb.base_offset", self.base_offset)
        _triple_pairs("perturb.tilt", self.tilt)
        if not (self.stage_noise >= 0 and math.isfinite(self.stage_noise)):
            raise InputError("perturb.stage_noise", self.stage_noise, "must be >= 0 metres")
        if not (self.noise_length > 0 and math.isfinite(self.noise_length)):
            raise InputError("perturb.noise_length", self.noise_length, "must be > 0 metres")
        if self.finger_pull_off is not None and not isinstance(self.finger_pull_off, float | int):
            po = tuple(self.finger_pull_off)
            if len(po) != FINGER_COUNT or any(not (a >= 0) for a in po):
                raise InputError("perturb.finger_pull_off", self.finger_pull_off,
                                 f"must be one value or {FINGER_COUNT} values >= 0 newtons")

    def apply_scene(self, scene: Scene) -> Scene:
        """The perturbed scene (a per-finger pull-off keeps the scene's scalar: see `pull_offs`)."""
        s = scene
        fing = {k: v for k, v in (("young_modulus", self.young_modulus),
                                  ("yield_strength", self.yield_strength),
                                  ("radius", self.radius), ("length", self.length))
                if v is not None}
        if fing:
            s = replace(s, finger=replace(s.finger, **fing))
        con: dict[str, float] = {}
        if self.friction is not None:
            con["friction"] = self.friction
        if isinstance(self.finger_pull_off, float | int):
            con["finger_pull_off"] = float(self.finger_pull_off)
        if con:
            s = replace(s, contact=replace(s.contact, **con))
        sub = {k: v for k, v in (("adhesion", self.substrate_adhesion),
                                 ("friction", self.substrate_friction)) if v is not None}
        if sub:
            s = replace(s, substrate=replace(s.substrate, **sub))
        if self.side is not None:
            s = replace(s, body=_resized(s.body, self.side))
        if self.scene_map is not None:
            s = self.scene_map(s)
        return s

    def pull_offs(self, scene: Scene) -> tuple[float, ...]:
        """Finger/object pull-off of each finger (N) in the perturbed `scene`."""
        po = self.finger_pull_off
        if po is None or isinstance(po, float | int):
            return (scene.contact.finger_pull_off,) * FINGER_COUNT
        return tuple(float(a) for a in po)

    def apply_bases(
        self, base: NDArray[np.float64], rng: np.random.Generator
    ) -> NDArray[np.float64]:
        """Effective bases: command + calibration offset + fibre tilt + stage noise."""
        return EffectiveBases(self, rng)(base)


class EffectiveBases:
    """`Perturbation.apply_bases` of bases that arrive piece by piece: each call takes the
    samples after the last and returns the effective bases that one call on all of them
    would (the noise's draws and its recursion go on where they stopped)."""

    def __init__(self, perturb: Perturbation, rng: np.random.Generator) -> None:
        self.perturb = perturb
        self.rng = rng
        self._last: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def __call__(self, base: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self.perturb
        out = np.array(base, dtype=float)
        for v in (p.base_offset, p.tilt):
            a = _triple_pairs("perturb", v)
            if a is not None:
                out += a[None, :, :]
        if p.stage_noise > 0 and len(out):
            command = np.asarray(base, dtype=float)
            err = travel_correlated_error(command, p.stage_noise, p.noise_length, self.rng,
                                          self._last)
            self._last = command[-1], err[-1]
            out += err
        return out


def travel_correlated_error(
    base: NDArray[np.float64], sigma: float, length: float, rng: np.random.Generator,
    before: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> NDArray[np.float64]:
    """A stationary Ornstein-Uhlenbeck error along each axis's travel, (N, 3, 2).

    Between two samples an axis that moved by d keeps a fraction exp(-d / length) of its
    error: a stage holding still keeps its error, set-points far apart are independent,
    and each axis's error has standard deviation `sigma` throughout. `before`, the bases
    and error of the sample before the first, continues that error instead of drawing it.
    """
    q = base.reshape(len(base), -1)
    kick = rng.normal(0.0, sigma, size=q.shape)
    if before is not None:
        q = np.concatenate([before[0].reshape(1, -1), q])
        kick = np.concatenate([before[1].reshape(1, -1), kick])
    rho = np.exp(-np.abs(np.diff(q, axis=0)) / length)
    scale = np.sqrt(1.0 - rho**2)
    from microdex.sim.fast import recursion  # compiled: here, not at import (numba)

    err = recursion(rho, scale, kick)
    return (err if before is None else err[1:]).reshape(base.shape)


def _resized(body: Body, side: float) -> Body:
    """The body with edge `side`: a new square, or any polygon scaled uniformly so that its
    resting edge is `side` long."""
    if not side > 0:
        raise InputError("perturb.side", side, "must be positive")
    if body.shape == "square":
        return Body.square(side, body.thickness, body.material)
    f = side / float(body.edge_lengths[body.resting_edge()])
    verts = tuple((x * f, y * f) for x, y in body.vertices)
    return Body(verts, body.thickness, body.material, body.shape)
