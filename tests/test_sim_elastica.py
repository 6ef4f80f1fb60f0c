"""The large-deflection fibre law against an independent shooting solution, and its use by the
simulator and the planner (issue 11, finding 1)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from test_sim_sequences import paper220

from microdex.errors import InputError
from microdex.io import scene_from_dict, scene_to_dict
from microdex.mechanics.beam import second_moment
from microdex.mechanics.elastica import elastica
from microdex.mechanics.fibre import elastica_state, fibre_law
from microdex.model import Finger, ModelOptions, Scene
from microdex.planning import plan
from microdex.sim import Trace, simulate_plan

FINGER = Finger()  # the paper's fibre: R_d 3.5 um, H_d 250 um, E 400 GPa
EI = FINGER.young_modulus * second_moment(FINGER.radius)
H = FINGER.length


def shooting(alpha: float) -> tuple[float, float, float]:
    """Reference elastica by shooting: theta'' = -alpha cos(theta) on s in [0, 1] (s = arc / H),
    theta(0) = 0 and theta'(1) = 0 found by root finding on theta'(0). Returns the tip's
    deflection / H, rise / H and slope (rad)."""

    def rhs(_s: float, y: list[float]) -> list[float]:
        th, dth, _w, _u = y
        return [dth, -alpha * math.cos(th), math.sin(th), math.cos(th)]

    def end(kappa0: float) -> tuple[float, float, float, float]:
        sol = solve_ivp(rhs, (0.0, 1.0), [0.0, kappa0, 0.0, 0.0], rtol=1e-12, atol=1e-14,
                        method="DOP853")
        th, dth, w, u = sol.y[:, -1]
        return th, dth, w, u

    kappa0 = brentq(lambda k: end(k)[1], 0.0, alpha * 1.01, xtol=1e-15)  # theta'(0) <= alpha
    th, _, w, u = end(kappa0)
    return w, 1.0 - u, th


def alpha_of(force: float) -> float:
    return force * H * H / EI


ALPHAS = np.linspace(0.1, 1.5, 15)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_tabulated_law_matches_the_shooting_reference(alpha: float) -> None:
    w, rise, _ = shooting(alpha)
    law = fibre_law(FINGER, "elastica")
    force = alpha * EI / (H * H)
    bend = float(law.bending(force))
    assert bend == pytest.approx(w * H, rel=1e-3)  # tip deflection within 0.1 %
    assert abs(float(law.rise(bend)) - rise * H) < 0.05e-6  # tip rise within 0.05 um
    assert float(law.force(w * H)) == pytest.approx(force, rel=1e-3)


@pytest.mark.parametrize("alpha", [0.1, 0.6, 1.5, 4.0])
def test_exact_elastica_matches_the_shooting_reference(alpha: float) -> None:
    w, rise, slope = shooting(alpha)
    e = elastica(alpha)
    assert e.deflection == pytest.approx(w, rel=1e-8)
    assert e.rise == pytest.approx(rise, rel=1e-6)
    assert e.slope == pytest.approx(slope, rel=1e-8)


def test_finding_1_numbers_of_the_paper_fibre() -> None:
    lin, el = fibre_law(FINGER, "linear"), fibre_law(FINGER, "elastica")
    assert alpha_of(450e-6) == pytest.approx(0.597, abs=1e-3)
    assert float(lin.bending(450e-6)) == pytest.approx(49.72e-6, abs=0.01e-6)
    assert float(el.bending(450e-6)) == pytest.approx(47.83e-6, abs=0.01e-6)  # +3.9 % linear
    s = elastica_state(450e-6, FINGER)
    assert s.rise * H == pytest.approx(5.56e-6, abs=0.01e-6)
    assert math.degrees(s.slope) == pytest.approx(16.6, abs=0.05)
    # holding the linear law's bending for 450 uN takes 469 uN
    assert float(el.force(lin.bending(450e-6))) == pytest.approx(469.2e-6, abs=0.1e-6)
    # DESIGN.md 5: +1.0 % at 225 uN, +17 % at 1 mN
    err = [float(lin.bending(f) / el.bending(f)) - 1 for f in (225e-6, 1e-3)]
    assert err[0] == pytest.approx(0.010, abs=0.001)
    assert err[1] == pytest.approx(0.17, abs=0.01)


def test_spring_tangent_stiffness_matches_finite_differences() -> None:
    law = fibre_law(FINGER, "elastica")
    d = np.array([41e-6, -17e-6])
    _, _, a, c = law.spring(*d)
    k_t = a * np.eye(2) + c * np.outer(d, d)
    h = 1e-10
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (np.array(law.spring(*(d + e))[:2]) - np.array(law.spring(*(d - e))[:2])) / (2 * h)
        assert fd == pytest.approx(k_t[:, j], rel=1e-6)


def test_elastica_root_stress_uses_the_shortened_lever() -> None:
    el = fibre_law(FINGER, "elastica")
    bend = float(el.bending(450e-6))
    lever = H - float(el.rise(bend))
    expected = 450e-6 * lever * FINGER.radius / second_moment(FINGER.radius)
    assert float(el.root_stress(bend)) == pytest.approx(expected, rel=1e-6)
    assert lever == pytest.approx(H - 5.56e-6, abs=0.01e-6)


def test_model_option_in_scene_files() -> None:
    assert Scene(paper220().body).model.fibre == "linear"  # the default stays linear
    d = scene_to_dict(paper220())
    d["model"] = {"fibre": "elastica"}
    assert scene_from_dict(d).model.fibre == "elastica"
    assert scene_from_dict(scene_to_dict(scene_from_dict(d))).model.fibre == "elastica"
    d["model"] = {"fibre": "spring"}
    with pytest.raises(InputError, match=r"model\.fibre.*spring.*linear, elastica"):
        scene_from_dict(d)


def _squeeze_force(trace: Trace, phase: str) -> float:
    """Largest finger force magnitude during the plan's phase `phase`."""
    t, force = trace.t, trace.force
    ph = next(p for p in trace.phases if p["name"] == phase)
    m = (t >= ph["t_start"]) & (t <= ph["t_end"])
    return float(np.hypot(force[m, :, 0], force[m, :, 1]).max())


