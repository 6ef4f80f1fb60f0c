"""The contact loads of a plan's samples (assemble.contact_loads: |F|, the normal and
tangential parts on the edges, touching, the friction-cone ratio), compiled
(fast_loads.py, where numba is loaded) and in numpy, are the same bits; and the cone ratio
is |T| / (N + A) from the edge normals at each sample, written here from the geometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.planning import plan
from microdex.planning.assemble import _detaching_mask, _moves, contact_loads
from microdex.planning.fast_loads import contact_loads as compiled_loads
from microdex.planning.planner import build_sequence, grasp_force

OPTIONS = ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
           "blend_lift_and_place")


@pytest.mark.parametrize("options", [False, True])
def test_compiled_loads_are_numpys_bits(options: bool, kernels_path: str) -> None:
    scene = paper220()
    task = dataclasses.replace(scene.task, rotation=math.radians(360),
                               **dict.fromkeys(OPTIONS, options))
    s = plan(scene, task).samples
    seq = build_sequence(scene, dataclasses.replace(task, grasp_force=grasp_force(scene, task)))
    detaching = _detaching_mask([seg for i, seg in enumerate(seq.segments)
                                 if i == 0 or _moves(seg.base)])
    assert detaching.shape == (len(s.t), 3) and detaching.any()
    turn = np.cos(s.object_pose[:, 2]), np.sin(s.object_pose[:, 2])
    pull_off = scene.contact.finger_pull_off
    got = contact_loads(s, turn, detaching, pull_off)  # numpy, or compiled (kernels_path)
    want = compiled_loads(s.contact_point, s.force, s.object_pose, *turn, detaching, pull_off)
    for a, b in zip(got, want, strict=True):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    fmag, normal, tangential, touching, cone = got
    # independently: the edge's outward normal in the work frame, from the contact's side
    side = np.sign((s.contact_point[..., 0] - s.object_pose[:, None, 0]) * turn[0][:, None]
                   + (s.contact_point[..., 1] - s.object_pose[:, None, 1]) * turn[1][:, None])
    n_world = np.stack([side * turn[0][:, None], side * turn[1][:, None]], axis=-1)
    pressed = -(s.force * n_world).sum(axis=-1)
    on = touching & (pressed > 0)
    assert np.allclose(normal[on], pressed[on], rtol=1e-12, atol=1e-18)
    load = pressed + np.where(detaching, pull_off, 0.0)
    np.testing.assert_allclose(cone[on], np.abs(tangential[on]) / load[on], rtol=1e-12)
    np.testing.assert_allclose(fmag, np.linalg.norm(s.force, axis=-1), rtol=1e-15)
    assert (cone[~touching] == 0).all() and touching.sum() > len(s.t)
