"""Trace files and perturbations: columns, round trip, atomic writes, reproducibility."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from test_sim_sequences import PaperRun, paper220, paper_sequence

from microdex.errors import InputError
from microdex.io import load_trace
from microdex.sim import Perturbation, Trace, simulate, simulate_bases

SCENE = paper220()


@pytest.fixture(scope="module")
def run() -> PaperRun:
    return paper_sequence(SCENE, dt=10e-3)


@pytest.fixture(scope="module")
def trace(run: PaperRun) -> Trace:
    return simulate_bases(run.t, run.base, SCENE, phases=run.phases, target_pose=run.target,
                          allowed_slip=run.allowed_slip)


def expected_columns() -> list[str]:
    cols = ["t", "obj_x", "obj_y", "obj_theta"]
    for i in (1, 2, 3):
        cols += [f"base{i}_x", f"base{i}_y", f"tip{i}_x", f"tip{i}_y", f"contact{i}_x",
                 f"contact{i}_y", f"force{i}_x", f"force{i}_y", f"mode{i}"]
    return cols


def test_saved_files(trace: Trace, tmp_path: Path) -> None:
    trace.save(tmp_path / "run")
    names = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert names == ["samples.parquet", "summary.json"]  # no temporary files left
    table = pq.read_table(tmp_path / "run" / "samples.parquet")
    assert table.column_names == expected_columns()
    assert table.num_rows == len(trace.t)
    assert set(table.column("mode1").to_pylist()) <= {"stick", "slip", "free"}
    free = np.asarray(table.column("mode2").to_pylist()) == "free"
    assert np.all(np.isnan(table.column("contact2_x").to_numpy()[free]))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    out = summary["outcome"]
    assert out["success"] is True and out["cause"] is None
    assert set(out) >= {"success", "cause", "final_pose", "pose_error"}
    assert out["final_pose"]["theta"] == pytest.approx(math.pi, abs=1e-3)
    assert all({"t", "kind", "finger"} <= set(e) for e in summary["events"])
    assert [p["name"] for p in summary["phases"]][:3] == ["approach", "grasp", "lift"]


def test_round_trip(trace: Trace, tmp_path: Path) -> None:
    back = load_trace(trace.save(tmp_path / "rt"))
    for name in ("t", "obj_pose", "base", "tip", "contact", "force"):
        assert np.array_equal(getattr(back, name), getattr(trace, name), equal_nan=True), name
    assert np.array_equal(back.mode, trace.mode)
    assert np.array_equal(back.substrate, trace.substrate)
    assert back.outcome == trace.outcome
    assert [e.to_dict() for e in back.events] == [e.to_dict() for e in trace.events]
    assert list(back.phases) == list(trace.phases)
    assert back.unresolved == trace.unresolved == ()


def test_save_replaces_files_whole(trace: Trace, tmp_path: Path) -> None:
    d = tmp_path / "again"
    trace.save(d)
    first = (d / "summary.json").read_text()
    trace.save(d)
    assert (d / "summary.json").read_text() == first
    assert sorted(p.name for p in d.iterdir()) == ["samples.parquet", "summary.json"]


def test_load_missing_folder_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        load_trace(tmp_path / "nothing")


def test_same_seed_same_trace(run: PaperRun) -> None:
    pert = Perturbation(stage_noise=0.2e-6, base_offset=((0, 0), (1e-6, 0), (0, -1e-6)))
    a = simulate_bases(run.t, run.base, SCENE, perturb=pert, seed=7)
    b = simulate_bases(run.t, run.base, SCENE, perturb=pert, seed=7)
    c = simulate_bases(run.t, run.base, SCENE, perturb=pert, seed=8)
    assert np.array_equal(a.obj_pose, b.obj_pose) and np.array_equal(a.force, b.force)
    assert not np.array_equal(a.base, c.base)


def test_base_offset_and_tilt_shift_the_effective_bases() -> None:
    t = np.arange(3.0)
    base = np.zeros((3, 3, 2)) + np.array([[-1e-3, 1e-3], [-1e-3, 0], [1e-3, 0]])
    off = ((1e-6, 2e-6), (0.0, 0.0), (-3e-6, 0.0))
    tilt = ((0.0, 0.0), (0.0, 5e-6), (0.0, 0.0))
    tr = simulate_bases(t, base, SCENE, perturb=Perturbation(base_offset=off, tilt=tilt))
    assert np.allclose(tr.base - base, np.array(off) + np.array(tilt))


def test_fibre_tilt_turns_the_object_at_pick_up() -> None:
    """Tilted fibres put the contacts off the edge centres: a pivot, the paper's residual
    rotation at pick-up. Opposite tilts turn the object one way or the other."""
    run = paper_sequence(SCENE)
    lift_end = next(p["t_end"] for p in run.phases if p["name"] == "lift")
    j = np.searchsorted(run.t, lift_end)
    turns = []
    for s in (1, -1):
        tilt = ((0.0, 0.0), (0.0, -s * 10e-6), (0.0, s * 10e-6))
        tr = simulate_bases(run.t[:j], run.base[:j], SCENE, perturb=Perturbation(tilt=tilt))
        assert tr.events_of("substrate_detach")
        turns.append(tr.obj_pose[-1, 2])
    nominal = simulate_bases(run.t[:j], run.base[:j], SCENE)
    assert nominal.obj_pose[-1, 2] == 0.0
    assert turns[0] > 1e-3 and turns[1] < -1e-3  # CCW for a left-low, right-high pair
    assert turns[0] == pytest.approx(-turns[1], rel=1e-6)


def test_physical_overrides_reach_the_physics() -> None:
    scene = Perturbation(friction=0.4, substrate_adhesion=5e3, side=200e-6, radius=3e-6,
                         length=240e-6, young_modulus=300e9, yield_strength=5e9,
                         substrate_friction=0.3).apply_scene(SCENE)
    assert scene.contact.friction == 0.4 and scene.substrate.adhesion == 5e3
    assert scene.substrate.friction == 0.3
    assert float(scene.body.edge_lengths[0]) == pytest.approx(200e-6)
    f = scene.finger
    assert (f.radius, f.length, f.young_modulus, f.yield_strength) == (3e-6, 240e-6, 300e9, 5e9)
    per = Perturbation(finger_pull_off=(0.0, 1e-6, 2e-6))
    assert per.pull_offs(per.apply_scene(SCENE)) == (0.0, 1e-6, 2e-6)


def test_simulate_dispatches_bases_and_plans(run: PaperRun, trace: Trace) -> None:
    tr = simulate((run.t, run.base), SCENE, target_pose=run.target,
                  allowed_slip=run.allowed_slip)
    assert np.array_equal(tr.obj_pose, trace.obj_pose)

    class Samples:
        t, base = run.t, run.base

    class FakePlan:
        scene = SCENE
        samples = Samples()
        phases = tuple(type("P", (), dict(p))() for p in run.phases)

    via_plan = simulate(FakePlan(), supports=None)
    assert via_plan.outcome.success, via_plan.outcome
    assert [p["name"] for p in via_plan.phases] == [p["name"] for p in run.phases]
    with pytest.raises(InputError):
        simulate((run.t, run.base))
    with pytest.raises(InputError):
        simulate(42, SCENE)


def test_describe_names_outcome_and_events(trace: Trace) -> None:
    text = trace.describe()
    assert text.splitlines()[0] == "success"
    assert "substrate_detach" in text and "µN" in text