@pytest.fixture(scope="module")
def scenes() -> dict[str, Scene]:
    sc = paper220()
    return {k: dataclasses.replace(sc, model=ModelOptions(k)) for k in ("linear", "elastica")}


def test_simulated_grasp_follows_the_selected_law(scenes: dict[str, Scene]) -> None:
    """The linear plan's squeeze (49.72 um of bending) takes 469 uN on elastica fibres; the
    elastica planner bends them 47.83 um and the elastica simulation gives the 450 uN."""
    linear_plan = plan(scenes["linear"])
    lin = simulate_plan(linear_plan)
    on_elastica = simulate_plan(linear_plan, scenes["elastica"])
    assert _squeeze_force(lin, "grasp") == pytest.approx(450e-6, rel=1e-4)
    assert _squeeze_force(on_elastica, "grasp") == pytest.approx(469.2e-6, rel=1e-3)
    elastica_plan = plan(scenes["elastica"])
    el = simulate_plan(elastica_plan)
    assert _squeeze_force(el, "grasp") == pytest.approx(450e-6, rel=1e-4)
    assert el.outcome.success and lin.outcome.success


def _phase_mask(trace: Trace, name: str) -> np.ndarray:
    m = np.zeros(len(trace.t), dtype=bool)
    for p in trace.phases:
        if p["name"] == name:
            m |= (trace.t >= p["t_start"]) & (trace.t <= p["t_end"])
    return m


