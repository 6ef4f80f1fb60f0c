"""Design rules against the paper's numbers, recomputed here from the formulas."""

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from microdex.cli import app
from microdex.design import design
from microdex.model import DesignRange, Finger, ModelOptions, Scene

UM, UN = 1e-6, 1e-6


def test_table_ii_case(paper_design: Scene) -> None:
    r = design(paper_design)
    mu, f_ad, s_contact = 0.25, 10e3, 5e4 * UM**2
    e, r_e, rd, l_min, l_max = 400e9, 4.5e9, 3.5 * UM, 100 * UM, 500 * UM
    f_grasp = 0.5 * math.sqrt(1 + 1 / mu**2) * f_ad * s_contact  # (15)
    assert f_grasp == pytest.approx(1031 * UN, rel=1e-3)
    assert r.grasp_force_min == pytest.approx(f_grasp, rel=1e-12)
    assert r.finger_radius_max == pytest.approx(mu * l_min / math.pi, rel=1e-12)
    assert r.finger_radius_max == pytest.approx(7.96 * UM, rel=1e-3)
    h_yield = math.pi * r_e * rd**3 / (2 * f_grasp)  # (16b)
    h_defl = (3 * e * math.pi * rd**4 * l_max / (4 * f_grasp)) ** (1 / 3)  # (16a)
    assert h_yield == pytest.approx(294 * UM, rel=2e-3)
    assert h_defl == pytest.approx(409 * UM, rel=2e-3)
    assert r.finger_length_max_yield == pytest.approx(h_yield, rel=1e-12)
    assert r.finger_length_max_deflection == pytest.approx(h_defl, rel=1e-12)
    assert r.finger_length_max == pytest.approx(h_yield, rel=1e-12)
    assert r.binding_length_constraint == "yield"
    assert r.regrasp_feasible


def test_table_ii_verdict_follows_the_beam_theory_stress(paper_design: Scene) -> None:
    """Closed form σ = 4FH/(πR³) at F_grasping decides; (16b) as printed is shown beside."""
    from microdex.errors import PlanningError
    from microdex.planning import plan

    r = design(paper_design)
    mu, f_ad, rd, h, r_e = 0.25, 10e3 * 500 * UM * 100 * UM, 3.5 * UM, 250 * UM, 4.5e9
    f_grasp = 0.5 * math.sqrt(1 + 1 / mu**2) * f_ad
    sigma = 4 * f_grasp * h / (math.pi * rd**3)
    assert sigma == pytest.approx(7.65e9, rel=1e-3)
    assert r.root_stress_at_grasp == pytest.approx(sigma, rel=1e-9)
    assert not r.feasible
    assert [v.equation for v in r.violations] == ["(13a)"]
    v = r.violations[0]
    assert v.value == pytest.approx(sigma, rel=1e-9) and v.limit == r_e and v.unit == "Pa"
    h_beam = math.pi * r_e * rd**3 / (4 * f_grasp)
    assert h_beam == pytest.approx(147 * UM, rel=2e-3)
    assert v.message == (f"root stress {sigma / 1e9:.4g} GPa at F_grasping = "
                         f"{f_grasp * 1e6:.4g} µN (linear law) exceeds R_e = 4.5 GPa, eq. (13a): "
                         "σ = 4FH/(πR³) allows H_d ≤ 147 µm (the paper's (16b) as printed: "
                         "294 µm)")
    printed = {lim.equation: lim for lim in r.limits if not lim.binding}
    assert set(printed) == {"(16a)", "(16b)"} and all(lim.ok for lim in printed.values())
    with pytest.raises(PlanningError, match=r"\(13a\)"):  # the planner refuses it too
        plan(paper_design)


def test_limit_messages_say_exceeds_only_when_broken(paper_design: Scene,
                                                      paper_220: Scene) -> None:
    fat = dataclasses.replace(paper_220, finger=Finger(radius=30 * UM),
                              design_range=DesignRange(100 * UM, 500 * UM))
    seen = set()
    for scene in (paper_design, paper_220, fat):
        for lim in design(scene).limits:
            assert ("exceeds" in lim.message) == (not lim.ok), lim.message
            assert ("is within" in lim.message) == lim.ok, lim.message
            seen.add(lim.ok)
    assert seen == {True, False}


def test_elastica_verdict_follows_the_elastica_stress(paper_220: Scene) -> None:
    from microdex.mechanics.fibre import fibre_law

    el = dataclasses.replace(paper_220, model=ModelOptions("elastica"))
    r = design(el)
    law = fibre_law(el.finger, "elastica")
    stress = next(lim for lim in r.limits if lim.equation == "(13a)")
    assert stress.value == pytest.approx(float(law.root_stress(law.bending(r.grasp_force_min))))
    assert stress.value < 4 * r.grasp_force_min * 250 * UM / (math.pi * (3.5 * UM) ** 3)
    assert r.feasible


def test_paper_220_case(paper_220: Scene) -> None:
    r = design(paper_220)
    f_ad = 10e3 * 220 * UM * 100 * UM  # (14)
    assert r.pull_off == pytest.approx(220 * UN, rel=1e-12)
    assert r.grasp_force_min == pytest.approx(0.5 * math.sqrt(17) * f_ad, rel=1e-12)
    assert r.grasp_force_min == pytest.approx(453.5 * UN, rel=1e-3)
    inertia = math.pi * (3.5 * UM) ** 4 / 4
    k = 3 * 400e9 * inertia / (250 * UM) ** 3
    assert k == pytest.approx(9.05, rel=1e-3)
    assert r.stiffness == pytest.approx(k, rel=1e-12)
    assert 450 * UN / r.stiffness == pytest.approx(49.7 * UM, rel=1e-3)
    # (7): mu L / (2 R_d) for the 220 um square
    assert r.rotation_max_without_regrasp == pytest.approx(0.25 * 220 / 7, rel=1e-12)


