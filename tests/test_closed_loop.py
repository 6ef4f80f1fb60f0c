"""The closed-loop supervisor on the simulated station (issue 13).

Truth comes from the simulator's own trace of what the supervisor commanded (never from the
supervisor's measurements); the expected values are the perturbation's inputs and closed
forms of the paper's equations.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from microdex import load_scene
from microdex.cli import app
from microdex.closedloop import GaveUp, SimPlant, Supervisor
from microdex.closedloop.observe import Observation, unwrap
from microdex.closedloop.plant import MODEL_SIGMA
from microdex.closedloop.replan import PROBE_ADHESION, holding_fingers, plan_for_adhesion
from microdex.closedloop.supervisor import Policy, camera_observer, model_observer
from microdex.closedloop.verdict import supervised_trace, supervised_trial
from microdex.mechanics.beam import stiffness
from microdex.model import Pose
from microdex.planning import plan
from microdex.sim import Perturbation, simulate
from microdex.sim.adapter import task_target

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = load_scene(EXAMPLES / "paper_220um.toml")
K = stiffness(SCENE.finger)  # 9.05 N/m
AREA = 220e-6 * 100e-6  # the resting face, S = L h (14)


@pytest.fixture(scope="module")
def nominal():  # type: ignore[no-untyped-def]
    return plan(SCENE)


def _offsets(magnitude: float, seed: int) -> tuple[tuple[float, float], ...]:
    phi = np.random.default_rng(seed).uniform(0, 2 * math.pi, 3)
    return tuple((magnitude * math.cos(a), magnitude * math.sin(a)) for a in phi)


def _errors(trace) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    target = task_target(SCENE)
    x, y, th = trace.obj_pose[-1]
    return math.hypot(x - target.x, y - target.y), abs(math.degrees(th - target.theta))


def _at_rest_after(run) -> bool:  # type: ignore[no-untyped-def]
    """The commanded bases hold still at the end (the stop leaves every axis at rest)."""
    return bool(np.array_equal(run.base[-1], run.base[-2]))


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_twin_with_calibration_error_and_tilt_ends_on_target(nominal, seed: int) -> None:  # type: ignore[no-untyped-def]
    """4 µm of calibration error and 1° of fibre tilt (H_d sin 1° = 4.36 µm) on every finger,
    each in its own direction: the camera loop ends within 1 µm and 0.2° of the target
    (Tamadazte et al.: 0.3 µm, 0.2°); the open-loop plan on the same case misses."""
    tilt = SCENE.finger.length * math.sin(math.radians(1.0))
    pert = Perturbation(base_offset=_offsets(4e-6, seed - 2), tilt=_offsets(tilt, seed - 1),
                        stage_noise=SCENE.stages.sigma)
    open_loop = simulate(nominal, perturb=pert, seed=seed)
    trace, run = supervised_trial(nominal, pert, seed=seed, observer=camera_observer)
    assert run.stopped is None
    assert trace.outcome.success, trace.describe()
    dxy, dth = _errors(trace)
    assert dxy < 1e-6 and dth < 0.2
    assert not open_loop.outcome.success or _errors(open_loop)[0] > 1e-6


def test_tare_measures_the_calibration_error_and_the_tilt(nominal) -> None:  # type: ignore[no-untyped-def]
    offset, tilt = _offsets(3e-6, 4), _offsets(2e-6, 5)
    plant = SimPlant(SCENE, Perturbation(base_offset=offset, tilt=tilt), seed=0)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    tare = np.array(next(r for r in run.log if r["kind"] == "tare")["offset_um"]) * 1e-6
    assert np.abs(tare - (np.array(offset) + np.array(tilt))).max() < 4 * MODEL_SIGMA[2]


@pytest.mark.parametrize("adhesion", [2e3, 8e3])
def test_lift_squeezes_only_as_far_as_detachment_needs(nominal, adhesion: float) -> None:  # type: ignore[no-untyped-def]
    """The squeeze when the object leaves: eq. (2) per finger at the measured pull,
    (A_so/2 ± k δ) / (0.95 μ) with A_so = f_ad S, or the grasp the checks need at zero
    adhesion if that is more; half the nominal 450 µN at 2 kPa."""
    mu = SCENE.contact.friction
    pert = Perturbation(substrate_adhesion=adhesion, finger_pull_off=0.0)
    plant = SimPlant(SCENE, pert, seed=0)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    assert run.stopped is None
    truth = supervised_trace(plant, run)
    pair = [f - 1 for f in next(p for p in run.phases if p["name"] == "grasp")["fingers"]]
    leaves = next(e.t for e in truth.events if e.kind == "substrate_detach")
    lifted = int(np.searchsorted(truth.t, leaves))
    squeeze = np.abs(truth.force[lifted - 1, pair, 0])  # the pair presses on vertical faces
    floor = plan_for_adhesion(SCENE, PROBE_ADHESION,
                              pickup=tuple(f + 1 for f in pair)).gait.grasp_force
    step, share = Policy().lift_step, Policy().cone_share
    pull = adhesion * AREA / 2
    low = max((pull - K * step) / (share * mu), 0.95 * floor)
    high = max((pull + 2 * K * step) / (share * mu), 1.05 * floor)
    assert np.all(squeeze > 0.97 * low) and np.all(squeeze < 1.03 * high), (squeeze, low, high)
    if adhesion < 3e3:
        assert squeeze.max() < 450e-6 / 2


def _friction_record(run) -> dict:  # type: ignore[no-untyped-def]
    return next(r for r in run.log if r["kind"] == "friction")


@pytest.mark.parametrize("mu, pull_off, seed", [(0.35, 15e-6, 0), (0.28, 35e-6, 1)])
def test_friction_probe_measures_the_drawn_mu(nominal, mu: float, pull_off: float,
                                              seed: int) -> None:  # type: ignore[no-untyped-def]
    """Two slips of each pick-up fibre, T = μ (N + A_fo) at each (eq. (2) with the pull-off):
    μ = ΔT/ΔN within 3 of its own σ of the drawn μ, the μ used below it; each slip on its
    cone within 4 σ; the slips press the object onto the substrate (their friction's
    vertical component ≤ 0: not a failure) and the run succeeds."""
    pert = Perturbation(friction=mu, finger_pull_off=pull_off, substrate_adhesion=5e3,
                        stage_noise=SCENE.stages.sigma)
    plant = SimPlant(SCENE, pert, seed=seed)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    assert run.stopped is None, run.stopped
    rec = _friction_record(run)
    assert abs(rec["mu"] - mu) < 3 * rec["mu_sigma"], rec
    assert SCENE.contact.friction <= rec["used"] <= mu
    for finger in (1, 2):
        for slip in rec[f"finger{finger}"]:
            assert slip["slid"]
            cone = mu * (slip["normal_uN"] + pull_off * 1e6)
            assert abs(slip["tangential_uN"] - cone) < 4 * slip["sigma_uN"], (slip, cone)
    truth = supervised_trace(plant, run)
    assert truth.outcome.success, truth.describe()
    probing = [(p["t_start"], p["t_end"]) for p in run.phases if p["name"] == "friction_probe"]
    slips = [e for e in truth.events if e.kind == "slip_start" and e.finger is not None
             and any(a <= e.t <= b for a, b in probing)]
    assert slips and all(e.values["lift"] <= 0.0 for e in slips)


def test_lift_squeezes_for_the_measured_friction(nominal) -> None:  # type: ignore[no-untyped-def]
    """μ = 0.4, no pull-off, 8 kPa: each finger pulls A_so/2 = 88 µN at detachment, so the
    least squeeze is 88/0.4 = 220 µN; the scene's μ = 0.25 would take (88 − k δ)/(0.95 ·
    0.25) = 351 µN at least. The measured cone squeezes within 15 % of the former's floor
    and well below the latter."""
    pert = Perturbation(friction=0.4, finger_pull_off=0.0, substrate_adhesion=8e3)
    plant = SimPlant(SCENE, pert, seed=0)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    assert run.stopped is None, run.stopped
    truth = supervised_trace(plant, run)
    assert truth.outcome.success, truth.describe()
    pair = [f - 1 for f in next(p for p in run.phases if p["name"] == "grasp")["fingers"]]
    leaves = next(e.t for e in truth.events if e.kind == "substrate_detach")
    squeeze = np.abs(truth.force[int(np.searchsorted(truth.t, leaves)) - 1, pair, 0])
    pull = 8e3 * AREA / 2
    scene_mu = (pull - K * Policy().lift_step) / (Policy().cone_share * 0.25)
    assert np.all(squeeze > 0.97 * pull / 0.4) and np.all(squeeze < 0.85 * scene_mu), squeeze


def test_one_frame_seen_risen_is_not_a_detachment(nominal) -> None:  # type: ignore[no-untyped-def]
    """A frame with the object 1 µm too high (a pose error) early in the lift, at 8 kPa: the
    next frame does not confirm it, so the lift goes on to the real detachment and measures
    the adhesion (A_so + 2 k δ at most over S, eq. (14)) rather than the pull so far."""
    plant = SimPlant(SCENE, Perturbation(substrate_adhesion=8e3, finger_pull_off=0.0), seed=0)
    state: dict = {}

    def one_bad_frame(pl, law, tare, theta):  # type: ignore[no-untyped-def]
        obs = model_observer(pl, law, tare, theta)
        steps = sum(r["kind"] == "lift_step" for r in state["supervisor"].log)
        if steps == 3 and "bad" not in state:
            state["bad"] = obs.t
            obs = dataclasses.replace(obs, pose=Pose(obs.pose.x, obs.pose.y + 1e-6,
                                                     obs.pose.theta))
        return obs

    state["supervisor"] = Supervisor(nominal, plant, observer=one_bad_frame)
    run = state["supervisor"].run()
    assert "bad" in state and run.stopped is None, run.stopped
    measured = next(r for r in run.log if r["kind"] == "detached")["adhesion_kPa"] * 1e3
    assert 0.9 * 8e3 < measured < 8e3 + 2 * K * Policy().lift_step / AREA
    assert supervised_trace(plant, run).outcome.success


def test_grasp_squeezes_each_finger_to_the_target(nominal) -> None:  # type: ignore[no-untyped-def]
    """With 3 µm of calibration error one fibre touches first; both end within 5 % (plus the
    force noise) of the probe's grasp force."""
    plant = SimPlant(SCENE, Perturbation(base_offset=_offsets(3e-6, 7)), seed=0)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    truth = supervised_trace(plant, run)
    pair = tuple(next(p for p in run.phases if p["name"] == "grasp")["fingers"])
    grasp_end = next(p for p in run.phases if p["name"] == "lift")["t_start"]
    j = int(np.searchsorted(truth.t, grasp_end)) - 1
    target = plan_for_adhesion(SCENE, PROBE_ADHESION, pickup=pair).gait.grasp_force
    normal = np.abs(truth.force[j, [f - 1 for f in pair], 0])
    assert np.all(np.abs(normal - target) < 0.05 * target + 3 * K * MODEL_SIGMA[2])


