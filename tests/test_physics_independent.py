"""The simulator's physics recomputed independently of its code: statics of every recorded
state (all contact modes, all substrate modes), potential energy, the elastica by shooting,
the pick-up threshold of eq. (2) in closed form, and the symmetries of the plane (a
translation along the substrate, the mirror x -> -x).

Everything expected here is written from the paper's equations and DESIGN.md section 1 with
this file's own arithmetic: the trace's recorded contacts, tips, bases and forces are the
only inputs taken from the simulator.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_elastica import shooting
from test_sim_sequences import paper220, paper_sequence

from microdex.model import ModelOptions
from microdex.sim import Perturbation, Trace, simulate_bases

SCENE = paper220()
PEEL = dataclasses.replace(SCENE, model=ModelOptions(face="peel"))  # a face that can peel
L = 220e-6
RD = 3.5e-6
H = 250e-6
EI = 400e9 * math.pi * RD**4 / 4  # E I of the paper's fibre, I = pi R^4 / 4
K = 3 * EI / H**3  # cantilever tip stiffness, eq. (1)
A_SO = 10e3 * L * 100e-6  # substrate pull-off f_ad * edge * h, eq. (14): 220 uN
F_TOL = 5e-12  # N: a few times the simulator's mode tolerance (1e-9 k r_circ = 1.4e-12 N)
SUM_TOL = 2e-9  # N: a resultant of forces of ~500 uN, known to ~1e-6 of them (sum_tol)


def _frames(tr: Trace, j: int, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal (contact to tip centre, out of the object) and tangent (normal turned by
    +90 deg) of finger i's contact at sample j, from the recorded tip and contact."""
    n = (tr.tip[j, i] - tr.contact[j, i]) / RD
    return n, np.array([-n[1], n[0]])


def _object_frame(tr: Trace, j: int, p: np.ndarray) -> np.ndarray:
    x, y, th = tr.obj_pose[j]
    c, s = math.cos(th), math.sin(th)
    d = p - (x, y)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def _check_rolling(tr: Trace, j: int, i: int, counts: dict[str, int]) -> None:
    """Finger i sticks at samples j - 1 and j: on one edge (the same object-frame normal,
    not on a vertex) its contact moved along the edge by -R_d (theta_j - theta_j-1)."""
    q0 = _object_frame(tr, j - 1, tr.contact[j - 1, i])
    q1 = _object_frame(tr, j, tr.contact[j, i])
    n0 = _object_frame(tr, j - 1, tr.tip[j - 1, i]) - q0
    n1 = _object_frame(tr, j, tr.tip[j, i]) - q1
    a = int(np.argmax(np.abs(q1)))  # the square's edge |q_a| = L/2, inside its ends
    on_edge = abs(abs(q1[a]) - L / 2) < 1e-12 and abs(q1[1 - a]) < L / 2 - 1e-9
    if not (on_edge and np.allclose(n0, n1, rtol=0, atol=1e-9 * RD)):
        return  # onto or round a vertex: no rolling on an edge to check
    tangent = np.array([-n1[1], n1[0]]) / RD
    dth = tr.obj_pose[j, 2] - tr.obj_pose[j - 1, 2]
    assert (q1 - q0) @ tangent == pytest.approx(-RD * dth, rel=1e-6, abs=1e-13)
    assert abs((q1 - q0) @ n1) < 1e-13  # and stays on the edge
    counts["rolled"] += abs(dth) > 1e-6


