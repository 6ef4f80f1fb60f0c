"""The gait search's shortcuts (issue 15) decide as the full moves and checks would: a
regrasp's hand-over is built from `moves.arrival`, where every clear route ends, and its
commanded bases are checked (`Clearance.bases_clear`) before its equilibrium is solved."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from microdex.io import load_scene
from microdex.mechanics.supports import support_gaps
from microdex.planning.gait import pickup_orders, third_finger
from microdex.planning.moves import State, arrival, linear_bases, turn
from microdex.planning.planner import _Planner, grasp_force
from microdex.planning.routing import approach, retreat

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def held() -> tuple[_Planner, State]:
    """paper_220 picked up and turned by its first 90° step."""
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    task = dataclasses.replace(scene.task, grasp_force=grasp_force(scene, scene.task))
    p = _Planner(scene, task)
    picked = next(r for pair in pickup_orders(p.layout, p.steps[0])
                  if (r := p.pick_up(*pair)) is not None)
    _, st = turn(p.g, picked[1], p.steps[0])
    return p, st


def test_every_clear_approach_ends_at_arrival(held: tuple[_Planner, State]) -> None:
    p, st = held
    sp, pose = p.space, st.pose
    assert st.grip is not None
    free = third_finger(st.grip.left, st.grip.right)
    ended = retreated = 0
    for on_left in (True, False):
        for y in np.linspace(-0.8, 0.8, 7) * p.g.half_height:
            goal = sp.edge_base(pose, on_left, float(y), 0.0, -p.g.gap)
            r = approach(sp, "regrasp", st, {free: (goal, sp.outward(pose, on_left))})
            if r is None:
                continue
            ended += 1
            assert np.array_equal(r[1].base, arrival(p.g, st, {free: goal}).base)
            assert np.array_equal(r[1].base[free], goal)
            back = retreat(sp, "regrasp", r[1], {free: sp.outward(pose, on_left)})
            if back is not None:  # and back to the park
                assert np.array_equal(back[1].base,
                                      arrival(p.g, r[1], {free: sp.park(free, pose)}).base)
                retreated += 1
    assert ended >= 4 and retreated >= 2


def test_bases_clear_is_the_bases_part_of_clear(held: tuple[_Planner, State]) -> None:
    p, st = held
    sp = p.space
    assert st.grip is not None
    free = third_finger(st.grip.left, st.grip.right)
    park = st.base[free]
    up = next(i for i in (st.grip.left, st.grip.right)  # the gripping finger whose
              if math.sin(p.layout.support_directions[i]) > 0.9)  # support points up
    seen = set()
    for k, target in enumerate((park + [0.0, 30e-6], st.base[up] + [0.0, 1e-3],
                                park - [0.0, 1e-3])):
        s, base = linear_bases(st, {free: target})
        assert s[0] == 0.0 and s[-1] == 1.0
        assert np.array_equal(base[0], st.base)
        assert base[-1, free] == pytest.approx(target, abs=1e-18)
        gap = float(support_gaps(p.layout, base).min())  # independent of the cache
        low = float(base[..., 1].min()) - p.g.radius
        expect = gap > 0 and low >= p.g.level - 1e-9
        seen.add((gap > 0, low >= p.g.level))
        assert sp.bases_clear(base) is expect, k
    assert seen == {(True, True), (False, True), (True, False)}  # clear, supports overlapping,
    # a fibre below the substrate