def test_gives_up_beyond_the_fibres_strength() -> None:
    """Weak fibres (R_e 1.5 GPa: (13a) allows 202 µN) and 10 kPa: the lift would need about
    460 µN, so the supervisor stops, axes at rest, with the rule named."""
    weak = dataclasses.replace(SCENE, finger=dataclasses.replace(SCENE.finger,
                                                                 yield_strength=1.5e9))
    p = plan_for_adhesion(weak, PROBE_ADHESION)
    plant = SimPlant(weak, Perturbation(substrate_adhesion=10e3), seed=0)
    run = Supervisor(p, plant, observer=model_observer).run()
    assert run.stopped is not None and "(13a)" in run.stopped and "\n" not in run.stopped
    assert run.log[-1]["kind"] == "stop" and _at_rest_after(run)


def test_gives_up_when_a_fibre_carries_the_object_away(nominal) -> None:
    """A finger pull-off of 150 µN against the substrate's μ_s A_so = 0.25 · 220 µN = 55 µN:
    the fibres drag the released object away (74 µm), seen in the image: with the recovery
    off (tests/test_closed_loop_recover.py has it on), stopped, one line."""
    plant = SimPlant(SCENE, Perturbation(finger_pull_off=150e-6), seed=0)
    run = Supervisor(nominal, plant, Policy(recovery=None), observer=model_observer).run()
    assert run.stopped is not None and "a fibre carried it" in run.stopped
    assert "\n" not in run.stopped
    assert run.log[-1]["kind"] == "stop" and _at_rest_after(run)