def test_violations_name_their_equation(paper_220: Scene) -> None:
    fat = dataclasses.replace(paper_220, finger=Finger(radius=30 * UM),
                              design_range=DesignRange(100 * UM, 500 * UM))
    r = design(fat)
    assert not r.feasible
    eqs = {v.equation for v in r.violations}
    assert "(17)" in eqs and "(8)" in eqs
    msg = next(v.message for v in r.violations if v.equation == "(17)")
    assert "30 µm" in msg and "7.958 µm" in msg


def test_cli_json_keys(examples_dir) -> None:
    res = CliRunner().invoke(app, ["design", str(examples_dir / "paper_design.toml"), "--json"])
    assert res.exit_code == 0, res.output
    j = json.loads(res.stdout)
    for key in ("finger_radius_max_um", "finger_length_max_um",
                "finger_length_max_deflection_um", "finger_length_max_yield_um",
                "binding_length_constraint", "grasp_force_min_uN", "stiffness_N_per_m",
                "rotation_max_without_regrasp_deg", "regrasp_feasible", "feasible",
                "violations"):
        assert key in j
    assert j["finger_length_max_um"] == pytest.approx(294.0, abs=0.1)
    assert j["binding_length_constraint"] == "yield"


def test_infeasible_design_exits_zero(tmp_path, examples_dir) -> None:
    text = (examples_dir / "paper_design.toml").read_text().replace(
        'radius = "3.5 um"', 'radius = "9 um"')
    p = tmp_path / "fat.toml"
    p.write_text(text)
    res = CliRunner().invoke(app, ["design", str(p), "--json"])
    assert res.exit_code == 0
    j = json.loads(res.stdout)
    assert j["feasible"] is False
    assert any(v["equation"] == "(17)" for v in j["violations"])
    assert {"rule", "equation", "value", "limit", "message"} <= set(j["violations"][0])


# --- how the limits move -------------------------------------------------------------

radii = st.floats(1e-6, 20e-6)
lengths = st.floats(50e-6, 2e-3)


@settings(max_examples=60, deadline=None)
@given(radii, lengths, st.floats(1.1, 4.0), st.floats(1.1, 4.0))
def test_stiffness_scales_as_r4_over_h3(r: float, h: float, a: float, b: float) -> None:
    from microdex.mechanics import stiffness

    k0 = stiffness(Finger(radius=r, length=h))
    k1 = stiffness(Finger(radius=a * r, length=b * h))
    assert k1 / k0 == pytest.approx(a**4 / b**3, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 1.0), st.floats(0.0, 1.0))
def test_higher_mu_never_lowers_radius_max(paper_design: Scene, mu: float, dmu: float) -> None:
    def r_max(m: float) -> float:
        c = dataclasses.replace(paper_design.contact, friction=m)
        return design(dataclasses.replace(paper_design, contact=c)).finger_radius_max

    assert r_max(mu + dmu) >= r_max(mu)


@settings(max_examples=60, deadline=None)
@given(st.floats(100.0, 1e5), st.floats(0.0, 1e5))
def test_higher_adhesion_never_raises_length_max(paper_design: Scene, f: float,
                                                  df: float) -> None:
    def h_max(fad: float) -> float:
        s = dataclasses.replace(paper_design.substrate, adhesion=fad)
        return design(dataclasses.replace(paper_design, substrate=s)).finger_length_max

    assert h_max(f + df) <= h_max(f)


def test_offset_ratios_eq_5_and_6() -> None:
    from microdex.design import rules

    L, R = 220 * UM, 3.5 * UM
    assert rules.grasp_offset_ratio(-5 * UM, 6 * UM, L) == pytest.approx(11 / 220)
    # (6) from facing contacts after a quarter turn: |2 R_d dtheta| / L
    assert rules.rolling_offset_ratio(0.0, 0.0, R, math.pi / 2, L) == pytest.approx(
        2 * R * math.pi / 2 / L)
    # rolling back by the offset's own drift restores facing contacts
    assert rules.rolling_offset_ratio(-R, R, R, 1.0, L) == pytest.approx(0.0, abs=1e-15)


def test_report_states_the_linear_law_error_at_the_design_load(
        paper_220: Scene, paper_design: Scene) -> None:
    r = design(paper_220)  # 453.5 uN on the 250 um fibre: alpha = 0.60
    assert r.fibre_law == "linear"
    assert r.bending_at_grasp == pytest.approx(r.grasp_force_min / r.stiffness, rel=1e-12)
    assert r.bending_at_grasp_elastica == pytest.approx(48.18 * UM, abs=0.01 * UM)
    assert r.linear_law_error == pytest.approx(0.0399, abs=5e-4)
    assert r.to_json()["linear_law_error_percent"] == pytest.approx(3.99, abs=0.05)
    caution = next(c for c in r.cautions if c.rule == "linear fibre law at F_grasping")
    assert not caution.ok and "+3.99 %" in caution.message
    table_ii = design(paper_design)  # 1031 uN: the linear law is 18 % off
    assert table_ii.linear_law_error == pytest.approx(0.184, abs=0.002)
    el = design(dataclasses.replace(paper_220, model=ModelOptions("elastica")))
    assert el.fibre_law == "elastica"
    assert el.bending_at_grasp == pytest.approx(el.bending_at_grasp_elastica, rel=1e-12)
    assert el.root_stress_at_grasp < r.root_stress_at_grasp  # the lever is H less the rise
