"""`[task] relax_while_rising`: the grip relaxes from the grasp force to F_r while the lift
raises the object (one diagonal move) instead of after it, against the same plan without
the option and closed forms of eq. (1) and the rest-to-rest time law."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.planning import plan
from microdex.planning.plan import Plan
from microdex.planning.timing import TRACKING_SHARE
from microdex.sim import simulate_plan

SCENE = load_scene(EXAMPLES / "paper_220um.toml")


def planned(relax: bool) -> Plan:
    return plan(SCENE, dataclasses.replace(SCENE.task, relax_while_rising=relax))


def span(p: Plan) -> float:
    a, b = p.manipulation_span()
    return b - a


def test_the_relax_runs_during_the_rise_and_its_time_is_saved() -> None:
    """The rise's largest axis is y (48 µm) and the relax moves each base by
    (F_g - F_r)/k = 24.9 µm in x (eq. (1), the grasp line along x at mid-edge), so the
    combined move takes the rise's time and the plan saves the relax's rest-to-rest time
    2 sqrt(d / a) at the time law's acceleration share."""
    on, off = planned(True), planned(False)
    f = SCENE.finger
    k = 3 * f.young_modulus * (math.pi * f.radius**4 / 4) / f.length**3
    d = (SCENE.task.grasp_force - SCENE.task.rotation_force) / k
    assert d == pytest.approx(24.86e-6, rel=1e-3)
    relax = 2 * math.sqrt(d / (TRACKING_SHARE * SCENE.stages.acceleration))
    assert span(off) - span(on) == pytest.approx(relax, rel=1e-6)
    assert off.execution_time_s - on.execution_time_s == pytest.approx(relax, rel=1e-6)
    assert on.gait == off.gait
    assert all(c.ok or c.warning for c in on.checks)


def test_the_grip_falls_to_the_rotation_force_while_the_object_rises() -> None:
    """In the lift, once the object has left the substrate, the squeeze of each gripping
    finger falls monotonically to F_r while the object rises to the same height as without
    the option."""
    on, off = planned(True), planned(False)
    lift = next(ph for ph in on.phases if ph.name == "lift")
    s = on.samples
    m = (s.t >= lift.t_start) & (s.t <= lift.t_end)
    height = s.object_pose[m, 1]
    rising = np.flatnonzero(np.diff(height) > 0)
    squeeze = np.abs(s.force[m][:, 1:, 0])  # fingers 2 and 3 pick paper_220 up
    after = squeeze[rising[0]:]
    assert (np.diff(after, axis=0) <= 1e-12).all()
    assert after[0] == pytest.approx([SCENE.task.grasp_force] * 2, rel=1e-6)
    assert after[-1] == pytest.approx([SCENE.task.rotation_force] * 2, rel=1e-6)
    off_lift = next(ph for ph in off.phases if ph.name == "lift")
    end_off = off.samples.object_pose[off.samples.t.searchsorted(off_lift.t_end)]
    assert height[-1] == pytest.approx(end_off[1], abs=1e-12)


def test_the_simulator_agrees() -> None:
    on, off = planned(True), planned(False)
    tr = simulate_plan(on, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert tr.outcome.success, tr.outcome
    ref = simulate_plan(off, position_tol=1e-6, angle_tol=math.radians(0.1))
    assert Counter((e.kind, e.finger) for e in tr.events) == \
        Counter((e.kind, e.finger) for e in ref.events)
