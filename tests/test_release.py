"""The low-adhesion release (issue 14): the "press" strategy, its choice and its checks."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from test_sim_sequences import paper220

from microdex.errors import InputError
from microdex.io import load_scene, scene_from_dict, scene_to_dict
from microdex.model import RELEASE_STRATEGIES, Scene, Task
from microdex.planning import plan
from microdex.planning.release import press_force, release_checks, release_strategy
from microdex.sim import POSITION_TOL, Perturbation, simulate_plan

A_FO, MU_S = 20e-6, 0.25  # paper_220: finger pull-off, substrate friction
EXAMPLES = Path(__file__).parents[1] / "examples"
FACE = 220e-6 * 100e-6  # S, the resting face (side x thickness), m^2
NOISE = Perturbation(stage_noise=0.375e-6)  # the stages' 1.5 um repeatability, sigma


def scene_at(adhesion: float, strategy: str = "auto") -> Scene:
    sc = paper220()
    return dataclasses.replace(
        sc, substrate=dataclasses.replace(sc.substrate, adhesion=adhesion),
        task=dataclasses.replace(sc.task, release_strategy=strategy))


def test_the_strategies_are_a_public_list() -> None:
    assert RELEASE_STRATEGIES == ("auto", "slide", "press")
    assert Task().release_strategy == "auto"
    with pytest.raises(InputError, match=r"task\.release_strategy.*auto, slide, press"):
        Task(release_strategy="roll")


@pytest.mark.parametrize(("kpa", "expected"), [
    (0.0, "slide"),  # below A_fo / S = 0.909 kPa neither release holds by statics
    (0.85, "slide"), (0.95, "press"), (3.5, "press"),
    (3.7, "slide"),  # above A_fo / (mu_s S) = 3.636 kPa today's release holds
    (10.0, "slide"),
])
def test_auto_presses_between_the_two_closed_form_cliffs(kpa: float, expected: str) -> None:
    assert abs(A_FO / FACE - 909.09) < 0.01
    assert abs(A_FO / (MU_S * FACE) - 3636.36) < 0.01
    assert release_strategy(scene_at(kpa * 1e3)) == expected
    assert release_strategy(scene_at(kpa * 1e3, "slide")) == "slide"
    assert release_strategy(scene_at(kpa * 1e3, "press")) == "press"


def test_press_force_and_checks_in_closed_form() -> None:
    sc = scene_at(1e3)
    a_so = 1e3 * FACE  # 22 uN, eq. (14)
    p = press_force(sc)
    assert p == pytest.approx(2 * A_FO / MU_S - a_so)  # mu_s (A_so + P) = 2 A_fo: 138 uN
    side, top = release_checks(sc, "press", p)
    assert side.limit == pytest.approx(MU_S * (a_so + p)) and side.value == pytest.approx(A_FO)
    assert side.limit == pytest.approx(40e-6) and side.ok
    assert top.limit == pytest.approx(a_so) and top.ok and side.warning and top.warning
    (cone,) = release_checks(sc, "slide", p)
    assert cone.limit == pytest.approx(MU_S * a_so) and not cone.ok  # 5.5 uN < 20 uN
    low = scene_at(0.5e3)  # A_so = 11 uN < A_fo: the top fibre would lift the square
    assert not release_checks(low, "press", press_force(low))[1].ok
    assert press_force(scene_at(10e3)) == pytest.approx(0.1 * A_FO)  # adhesion suffices


def test_the_plan_presses_the_top_edge_with_the_press_force() -> None:
    sc = scene_at(1e3)
    p = plan(sc)
    rules = {c.rule: c for c in p.checks}
    assert rules["release press: top pull-off below the substrate hold"].ok
    f = sc.finger
    k = 3 * f.young_modulus * (math.pi * f.radius**4 / 4) / f.length**3  # eq. (1)
    top_edge = sc.substrate.level + 220e-6
    fy = p.samples.force[..., 1]
    pressing = np.isclose(p.samples.contact_point[..., 1], top_edge) & (fy < 0)
    assert pressing.any()
    finger = int(np.flatnonzero(pressing.any(axis=0))[0])
    n = int(np.argmax(np.where(pressing[:, finger], -fy[:, finger], 0.0)))  # the full press
    assert -fy[n, finger] == pytest.approx(press_force(sc), rel=1e-9)
    # the base sits the press's bending P / k below the tip at R_d above the edge
    assert p.samples.base[n, finger, 1] == pytest.approx(
        top_edge + f.radius - press_force(sc) / k, abs=1e-9)


def _release_start(p: object) -> float:
    return min(ph.t_start for ph in p.phases if ph.name == "release")  # type: ignore[attr-defined]


@pytest.mark.parametrize("seed", [0, 1])
def test_at_1_kpa_today_s_release_fails_and_the_press_succeeds(seed: int) -> None:
    slide = simulate_plan(plan(scene_at(1e3, "slide")), perturb=NOISE, seed=seed)
    assert not slide.outcome.success
    err = slide.outcome.pose_error
    assert err is not None and math.hypot(err[0], err[1]) > 10 * POSITION_TOL  # carried off
    p = plan(scene_at(1e3))  # "auto": the press
    tr = simulate_plan(p, perturb=NOISE, seed=seed)
    assert tr.outcome.success, tr.outcome.cause
    err = tr.outcome.pose_error
    assert err is not None and math.hypot(err[0], err[1]) <= POSITION_TOL
    assert abs(err[2]) <= math.radians(0.5)
    t0 = _release_start(p)
    made = [e for e in tr.events if e.kind == "contact_made" and e.t >= t0]
    pressed = [ph for ph in p.phases if ph.name == "release" and len(ph.fingers) == 3]
    assert len(made) == 1 and pressed  # only the top finger touches, on the top edge
    assert made[0].values["edge"] is not None
    lifts = [e for e in tr.events if e.kind == "substrate_detach" and e.t >= t0]
    assert not lifts


def test_the_press_fails_below_its_closed_form_cliff() -> None:
    # A_so = 0.8 A_fo: the top fibre's vertical pull-off lifts the square (the bound of
    # planning/release.py: no pull-off release holds below A_fo / S)
    p = plan(scene_at(0.8 * A_FO / FACE, "press"))
    tr = simulate_plan(p, perturb=NOISE, seed=0)
    assert not tr.outcome.success
    assert any(e.kind == "substrate_detach" and e.t >= _release_start(p) for e in tr.events)


def test_the_scene_key_reads_and_round_trips(tmp_path: Path) -> None:
    d = scene_to_dict(scene_at(1e3, "press"))
    assert d["task"]["release_strategy"] == "press"
    assert scene_from_dict(d).task.release_strategy == "press"
    text = (EXAMPLES / "paper_220um.toml").read_text()
    assert load_scene(EXAMPLES / "paper_220um.toml").task.release_strategy == "auto"
    path = tmp_path / "s.toml"
    path.write_text(text.replace("[task]\n", '[task]\nrelease_strategy = "slide"\n'))
    assert load_scene(path).task.release_strategy == "slide"
    path.write_text(text.replace("[task]\n", '[task]\nrelease_strategy = "peel"\n'))
    with pytest.raises(InputError, match=r"task\.release_strategy"):
        load_scene(path)