def _fig11(trace: Trace) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Grip at pick-up, y-force peaks before detachment, rotation forces, regrasp peak."""
    f = np.linalg.norm(trace.force, axis=2)
    detach = trace.events_of("substrate_detach")[0].t
    rot = _phase_mask(trace, "rotate")
    return (float(f[_phase_mask(trace, "grasp")].max()),
            trace.force[trace.t <= detach, 1:, 1].max(axis=0),
            f[rot][trace.mode[rot] != "free"], float(f[_phase_mask(trace, "regrasp")].max()))


def test_fig_11_with_the_elastica(scenes: dict[str, Scene]) -> None:
    """Planned and simulated with the elastica, the Fig. 11 figures are the linear law's:
    450 uN grip, 110 uN y-force per finger at detachment, 225 uN in rotation, about
    4/3 F_r = 300 uN on the staying finger at the regrasp (300.8 against 299.8 uN). The
    linear plan on elastica fibres squeezes harder: 469 uN, and 227 uN in rotation."""
    el = simulate_plan(plan(scenes["elastica"]))
    assert el.outcome.success
    assert math.degrees(el.outcome.final_pose.theta) == pytest.approx(180.0, abs=1e-6)
    grip, peak_y, rotation, regrasp = _fig11(el)
    assert grip == pytest.approx(450e-6, rel=1e-4)
    assert peak_y == pytest.approx([110e-6, 110e-6], rel=1e-3)
    assert rotation == pytest.approx(225e-6, rel=1e-3)
    assert regrasp == pytest.approx(4 * 225e-6 / 3, rel=0.01)
    mixed = simulate_plan(plan(scenes["linear"]), scenes["elastica"])
    assert mixed.outcome.success
    grip, _, rotation, _ = _fig11(mixed)
    assert grip == pytest.approx(469.2e-6, rel=1e-3)
    assert rotation == pytest.approx(227.3e-6, rel=1e-3)


@pytest.mark.parametrize("fibre", ["linear", "elastica"])
def test_auto_grasp_force_uses_the_secant_stiffness_of_the_law(fibre: str) -> None:
    """grasp_force = "auto": N = margin A_so / (2 mu) + k_s e (1 / (2 mu) + 1 / 2), with
    k_s = N / |d(N)| the secant stiffness at N (the shooting reference's deflection for the
    elastica, k = 3 EI / H^3 for the linear law): a fixed point, checked here."""
    from microdex.planning.planner import grasp_force

    sc = paper220()
    sc = dataclasses.replace(sc, model=ModelOptions(fibre=fibre),
                             task=dataclasses.replace(sc.task, grasp_force=None))
    n = grasp_force(sc, sc.task)
    mu, e = sc.contact.friction, 2 * math.sqrt(2) * sc.stages.sigma
    base = sc.task.grasp_margin * sc.substrate_pull_off() / (2 * mu)
    k_s = 3 * EI / H**3 if fibre == "linear" else n / (shooting(alpha_of(n))[0] * H)
    assert n == pytest.approx(base + k_s * e * (1 / (2 * mu) + 0.5), rel=2e-6)
    if fibre == "elastica":  # stiffer than k at ~500 uN: a larger term than the linear law's
        assert k_s > 1.03 * 3 * EI / H**3


@pytest.mark.parametrize("step", [0.002, 0.01, 0.0007])
def test_the_tables_newton_iterates_are_read_off_their_cycle_exactly(step: float) -> None:
    """`_newton_iterate` stops once the state repeats: its n-th iterate must be the plain
    loop's n-th to the bit (the table, and the simulations recorded with it, unchanged)."""
    from microdex.mechanics.elastica import P_MAX, _integrals, _newton_iterate

    i0m, i1m, _, _ = _integrals(np.array([P_MAX]))
    rho = np.sqrt(np.arange(0.0, float(i1m[0] / i0m[0]) ** 2, step))
    start = np.clip(1.5 * rho, 0.0, P_MAX)
    plain = [start]
    for _ in range(57):
        i0, i1, di0, di1 = _integrals(plain[-1])
        dr = (di1 * i0 - i1 * di0) / (i0 * i0)
        plain.append(np.clip(plain[-1] - (i1 / i0 - rho) / dr, 0.0, P_MAX))
    for n in (0, 1, 5, 13, 14, 15, 16, 17, 20, 31, 50, 57):
        assert np.array_equal(_newton_iterate(rho, start, n), plain[n]), n
