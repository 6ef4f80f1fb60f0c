"""A run grown piece by piece (`GrowingRun`, `engine.Run`, `EffectiveBases`) goes through the
states of one simulation of all the samples, bit for bit: the engine is causal, and the
stage noise's draws and recursion go on where the last piece stopped."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from microdex.errors import InputError
from microdex.sim.perturb import EffectiveBases, Perturbation
from microdex.sim.simulate import GrowingRun, simulate_bases

PERTURB = Perturbation(friction=0.3, substrate_adhesion=2e3, stage_noise=0.4e-6,
                       base_offset=((1e-6, -2e-6), (0.0, 1.5e-6), (-1e-6, 0.0)),
                       tilt=((0.3e-6, 0.0), (0.0, -0.2e-6), (0.1e-6, 0.1e-6)))


def _cuts(n: int, rng: np.random.Generator, pieces: int) -> list[int]:
    """`pieces` - 1 cut points in 1..n-1, the first sample alone as its own piece."""
    inner = rng.choice(np.arange(2, n), size=pieces - 2, replace=False)
    return [0, 1, *sorted(int(c) for c in inner), n]


@pytest.mark.parametrize("pieces_seed", [(2, 0), (7, 1), (40, 2)])
def test_a_grown_run_goes_through_the_states_of_one_run(paper_220_plan, pieces_seed) -> None:
    pieces, seed = pieces_seed
    t, base = paper_220_plan.samples.t, paper_220_plan.samples.base
    scene = paper_220_plan.scene
    whole = simulate_bases(t, base, scene, perturb=PERTURB, seed=11)
    grown = GrowingRun(scene, perturb=PERTURB, seed=11)
    cuts = _cuts(len(t), np.random.default_rng(seed), pieces)
    for a, b in itertools.pairwise(cuts):
        rec = grown.extend(t[a:b], base[a:b])
        upto = int(np.searchsorted(whole.t, t[b - 1], side="right"))
        assert np.array_equal(np.asarray(rec.t), whole.t[:upto])  # the same events' samples
        assert np.array_equal(rec.pose, whole.obj_pose[:upto])
    assert np.array_equal(rec.tip, whole.tip)
    assert np.array_equal(rec.bases, whole.base)
    assert np.array_equal(rec.force, whole.force)
    assert np.array_equal(rec.contact, whole.contact, equal_nan=True)
    for j in range(len(whole.t)):
        pose, tip, bases = rec.sample(j)
        assert np.array_equal(pose, whole.obj_pose[j]) and np.array_equal(tip, whole.tip[j])
        assert np.array_equal(bases, whole.base[j])
    at_once = GrowingRun(scene, perturb=PERTURB, seed=11).extend(t, base)
    assert rec.events == at_once.events and len(rec.events) > 5  # the mode changes


def test_the_stage_noise_of_pieces_is_the_noise_of_the_whole() -> None:
    rng = np.random.default_rng(3)
    base = np.cumsum(rng.normal(0, 2e-6, size=(500, 3, 2)), axis=0)
    whole = PERTURB.apply_bases(base, np.random.default_rng(9))
    stream = EffectiveBases(PERTURB, np.random.default_rng(9))
    parts = [stream(base[a:b]) for a, b in ((0, 1), (1, 2), (2, 170), (170, 171), (171, 500))]
    assert np.array_equal(np.concatenate(parts), whole)
    # and the noise is there: an error of about the stage noise's sigma on every axis
    err = whole - base - np.asarray(PERTURB.base_offset) - np.asarray(PERTURB.tilt)
    assert 0.3e-6 < err.std() < 0.5e-6


def test_a_piece_that_does_not_follow_is_refused_in_one_line(paper_220_plan) -> None:
    t, base = paper_220_plan.samples.t, paper_220_plan.samples.base
    grown = GrowingRun(paper_220_plan.scene)
    grown.extend(t[:10], base[:10])
    with pytest.raises(InputError, match=r"^t: .* must follow the last sample at"):
        grown.extend(t[5:10], base[5:10])
    with pytest.raises(InputError, match=r"^base: "):
        grown.extend(t[10:12], base[10:11])
