"""The paper's Fig. 11 sequence on paper_220, simulated: what the issue says it must show."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sim_sequences import PaperRun, paper220, paper_sequence

from microdex.sim import Perturbation, Trace, simulate_bases

SCENE = paper220()
MU = SCENE.contact.friction
A_FO = SCENE.contact.finger_pull_off
L = 220e-6
K = 3 * SCENE.finger.young_modulus * (math.pi * SCENE.finger.radius**4 / 4) / (
    SCENE.finger.length**3)


@pytest.fixture(scope="module")
def run() -> PaperRun:
    return paper_sequence(SCENE)


@pytest.fixture(scope="module")
def trace(run: PaperRun) -> Trace:
    return simulate_bases(run.t, run.base, SCENE, phases=run.phases, target_pose=run.target,
                          allowed_slip=run.allowed_slip)


def phase_mask(tr: Trace, name: str) -> np.ndarray:
    m = np.zeros(len(tr.t), dtype=bool)
    for p in tr.phases:
        if p["name"] == name:
            m |= (tr.t >= p["t_start"]) & (tr.t <= p["t_end"])
    return m


def test_success_and_final_angle(trace: Trace) -> None:
    assert trace.outcome.success, trace.outcome
    assert abs(math.degrees(trace.outcome.final_pose.theta) - 180.0) < 0.5
    assert trace.substrate[-1] == "stuck"
    assert np.all(trace.mode[-1] == "free")


def test_no_slip_during_rotations(trace: Trace) -> None:
    rot = [(p["t_start"], p["t_end"]) for p in trace.phases if p["name"] == "rotate"]
    assert len(rot) == 2
    for e in trace.events_of("slip_start"):
        assert not any(a <= e.t <= b for a, b in rot)
    assert not np.any(trace.mode[phase_mask(trace, "rotate")] == "slip")


def test_pick_up_forces(trace: Trace) -> None:
    grip = np.linalg.norm(trace.force[phase_mask(trace, "grasp"), 1:], axis=2).max()
    assert grip == pytest.approx(450e-6, rel=0.05)
    detach = trace.events_of("substrate_detach")
    assert len(detach) == 1
    before = trace.t <= detach[0].t
    peak_y = trace.force[before, 1:, 1].max(axis=0)
    half = SCENE.substrate_pull_off() / 2
    assert half == pytest.approx(110e-6)
    assert peak_y == pytest.approx([half, half], rel=0.10)


def test_rotation_grip_and_regrasp_peak(trace: Trace) -> None:
    m = phase_mask(trace, "rotate")
    held = trace.mode[m] != "free"
    mags = np.linalg.norm(trace.force[m], axis=2)[held]
    assert np.all(np.abs(mags - 225e-6) <= 0.10 * 225e-6)
    # finger 2 stays while finger 1 lands beside finger 3: its force peaks (Fig. 11)
    press = phase_mask(trace, "regrasp_press")
    f2 = np.linalg.norm(trace.force[press, 1], axis=1)
    assert f2.max() > 1.2 * 225e-6
    # three equal springs, two on one edge: the staying finger carries about 4 F_r / 3
    assert f2.max() == pytest.approx(4 * 225e-6 / 3, rel=0.05)


def test_event_sequence(trace: Trace) -> None:
    kinds = [(e.kind, e.finger) for e in trace.events]
    assert kinds.index(("contact_made", 2)) < kinds.index(("substrate_detach", None))
    assert kinds.index(("substrate_detach", None)) < kinds.index(("contact_made", 1))
    assert kinds.index(("contact_made", 1)) < kinds.index(("contact_lost", 3))
    assert kinds.index(("contact_lost", 3)) < kinds.index(("substrate_attach", None))
    assert len(trace.events_of("substrate_attach")) == 1


def check_invariants(tr: Trace, grip: float = 225e-6) -> None:
    """Equilibrium when lifted and all contacts stick, cones, and f = k (B - F)."""
    n = len(tr.t)
    touching = tr.mode != "free"
    # f = k (B - F) for every finger in contact, zero otherwise
    expect = K * (tr.base - tr.tip)
    assert np.allclose(tr.force[touching], expect[touching], rtol=0, atol=1e-12)
    assert np.all(tr.force[~touching] == 0)
    assert np.allclose(tr.tip[~touching], tr.base[~touching], atol=0)
    for j in range(n):
        x, y, th = tr.obj_pose[j]
        c, s = math.cos(th), math.sin(th)
        for i in np.flatnonzero(touching[j]):
            p = tr.contact[j, i] - (x, y)
            q = np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1]])  # object frame
            # the contact lies on the square's boundary
            a = int(np.argmax(np.abs(q)))
            assert abs(abs(q[a]) - L / 2) < 1e-12
            assert abs(q[1 - a]) <= L / 2 + 1e-12
            # the tip circle touches the polygon at the contact point, along the normal:
            # the edge's outward normal, or within the normal cone at a vertex
            nw = (tr.tip[j, i] - tr.contact[j, i]) / 3.5e-6
            assert abs(np.hypot(*nw) - 1) < 1e-6
            n_obj = np.array([c * nw[0] + s * nw[1], -s * nw[0] + c * nw[1]])
            at_vertex = abs(abs(q[1 - a]) - L / 2) < 1e-12
            if at_vertex:
                assert np.all(n_obj * np.sign(q) >= -1.1e-6)  # 1e-6 rad hysteresis
            else:
                edge_n = np.zeros(2)
                edge_n[a] = np.sign(q[a])
                assert np.allclose(n_obj, edge_n, atol=1e-6)
            tw = np.array([-nw[1], nw[0]])
            f = tr.force[j, i]
            normal, tang = -f @ nw, f @ tw
            # the simulator's mode tolerance is 1e-9 k r_circ, 1.4e-12 N here
            assert normal >= -A_FO - 2e-12
            assert abs(tang) <= MU * (normal + A_FO) + 2e-12
        if tr.substrate[j] == "lifted" and np.all(tr.mode[j][touching[j]] == "stick"):
            f = tr.force[j][touching[j]]
            r = tr.contact[j][touching[j]] - (x, y)
            assert np.all(np.abs(f.sum(axis=0)) < 1e-6 * grip)
            torque = (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum()
            assert abs(torque) < 1e-6 * grip * L / 2


def test_invariants_along_the_sequence(trace: Trace) -> None:
    assert (trace.substrate == "lifted").sum() > 1000
    check_invariants(trace)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31), noise=st.floats(0.0, 0.3e-6),
       mu=st.floats(0.25, 0.5), pull=st.floats(0.0, 40e-6))
def test_invariants_under_perturbations(seed: int, noise: float, mu: float, pull: float) -> None:
    global MU, A_FO
    run = paper_sequence(SCENE)
    pert = Perturbation(stage_noise=noise, friction=mu, finger_pull_off=pull)
    tr = simulate_bases(run.t, run.base, SCENE, perturb=pert, seed=seed)
    saved = MU, A_FO
    MU, A_FO = mu, pull
    try:
        check_invariants(tr)
    finally:
        MU, A_FO = saved


def test_a_small_rotation_force_loses_the_object_when_a_sticky_finger_leaves() -> None:
    """With F_r too small to resist the pull-off of the leaving finger 3, the grasp is lost."""
    pull = (0.0, 0.0, 200e-6)  # worst case: no adhesion on the holders, strong on the leaver
    ok = paper_sequence(SCENE, rotation_force=225e-6)
    weak = paper_sequence(SCENE, rotation_force=40e-6)
    pert = Perturbation(finger_pull_off=pull)
    good = simulate_bases(ok.t, ok.base, SCENE, perturb=pert, target_pose=ok.target,
                          allowed_slip=ok.allowed_slip)
    bad = simulate_bases(weak.t, weak.base, SCENE, perturb=pert, target_pose=weak.target,
                         allowed_slip=weak.allowed_slip)
    assert good.outcome.success, good.outcome
    assert not bad.outcome.success
    assert bad.events_of("dropped")
    assert bad.outcome.cause in ("contact_lost", "dropped", "slip_start")
    assert bad.outcome.failure is not None
    regrasp = next(p for p in weak.phases if p["name"] == "regrasp_retract")
    assert regrasp["t_start"] <= bad.outcome.failure.t <= regrasp["t_end"]


def test_a_slip_that_cannot_be_resolved_costs_few_solves(paper_220_plan: object,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """At μ = 0.22 the lift slips and the rotation later reaches states where no set of
    contact modes continues the step; the mode search must then give the step up instead
    of repeating itself (it took 119 509 equilibrium solves, against 1 458 for the nominal
    run; 4 384 now). The held grasp's samples solved in compiled blocks count one solve
    each, and the sample that ends a block one more."""
    import microdex.sim.engine as engine
    from microdex.sim import fast, simulate

    calls = [0]
    solve, run_block = engine.solve, fast.run_block

    def counted(*args: object, **kwargs: object) -> object:
        calls[0] += 1
        return solve(*args, **kwargs)  # type: ignore[arg-type]

    def counted_block(*args: object) -> object:
        rows, last = run_block(*args)  # type: ignore[arg-type]
        calls[0] += len(rows) + 1
        return rows, last

    monkeypatch.setattr(engine, "solve", counted)
    monkeypatch.setattr(fast, "run_block", counted_block)
    nominal = simulate(paper_220_plan)
    n_nominal, calls[0] = calls[0], 0
    slipping = simulate(paper_220_plan, perturb=Perturbation(friction=0.22))
    assert nominal.outcome.success and slipping.outcome.cause == "slip_start"
    assert calls[0] < 5 * n_nominal, (calls[0], n_nominal)