def test_gives_up_when_the_object_is_lost_from_view(nominal) -> None:
    """A camera drowned in noise (255 grey levels RMS) shows nothing: the first frame stops
    the run before anything touches the object."""
    blind = dataclasses.replace(SCENE, camera=dataclasses.replace(SCENE.camera, noise=255.0))
    plant = SimPlant(blind, seed=0)
    run = Supervisor(dataclasses.replace(nominal, scene=blind), plant).run()
    assert run.stopped is not None and "lost from view" in run.stopped
    assert run.log[-1]["kind"] == "stop" and _at_rest_after(run)
    assert all(p["name"] == "approach" for p in run.phases)


def _observation(tips: np.ndarray) -> Observation:
    nan = np.full((3, 2), math.nan)
    return Observation(0.0, Pose(0.0, 170e-6, 0.0), "", nan, tips, nan, np.zeros(3),
                       ("",) * 3)


@pytest.mark.parametrize("turn_deg", [0.5, 2.0])
def test_correction_beyond_the_friction_cone_is_refused(nominal, turn_deg: float) -> None:  # type: ignore[no-untyped-def]
    """(6): the contacts' offset along the faces plus 2 R_d |Δθ| must stay within μ L. Tips
    on the two vertical faces 220 µm apart (L = 220 µm − 0 after the 2 R_d of the tips),
    offset along y by just under and just over what is left for the turn."""
    sup = Supervisor(nominal, SimPlant(SCENE))
    j = next(i for i in range(len(nominal.samples.t))
             if np.isfinite(nominal.samples.contact_point[i, 1:]).all()
             and not np.isfinite(nominal.samples.contact_point[i, 0]).any())
    r = SCENE.finger.radius
    width = 220e-6
    room = SCENE.contact.friction * width - 2 * r * math.radians(turn_deg)
    for offset, ok in ((0.98 * room, True), (1.02 * room, False)):
        tips = np.array([[0.0, 0.0], [-110e-6 - r, 170e-6], [110e-6 + r, 170e-6 + offset]])
        obs = _observation(tips)
        if ok:
            sup._check_cone(obs, (1, 2), nominal, j, math.radians(turn_deg))
        else:
            with pytest.raises(GaveUp, match=r"beyond the friction cone \(6\)"):
                sup._check_cone(obs, (1, 2), nominal, j, math.radians(turn_deg))