def face_moment(tr: Trace, j: int) -> float:
    """Moment of the finger forces about the midpoint of the face on the substrate (the
    square's lowest edge) at sample j."""
    x, y, th = tr.obj_pose[j]
    c, s = math.cos(th), math.sin(th)
    verts = SCENE.body.points @ np.array([[c, s], [-s, c]]) + (x, y)
    low = np.argsort(verts[:, 1])[:2]
    mid = verts[low].mean(axis=0)
    on = tr.mode[j] != "free"
    r, f = tr.contact[j][on] - mid, tr.force[j][on]
    return float((r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum())


def check_statics(tr: Trace, mu: float, pull_off: float, mu_s: float,
                  peel: bool = False) -> dict[str, int]:
    """Assert the statics of every recorded sample; return how many samples of each kind
    were checked (so that a caller can insist the interesting states occurred).

    - each contact's tip circle touches the polygon at the contact point (|tip - c| = R_d),
      the force is k (B - tip) (eq. (1)), and N >= -A_fo;
    - a sticking contact lies in the cone |T| <= mu (N + A_fo), a slipping one on it;
    - lifted (any modes): sum f = 0 and sum (c - O) x f = 0, eq. (4) generalised;
    - stuck on a face: the reaction -sum f within the substrate's pull-off and cone, and
      its moment about the face's middle within what the face can take: with a tensile
      stress of at most f_ad (pull-off f_ad S, eq. (14)) and any compression, a face of
      length L resists |M| <= (A_so - sum f_y) L / 2 (the whole face pulling at f_ad, all
      the compression at one end); past it the face peels from the other end (checked when
      `peel`: the scene's `[model] face = "peel"`);
      sliding: on the cone, and the object moves the way the fingers push it;
    - on a corner: no torque about the corner, whose reaction -sum f holds (pull-off A_c)
      and sticks in its cone, or, sliding, sits on the cone;
    - from one sample to the next a contact that sticks on an edge rolls without sliding:
      in the object frame it moves along the edge by -R_d dtheta (DESIGN.md 1, eq. (6)).
    """
    counts = {"rolled": 0, "slip": 0, "lifted": 0, "lifted_slip": 0, "stuck": 0, "sliding": 0,
              "corner": 0, "corner_sliding": 0}
    touching = tr.mode != "free"
    assert np.allclose(tr.force[touching], K * (tr.base - tr.tip)[touching], rtol=0,
                       atol=1e-12)
    assert np.all(tr.force[~touching] == 0.0)
    gap = np.linalg.norm(tr.tip - tr.contact, axis=2)[touching]
    assert np.allclose(gap, RD, rtol=1e-9, atol=0)
    for j in range(len(tr.t)):
        x, y, th = tr.obj_pose[j]
        for i in np.flatnonzero(touching[j]):
            n, t = _frames(tr, j, i)
            if j and tr.mode[j, i] == "stick" and tr.mode[j - 1, i] == "stick":
                _check_rolling(tr, j, i, counts)
            f = tr.force[j, i]
            normal, tang = -f @ n, f @ t
            assert normal >= -pull_off - F_TOL
            limit = mu * (normal + pull_off)
            if tr.mode[j, i] == "stick":
                assert abs(tang) <= limit + F_TOL
            else:
                counts["slip"] += 1
                assert abs(tang) == pytest.approx(limit, rel=1e-9, abs=F_TOL)
        f = tr.force[j][touching[j]]
        r = tr.contact[j][touching[j]] - (x, y)
        fx, fy = f.sum(axis=0) if len(f) else (0.0, 0.0)
        torque = float((r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum())
        sub = tr.substrate[j]
        if sub == "lifted":
            counts["lifted"] += 1
            counts["lifted_slip"] += bool(np.any(tr.mode[j] == "slip"))
            assert abs(fx) < SUM_TOL and abs(fy) < SUM_TOL
            assert abs(torque) < SUM_TOL * L
        elif sub == "stuck":
            counts["stuck"] += 1
            assert fy <= A_SO + SUM_TOL  # the face holds: pulled less than its pull-off
            assert abs(fx) <= mu_s * (A_SO - fy) + SUM_TOL  # and sticks in its cone
            if peel:  # the face takes the moment: it has not peeled
                assert abs(face_moment(tr, j)) <= (A_SO - fy) * L / 2 + SUM_TOL * L
        elif sub == "sliding":
            counts["sliding"] += 1
            assert abs(fx) == pytest.approx(mu_s * (A_SO - fy), abs=SUM_TOL)
            if j > 0 and tr.substrate[j - 1] == "sliding":
                assert np.sign(x - tr.obj_pose[j - 1, 0]) * np.sign(fx) >= 0
        elif sub in ("corner", "corner_sliding"):
            counts[str(sub)] += 1
            c, s = math.cos(th), math.sin(th)
            verts = SCENE.body.points @ np.array([[c, s], [-s, c]]) + (x, y)
            low = verts[np.argmin(verts[:, 1])]
            rc = tr.contact[j][touching[j]] - low
            assert abs(float((rc[:, 0] * f[:, 1] - rc[:, 1] * f[:, 0]).sum())) < SUM_TOL * L
            a_c = 10e3 * 100e-6 * 1e-6  # a corner's pull-off: f_ad h x 1 um (DESIGN.md 5)
            assert -fy >= -a_c - SUM_TOL  # the corner holds
            if sub == "corner":
                assert abs(fx) <= mu_s * (a_c - fy) + SUM_TOL
            else:
                assert abs(fx) == pytest.approx(mu_s * (a_c - fy), abs=SUM_TOL)
    return counts


@pytest.mark.parametrize("mu", [0.25, 0.3])
def test_statics_of_every_state_of_the_paper_sequence(mu: float) -> None:
    """The hand-written Fig. 11 sequence: lifted with sticking and slipping contacts, stuck
    on the substrate before the pick-up and after the release."""
    run = paper_sequence(SCENE)
    tr = simulate_bases(run.t, run.base, SCENE, perturb=Perturbation(friction=mu))
    counts = check_statics(tr, mu, 20e-6, 0.25)
    assert counts["lifted"] > 1000 and counts["stuck"] > 100
    assert counts["lifted_slip"] >= 1 and counts["slip"] > 50 and counts["rolled"] > 1000


def test_statics_of_a_grip_too_weak_to_lift() -> None:
    """At mu = 0.2 the squeeze cannot lift (eq. (2) needs 0.234): the fingers slip up the
    faces and drag the object along the substrate, which then sits on its friction limit.
    With a face that can peel, the rotation's couple peels it off instead: the square turns
    on its corner and drags that along the substrate."""
    run = paper_sequence(SCENE)
    pert = Perturbation(friction=0.2, finger_pull_off=0.0)
    tr = simulate_bases(run.t, run.base, SCENE, perturb=pert)
    counts = check_statics(tr, 0.2, 0.0, 0.25)
    assert counts["sliding"] > 10 and counts["slip"] > 1000 and counts["lifted"] == 0
    tp = simulate_bases(run.t, run.base, PEEL, perturb=pert)
    counts = check_statics(tp, 0.2, 0.0, 0.25, peel=True)
    assert counts["corner"] > 100 and counts["corner_sliding"] > 100 and counts["slip"] > 1000


def test_a_low_push_slides_the_square_at_the_substrate_friction_limit() -> None:
    """One finger pushes the square's left face 50 um above the substrate: the face slides
    when the push reaches mu_s A_so = 55 uN, and keeps that force while it slides. Its
    moment, 55 uN x 50 um, is far below the face's A_so L / 2 = 24 nN m: no peel."""
    p0 = SCENE.initial_pose
    x_touch = p0.x - L / 2 - RD
    y = p0.y - L / 2 + 50e-6
    t = np.linspace(0.0, 2.0, 801)
    base = np.repeat(np.array([[p0.x, p0.y + 400e-6], [x_touch - 5e-6, y],
                               [p0.x + 400e-6, p0.y]])[None], len(t), axis=0)
    base[:, 1, 0] = x_touch - 5e-6 + 30e-6 * t  # 30 um/s to the right
    tr = simulate_bases(t, base, SCENE)
    counts = check_statics(tr, 0.25, 20e-6, 0.25)
    assert counts["sliding"] > 100
    start = tr.events_of("slip_start")
    assert start and start[0]["contact"] == "substrate"
    t_slide = (5e-6 + 0.25 * A_SO / K) / 30e-6  # touch after 5 um, then k dx = mu_s A_so
    assert start[0].t == pytest.approx(t_slide, abs=4e-6)
    slid = tr.substrate == "sliding"
    assert tr.force[slid, 1, 0] == pytest.approx(0.25 * A_SO, rel=1e-6)
    assert np.all(np.diff(tr.obj_pose[slid, 0]) > 0)


def _tip_of_pose(tr: Trace, j: int, i: int, pose: np.ndarray) -> np.ndarray:
    """Where finger i's tip centre goes when the object moves from its pose at sample j to
    `pose`, the contact sticking: the tip rolls without sliding on the edge (the fibre does
    not spin), so the contact moves along the edge by -R_d dtheta (the drift of eq. (6)),
    and the tip centre sits R_d out along the turned normal."""
    x0, y0, th0 = tr.obj_pose[j]
    x, y, th = pose
    n0, t0 = _frames(tr, j, i)
    dth = th - th0
    rot = np.array([[math.cos(dth), -math.sin(dth)], [math.sin(dth), math.cos(dth)]])
    c = tr.contact[j, i] - (x0, y0) - RD * dth * t0  # object frame of sample j, rolled
    return np.array([x, y]) + rot @ c + RD * (rot @ n0)


def test_held_pose_minimises_the_spring_energy() -> None:
    """A lifted grasp whose contacts stick sits at a strict minimum of the springs' energy
    V = sum k |B_i - tip_i(pose)|^2 / 2 (virtual work with rolling contacts): by central
    differences here, its gradient in (x, y, theta) vanishes and its Hessian is positive
    definite at the simulated pose."""
    run = paper_sequence(SCENE)
    tr = simulate_bases(run.t, run.base, SCENE)
    rotate = next(p for p in run.phases if p["name"] == "rotate")
    picks = np.flatnonzero((tr.substrate == "lifted") & (tr.t > rotate["t_start"])
                           & (tr.t < rotate["t_end"]))[::150]
    assert len(picks) >= 3
    h = 1e-3  # steps of 1 nm and 1 urad: z is in um, um, mrad
    unit = np.eye(3) * h
    for j in picks:
        held = np.flatnonzero(tr.mode[j] == "stick")
        assert len(held) == 2 and np.all(tr.mode[j][tr.mode[j] != "free"] == "stick")
        ref = tr.obj_pose[j]

        def energy(z: np.ndarray, j: int = j, held: np.ndarray = held,
                   ref: np.ndarray = ref) -> float:
            pose = ref + np.array([z[0] * 1e-6, z[1] * 1e-6, z[2] * 1e-3])
            return sum(0.5 * K * float(np.sum((tr.base[j, i] - _tip_of_pose(tr, j, i, pose))
                                              ** 2)) for i in held) * 1e12  # pJ

        def grad(z: np.ndarray) -> np.ndarray:
            return np.array([(energy(z + u) - energy(z - u)) / (2 * h) for u in unit])

        hess = np.array([(grad(u) - grad(-u)) / (2 * h) for u in unit])
        # k = 9 pJ/um^2: 0.1 nm from the minimum the gradient is ~1e-3 pJ/um; the
        # rounding of V (~6000 pJ) over 2 h leaves ~1e-9
        assert np.abs(grad(np.zeros(3))).max() < 1e-5
        assert np.all(np.linalg.eigvalsh(0.5 * (hess + hess.T)) > 0.01)
        assert hess[0, 0] == pytest.approx(2 * K * 1e-12 * 1e12, rel=1e-4)  # two springs


def test_elastica_forces_follow_an_independent_shooting_solution() -> None:
    """Simulated with the elastica (`[model] fibre`), every fibre in contact pushes along its
    bending d = B - tip with the force that the shooting elastica (test_sim_elastica) needs
    for the deflection |d|: solved here for alpha = F H^2 / EI by bisection on it."""
    scene = dataclasses.replace(SCENE, model=ModelOptions("elastica"))
    run = paper_sequence(SCENE)
    tr = simulate_bases(run.t, run.base, scene)
    assert tr.outcome.success
    rows = [(j, i) for j, i in zip(*np.nonzero(tr.mode != "free"), strict=True)]
    for j, i in rows[:: max(1, len(rows) // 12)]:
        d = tr.base[j, i] - tr.tip[j, i]
        f = tr.force[j, i]
        bend = float(np.hypot(*d))
        assert abs(f[0] * d[1] - f[1] * d[0]) <= 1e-9 * np.hypot(*f) * bend  # along d
        lo, hi = 0.0, 3.0
        for _ in range(40):  # deflection / H grows with alpha
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if shooting(mid)[0] * H < bend else (lo, mid)
        assert float(np.hypot(*f)) == pytest.approx(0.5 * (lo + hi) * EI / H**2, rel=1e-3)


def test_symmetric_pick_up_detaches_when_each_finger_carries_half_the_pull_off() -> None:
    """Eq. (2): two facing fingers at the same height lift each with A_so / 2. While the
    face is stuck a sticking finger's y-force is k times its base's rise since the squeeze
    (the object does not move), so the face lets go when 2 k dy(t) = A_so: located in the
    commanded trajectory here, against the simulator's detach event."""
    run = paper_sequence(SCENE)
    tr = simulate_bases(run.t, run.base, SCENE)
    lift = next(p for p in run.phases if p["name"] == "lift")
    m = (run.t >= lift["t_start"]) & (run.t <= lift["t_end"])
    rise = run.base[m, 1:, 1] - run.base[m][0, 1:, 1]  # (samples, fingers 2 and 3)
    assert np.allclose(rise[:, 0], rise[:, 1], rtol=0, atol=1e-15)
    need = A_SO / (2 * K)
    k = int(np.argmax(rise[:, 0] >= need))
    ts = run.t[m]
    t_detach = ts[k - 1] + (need - rise[k - 1, 0]) / (rise[k, 0] - rise[k - 1, 0]) * (
        ts[k] - ts[k - 1])  # linear between samples: the bases move linearly between them
    ev = tr.events_of("substrate_detach")
    assert len(ev) == 1
    assert ev[0].t == pytest.approx(t_detach, abs=2e-6)  # the bisection's time tolerance
    # the event is the first state past the threshold: within the time tolerance, 2 k v dt
    # (bases rising at most 105 um/s: 3.8e-9 N)
    assert ev[0]["pull"] == pytest.approx(A_SO, abs=4e-9)
    j = int(np.argmax(tr.t >= ev[0].t))
    assert tr.force[j - 1, 1:, 1] == pytest.approx([A_SO / 2, A_SO / 2], rel=1e-3)


@pytest.fixture(scope="module")
def reference() -> tuple[np.ndarray, np.ndarray, Trace]:
    run = paper_sequence(SCENE)
    return run.t, run.base, simulate_bases(run.t, run.base, SCENE)


def _same_events(a: Trace, b: Trace) -> None:
    assert [(e.kind, e.finger) for e in a.events] == [(e.kind, e.finger) for e in b.events]
    assert np.allclose([e.t for e in a.events], [e.t for e in b.events], rtol=0, atol=4e-6)


def test_translation_along_the_substrate_changes_nothing(
        reference: tuple[np.ndarray, np.ndarray, Trace]) -> None:
    """The whole scene (object and bases) moved by 137 um along the substrate: the same
    forces and events, every position moved by the same 137 um."""
    t, base, tr = reference
    dx = 137e-6
    moved = dataclasses.replace(SCENE, object_x=SCENE.object_x + dx)
    tm = simulate_bases(t, base + [dx, 0.0], moved)
    _same_events(tr, tm)
    assert np.allclose(tm.obj_pose - tr.obj_pose, [dx, 0.0, 0.0], rtol=0, atol=1e-11)
    assert np.allclose(tm.force, tr.force, rtol=0, atol=1e-10)
    assert np.array_equal(tm.mode, tr.mode)


def test_mirror_image_of_the_sequence(reference: tuple[np.ndarray, np.ndarray, Trace]) -> None:
    """The mirror x -> 2 x0 - x about the square's centre (a square is its own mirror image)
    of the bases is a physical run too: the object turns by -theta, the forces' x components
    flip, the same events occur at the same times (rolling, friction and adhesion have no
    handedness; the finger numbering does not matter without supports)."""
    t, base, tr = reference
    x0 = SCENE.object_x
    mirrored = base.copy()
    mirrored[..., 0] = 2 * x0 - base[..., 0]
    tm = simulate_bases(t, mirrored, SCENE)
    _same_events(tr, tm)
    flip = np.array([-1.0, 1.0])
    assert np.allclose(tm.obj_pose[:, 0], 2 * x0 - tr.obj_pose[:, 0], rtol=0, atol=1e-11)
    assert np.allclose(tm.obj_pose[:, 1], tr.obj_pose[:, 1], rtol=0, atol=1e-11)
    assert np.allclose(tm.obj_pose[:, 2], -tr.obj_pose[:, 2], rtol=0, atol=1e-9)
    assert np.allclose(tm.force, tr.force * flip, rtol=0, atol=1e-10)
    assert np.array_equal(tm.mode, tr.mode)


@pytest.mark.parametrize(("finger", "corner"), [(3, 0), (2, 1)])
def test_a_one_sided_pull_peels_the_face_off_the_substrate(finger: int, corner: int) -> None:
    """With `[model] face = "peel"`: fingers 2 and 3 squeeze the square's side faces at
    mid-height with 500 uN, then one finger's base alone rises. The pull-off is a tensile
    stress of at most f_ad over the face (eq. (14)), so the face resists a moment of
    (A_so - sum f_y) L / 2 about its middle; the lift f_y puts f_y L / 2 on it (the
    squeeze's moments cancel), so the face peels off about the end away from the lifting
    finger (finger 3 on the right: the lower left corner, vertex 0; finger 2: the lower
    right, vertex 1) when f_y = A_so / 2 = 110 uN (k dy = 12.2 um), before that finger
    slips (mu (N + A_fo) = 130 uN) or the whole pull reaches A_so."""
    p0 = SCENE.initial_pose
    half = L / 2 + RD
    grip = 500e-6 / K
    start = np.array([[p0.x, p0.y + 400e-6], [p0.x - half - 5e-6, p0.y],
                      [p0.x + half + 5e-6, p0.y]])
    n = 401
    t = np.linspace(0.0, 2.0, 2 * n - 1)
    base = np.repeat(start[None], len(t), axis=0)
    squeeze = np.linspace(0.0, 1.0, n)
    base[:n, 1, 0] = start[1, 0] + (5e-6 + grip) * squeeze
    base[:n, 2, 0] = start[2, 0] - (5e-6 + grip) * squeeze
    base[n:, 1, 0], base[n:, 2, 0] = base[n - 1, 1, 0], base[n - 1, 2, 0]
    rise = 30e-6 * np.linspace(0.0, 1.0, n)[1:]
    base[n:, finger - 1, 1] = start[finger - 1, 1] + rise
    tr = simulate_bases(t, base, PEEL)
    check_statics(tr, 0.25, 20e-6, 0.25, peel=True)  # in particular: no stuck face past it
    off = [e for e in tr.events if e.kind in ("substrate_detach", "slip_start")]
    assert off and off[0].kind == "substrate_detach" and off[0]["reason"] == "peel"
    t_peel = 1.0 + (A_SO / 2 / K) / 30e-6  # the base rises 30 um/s from t = 1 s
    # the bisection's 2 us, and the mode test's tolerance of 1e-6 of the forces summed
    # (1.1 nN of moment arm L / 2 against a moment rising at k 30 um/s L: 2 us more)
    assert off[0].t == pytest.approx(t_peel, abs=4e-6)
    assert off[0]["vertex"] == corner  # the face's far end stays down
    # the rigid face (the default) holds flat until the lifting finger slips at mu (N + A_fo)
    rigid = simulate_bases(t, base, SCENE)
    first = next(e for e in rigid.events if e.kind in ("substrate_detach", "slip_start"))
    assert first.kind == "slip_start" and first.finger == finger
    # (the event's state is the first past the cone: k 30 um/s over the 2 us tolerance)
    assert abs(first["tangential"]) == pytest.approx(0.25 * (500e-6 + 20e-6), abs=6e-10)


def test_face_model_in_scene_files() -> None:
    """`[model] face`: "rigid" by default (left out of written scenes), "peel" round-trips,
    anything else is refused naming the key, the value and the choices."""
    from microdex.errors import InputError
    from microdex.io import scene_from_dict, scene_to_dict

    d = scene_to_dict(SCENE)
    assert SCENE.model.face == "rigid" and "face" not in d["model"]
    d["model"] = {"fibre": "linear", "face": "peel"}
    assert scene_from_dict(d).model.face == "peel"
    assert scene_to_dict(scene_from_dict(d))["model"] == {"fibre": "linear", "face": "peel"}
    d["model"] = {"face": "soft"}
    with pytest.raises(InputError, match=r"model\.face.*soft.*rigid, peel"):
        scene_from_dict(d)


@pytest.mark.parametrize("alpha", [0.3, 0.6, 1.2])
def test_elastica_root_stress_from_the_root_curvature(alpha: float) -> None:
    """The root moment of the elastica is EI theta'(0), and the ODE's first integral
    theta'(0)^2 = 2 alpha sin(theta_tip) (in units of 1/H) gives it from the shooting
    solution's tip slope alone: sigma = E R_d theta'(0) / H, against the law's
    F (H - rise) R_d / I (which uses the tabulated tip rise instead)."""
    from microdex.mechanics.fibre import fibre_law
    from microdex.model import Finger

    _, _, slope = shooting(alpha)
    sigma = 400e9 * RD * math.sqrt(2 * alpha * math.sin(slope)) / H
    law = fibre_law(Finger(), "elastica")
    force = alpha * EI / H**2
    assert float(law.root_stress(law.bending(force))) == pytest.approx(sigma, rel=5e-4)


def test_design_lengths_against_the_cantilever_in_diameters() -> None:
    """The length rules with the cantilever written in the diameter d = 2 R_d:
    delta = 64 F H^3 / (3 pi E d^4), sigma = 32 F H / (pi d^3). (13b) bends by L/2 and
    (13a) reaches R_e exactly at their lengths; (16a) as printed bends by L and (16b) as
    printed stresses 2 R_e (the docstrings' claims); Table II's numbers: F_grasping from
    (15) 1.031 mN, (17) R_d <= 7.96 um, (16b) as printed 294 um."""
    from microdex.design import rules

    e, r_e, d, side = 400e9, 4.5e9, 7e-6, 500e-6
    force = 0.5 * math.sqrt(1 + 1 / 0.25**2) * 10e3 * 5e4 * 1e-12  # eq. (15)
    assert rules.grasp_force_min(10e3 * 5e4 * 1e-12, 0.25) == pytest.approx(force)
    assert force == pytest.approx(1.0308e-3, rel=1e-4)

    def bend(h: float) -> float:
        return 64 * force * h**3 / (3 * math.pi * e * d**4)

    def stress(h: float) -> float:
        return 32 * force * h / (math.pi * d**3)

    assert bend(rules.bending_limit_length(e, d / 2, side, force)) == pytest.approx(side / 2)
    assert stress(rules.yield_limit_length(r_e, d / 2, force)) == pytest.approx(r_e)
    assert bend(rules.finger_length_max_deflection(e, d / 2, side, force)) == pytest.approx(side)
    assert stress(rules.finger_length_max_yield(r_e, d / 2, force)) == pytest.approx(2 * r_e)
    assert rules.finger_length_max_yield(r_e, d / 2, force) == pytest.approx(294e-6, rel=2e-3)
    assert rules.finger_radius_max(0.25, 100e-6) == pytest.approx(7.96e-6, rel=1e-3)


def test_first_rotation_follows_eq_10(reference: tuple[np.ndarray, np.ndarray, Trace]) -> None:
    """The hand-written rotation moves the bases by eq. (10) (corrected y-terms, DESIGN.md
    section 2) about a fixed centre, with the rolled contacts of eq. (6). If the simulator
    rolls and balances as the paper does, the object turns exactly as commanded about its
    fixed centre and both fingers push with F_r = 225 uN, opposite each other (along
    C1C2): a contact rolled the wrong way would be off by 2 R_d dtheta, k 2 R_d dtheta = 100
    uN at 90 deg."""
    from test_sim_sequences import smooth

    _, _, tr = reference
    ph = next(p for p in paper_sequence(SCENE).phases if p["name"] == "rotate")
    m = (tr.t >= ph["t_start"]) & (tr.t <= ph["t_end"])
    u = (tr.t[m] - ph["t_start"]) / (ph["t_end"] - ph["t_start"])
    commanded = np.array([math.pi / 2 * smooth(float(x)) for x in u])
    assert np.abs(tr.obj_pose[m, 2] - commanded).max() < 1e-9
    assert np.abs(tr.obj_pose[m, :2] - tr.obj_pose[m][0, :2]).max() < 1e-12
    f = tr.force[m][:, 1:]  # fingers 2 and 3
    assert np.all(tr.mode[m][:, 1:] == "stick")
    assert np.linalg.norm(f, axis=2) == pytest.approx(np.full((m.sum(), 2), 225e-6), rel=1e-9)
    assert np.abs(f[:, 0] + f[:, 1]).max() < 1e-15