def test_holding_fingers_are_the_phases_fingers(nominal) -> None:  # type: ignore[no-untyped-def]
    """The fingers on the object at a sample are those its phase names (the planner writes
    the phases apart from the samples' contacts): all of them throughout a lift, rotation
    or place, none in an approach or retract, and some of them while a grasp, regrasp or
    release makes or breaks contacts."""
    t = nominal.samples.t
    for ph in nominal.phases:
        named = {f - 1 for f in ph.fingers}
        for j in np.flatnonzero((t > ph.t_start + 1e-9) & (t < ph.t_end - 1e-9)):
            held = holding_fingers(nominal, int(j))
            if ph.name in ("grasp", "regrasp", "release"):
                assert set(held) <= named, (ph, j, held)
            else:
                assert held == tuple(sorted(named)), (ph, j, held)


def test_unwrap_takes_the_angle_nearest_the_plan() -> None:
    assert unwrap(math.radians(1.0), math.radians(179.0), math.pi / 2) == pytest.approx(
        math.radians(181.0))
    assert unwrap(math.radians(-44.0), 0.0, math.pi / 2) == pytest.approx(math.radians(-44.0))


def test_cli_closed_loop_gives_up_in_one_line_with_the_log_complete(tmp_path: Path) -> None:
    blind = tmp_path / "blind.toml"
    blind.write_text((EXAMPLES / "paper_220um.toml").read_text()
                     + "\n[camera]\nnoise = 255\n", encoding="utf-8")
    plan_file = tmp_path / "p.json"
    runner = CliRunner()
    assert runner.invoke(app, ["plan", str(blind), "-o", str(plan_file)]).exit_code == 0
    log = tmp_path / "run.jsonl"
    r = runner.invoke(app, ["run", str(plan_file), "--closed-loop", "--log", str(log)])
    assert r.exit_code == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "lost from view" in errors[0]
    records = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert records[0]["type"] == "header" and records[-1]["type"] == "final"
    assert records[-1]["status"] == "fault"
    assert any(r.get("kind") == "stop" for r in records)
    refused = runner.invoke(app, ["run", str(plan_file), "--closed-loop",
                                  "--station", "mcs2://127.0.0.1:1"])
    assert refused.exit_code == 2 and "--camera" in refused.stderr
    for option in (["--stream"], ["--period", "0.02"], ["--realtime"], ["--dry-run"]):
        r = runner.invoke(app, ["run", str(plan_file), "--closed-loop", *option])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {option[0]}")
        assert len(r.stderr.strip().splitlines()) == 1


def test_a_closed_loop_sweep_takes_the_same_draws_in_both_cells() -> None:
    from microdex.campaign.design import perturbation, trial
    from microdex.campaign.spec import spec_from_table

    spec = spec_from_table({"trials": 5, "seed": 3,
                            "sweep": {"closed_loop": [False, True],
                                      "calibration_error": ["0 um", "4 um"]},
                            "vary": {"friction": {"dist": "uniform", "low": 0.25,
                                                  "high": 0.4}}})
    for cell in range(2):  # calibration_error 0 and 4 µm, open loop
        for k in range(spec.trials):
            a = trial(spec, cell * spec.trials + k)
            b = trial(spec, (cell + 2) * spec.trials + k)
            assert (a.values["closed_loop"], b.values["closed_loop"]) == (0.0, 1.0)
            assert {n: v for n, v in a.values.items() if n != "closed_loop"} == \
                {n: v for n, v in b.values.items() if n != "closed_loop"}
            assert a.sim_seed == b.sim_seed
            assert perturbation(SCENE, spec, a) == perturbation(SCENE, spec, b)
    other = trial(spec, 1)  # another draw of the open loop
    assert other.values["friction"] != trial(spec, 0).values["friction"]


@pytest.mark.parametrize("table, field", [
    ({"closed_loop": "yes"}, "campaign.closed_loop"),
    ({"closed_loop": True, "sweep": {"closed_loop": [False, True]}}, "campaign.closed_loop"),
    ({"vary": {"closed_loop": {"dist": "uniform", "low": 0, "high": 1}}},
     "campaign.vary.closed_loop"),
    ({"sweep": {"closed_loop": [False, 2]}}, "campaign.sweep.closed_loop[1]"),
    ({"sweep": {"closed_loop": ["maybe"]}}, "campaign.sweep.closed_loop[0]"),
])
def test_closed_loop_keys_refuse_anything_but_true_and_false(table: dict, field: str) -> None:
    from microdex.campaign.spec import spec_from_table
    from microdex.errors import InputError

    with pytest.raises(InputError) as e:
        spec_from_table(table)
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_a_closed_loop_campaign_records_the_supervisors_stops(nominal) -> None:  # type: ignore[no-untyped-def]
    from microdex.campaign import run_campaign

    r = run_campaign(SCENE, {"trials": 2, "seed": 1, "closed_loop": True,
                             "vary": {"substrate_adhesion": "4 kPa"}},
                     workers=1, plan=nominal, progress=False)
    rows = r.table.to_pylist()
    assert [row["stopped"] for row in rows] == [None, None]
    assert all(row["success"] for row in rows)


def _corrections(run) -> list[float]:  # type: ignore[no-untyped-def]
    return [float(np.abs(np.array(r["move_um"])).max()) for r in run.log
            if r["kind"] == "correct"]


@pytest.mark.parametrize("example, task", [
    ("paper_220um.toml", {"translation": (100e-6, 0.0)}),  # a translate checkpoint
    ("paper_220um.toml", {"release": False}),  # the plan ends on a rotation
    ("hexagon_120um.toml", {}),  # the grip on slanted faces
    ("rect_300x150um.toml", {}),  # a tumble: its probe needs some adhesion (5)
])
def test_plans_of_every_shape_run_in_closed_loop(example: str, task: dict) -> None:
    """Other plans than paper_220's, 2 µm of calibration error: the supervisor ends without a
    stop and every correction stays below 2 µm (a roll's rate is taken from a rotation only,
    never across a translation)."""
    scene = load_scene(EXAMPLES / example)
    scene = dataclasses.replace(scene, task=dataclasses.replace(scene.task, **task))
    p = plan(scene)
    plant = SimPlant(p.scene, Perturbation(base_offset=_offsets(2e-6, 9)), seed=0)
    run = Supervisor(p, plant, observer=model_observer).run()
    assert run.stopped is None, run.stopped
    assert all(c < 2.0 for c in _corrections(run)), _corrections(run)
    if task.get("release", True):
        assert supervised_trace(plant, run).outcome.success


def test_a_pose_error_after_a_rotation_re_plans_the_rest_from_the_held_state(nominal) -> None:  # type: ignore[no-untyped-def]
    """4 µm of calibration error: the pose after a rotation is off by more than the policy's
    thresholds, so the rest is re-planned from the measured held state (a `replan` record
    with the reason and the error); the supervisor then plays that plan (its bases less the
    tare plus the held offset), and the simulator's run of what was commanded ends on the
    target."""
    pert = Perturbation(base_offset=_offsets(4e-6, 1), stage_noise=SCENE.stages.sigma)
    plant = SimPlant(SCENE, pert, seed=3)
    run = Supervisor(nominal, plant, observer=model_observer).run()
    assert run.stopped is None, run.stopped
    held = [r for r in run.log if r["kind"] == "replan" and "error_um" in r]
    done = [r for r in held if "failed" not in r]
    assert done and len(done) == len(run.held_plans) <= Policy().max_replans
    pol = Policy()
    for r in done:
        assert r["reason"].startswith("pose error after the ")
        assert (math.hypot(*r["error_um"]) > pol.replan_shift * 1e6
                or abs(r["error_deg"]) > math.degrees(pol.replan_angle))
    last, record = run.held_plans[-1], done[-1]
    tare = np.array(next(r for r in run.log if r["kind"] == "tare")["offset_um"]) * 1e-6
    offset = np.array(record["offset_um"]) * 1e-6
    k = int(np.searchsorted(run.t, record["t"], "right")) - 1  # the bases when it re-planned
    n = int(np.searchsorted(last.samples.t, last.phases[0].t_end - 1e-12)) + 1  # first phase
    # every base of its first phase was played (the hold samples the plant adds while it
    # waits for a frame may shift them by a sample or two)
    played = run.base[max(k - 2, 0):k + n + 2]
    want = last.samples.base[:n] - tare + offset
    miss = np.abs(want[:, None] - played[None]).max(axis=(2, 3)).min(axis=1)
    assert miss.max() < 2e-10  # the log's rounding: 0.1 nm
    assert np.abs(last.samples.object_pose[-1] - task_target(SCENE).as_array()).max() < 1e-9
    truth = supervised_trace(plant, run)
    assert truth.outcome.success, truth.describe()
    assert _errors(truth)[0] < 1e-6


def test_where_the_held_re_plan_fails_the_correction_takes_over() -> None:
    """A hexagon is planned in its grip frame, which `plan_from_held` does not start from:
    the log says so (`failed`, `fallback`), the shift/roll corrects, the run succeeds. The
    policy re-plans from 0.3 µm (its default 0.6 µm leaves this run's errors, 0.44-0.61 µm,
    to the correction alone)."""
    scene = load_scene(EXAMPLES / "hexagon_120um.toml")
    p = plan(scene)
    plant = SimPlant(p.scene, Perturbation(base_offset=_offsets(2e-6, 9)), seed=0)
    policy = Policy(replan_shift=0.3e-6)
    run = Supervisor(p, plant, policy, observer=model_observer).run()
    assert run.stopped is None, run.stopped
    failed = [r for r in run.log if r["kind"] == "replan" and "failed" in r]
    assert failed and all("held start" in r["failed"] and r["fallback"] == "correct"
                          for r in failed)
    assert not run.held_plans
    assert supervised_trace(plant, run).outcome.success


def test_a_blended_plan_is_supervised_with_the_supervisors_own_lift() -> None:
    """`blend_lift_and_place` runs the rise into the first stroke; the supervisor squeezes
    and lifts by itself, then follows the plan from the lift's end. Followed blended, the
    first stroke rose and relaxed the grip under a squeeze the supervisor had set: draw 9
    of the paper's uncertainty, with all four of the planner's options, slipped in the lift
    (as 72 of 1000 did), and succeeds supervised with the plan re-made without the blend."""
    from microdex.campaign.design import perturbation, trial
    from microdex.campaign.source import load_campaign

    spec = dataclasses.replace(load_campaign(EXAMPLES / "campaign_closed_loop.toml").spec,
                               sweep=(), closed_loop=True)
    scene = dataclasses.replace(SCENE, task=dataclasses.replace(
        SCENE.task, blend_lift_and_place=True, overlap_free_moves=True,
        relax_while_rising=True, simultaneous_hand_over=True))
    draw = trial(spec, 9)
    trace, run = supervised_trial(plan(scene), perturbation(scene, spec, draw), draw.sim_seed)
    assert run.stopped is None and trace.outcome.success, trace.describe()
    assert not run.plan.scene.task.blend_lift_and_place
