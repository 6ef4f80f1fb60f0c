"""Campaign specs: distributions, sweeps, compact CLI syntax, seeded trial design, the
Perturbation of a trial, metrics and statistics."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from microdex.budgets import Budgets, using
from microdex.campaign import (
    CampaignSpec,
    Choice,
    Fixed,
    LogNormal,
    Normal,
    Uniform,
    parse_sweep_option,
    parse_vary_option,
    perturbation,
    spec_from_table,
    trial,
    wilson,
)
from microdex.campaign.metrics import friction_margins, trace_metrics
from microdex.campaign.source import load_campaign
from microdex.campaign.stats import ranked_causes
from microdex.errors import InputError


@pytest.fixture(scope="module")
def paper_220_plan(paper_220):
    from microdex.planning import plan

    return plan(paper_220)

TABLE = {
    "trials": 5, "seed": 3,
    "vary": {
        "friction": {"dist": "uniform", "low": 0.25, "high": 0.4},
        "young_modulus": {"dist": "uniform", "low": "200 GPa", "high": "600 GPa"},
        "substrate_adhesion": {"dist": "normal", "mean": "5 kPa", "std": "3 kPa"},
        "finger_pull_off": {"dist": "lognormal", "median": "20 uN", "sigma": 0.5},
        "radius": {"dist": "choice", "values": ["3 um", "3.5 um"], "weights": [1, 3]},
        "stage_noise": "0.2 um",
    },
    "sweep": {"calibration_error": {"from": "0 um", "to": "20 um", "steps": 5}},
}


def test_table_parses_every_distribution_in_si() -> None:
    spec = spec_from_table(TABLE)
    d = dict(spec.vary)
    assert d["friction"] == Uniform(0.25, 0.4)
    assert d["young_modulus"] == Uniform(200e9, 600e9)
    assert isinstance(d["substrate_adhesion"], Normal)
    assert d["substrate_adhesion"].low == 0.0  # truncated at the parameter's bound
    assert d["finger_pull_off"].median == pytest.approx(20e-6)  # type: ignore[union-attr]
    assert d["radius"] == Choice((3e-6, 3.5e-6), (1.0, 3.0))
    assert d["stage_noise"] == Fixed(pytest.approx(0.2e-6))
    assert spec.sweep[0].values == pytest.approx((0, 5e-6, 10e-6, 15e-6, 20e-6))
    assert spec.total_trials == 25 and len(spec.cells) == 5
    assert spec.parameters[0] == "calibration_error"


@pytest.mark.parametrize(("table", "field"), [
    ({"vary": {"frictoin": 0.3}}, "campaign.vary.frictoin"),
    ({"vary": {"friction": {"dist": "gauss", "mean": 0.3}}}, "campaign.vary.friction.dist"),
    ({"vary": {"friction": {"dist": "uniform", "low": 0.3}}}, "campaign.vary.friction.high"),
    ({"vary": {"friction": {"dist": "uniform", "low": 0.4, "high": 0.3}}},
     "campaign.vary.friction.high"),
    ({"vary": {"friction": {"dist": "uniform", "low": -0.1, "high": 0.3}}},
     "campaign.vary.friction.low"),
    ({"vary": {"young_modulus": {"dist": "uniform", "low": "200 um", "high": "1 GPa"}}},
     "campaign.vary.young_modulus.low"),
    ({"vary": {"friction": {"dist": "uniform", "low": 0.1, "high": 0.2, "mode": 1}}},
     "campaign.vary.friction.mode"),
    ({"sweep": {"tilt": {"from": "0 deg", "to": "1 deg"}}}, "campaign.sweep.tilt.steps"),
    ({"sweep": {"friction": {"from": 0.1, "to": 0.4, "steps": 0}}},
     "campaign.sweep.friction.steps"),
    ({"trials": 0}, "campaign.trials"),
    ({"seed": "x"}, "campaign.seed"),
    ({"runs": 3}, "campaign.runs"),
    ({"vary": {"friction": 0.3}, "sweep": {"friction": [0.1, 0.2]}}, "campaign.friction"),
    ({"sweep": {"friction": [0.1], "radius": ["3 um"], "side": ["200 um"]}}, "campaign.sweep"),
    # dimensionless values of a scene's plausible magnitude only (1e308 broke the figures)
    ({"vary": {"friction": {"dist": "uniform", "low": 1e308, "high": 1e308}}},
     "campaign.vary.friction.low"),
    ({"vary": {"friction": {"dist": "choice", "values": [0.3, 0.4], "weights": [1e308, 1e308]}}},
     "campaign.vary.friction.weights[0]"),
    ({"sweep": {"substrate_friction": {"from": 0.3, "to": 1e300, "steps": 3}}},
     "campaign.sweep.substrate_friction.to"),
])
def test_bad_tables_name_the_field(table: dict, field: str) -> None:
    with pytest.raises(InputError) as e:
        spec_from_table(table)
    assert e.value.field == field
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(("table", "field"), [
    # each drew values no scene holds (inf, 1e40 Pa, 2e18 m): the trials were simulated and
    # reported as overloads, physical failures of impossible physics
    ({"vary": {"friction": {"dist": "lognormal", "median": 0.3, "sigma": 1e5}}},
     "campaign.vary.friction.sigma"),
    ({"vary": {"young_modulus": {"dist": "lognormal", "median": "400 GPa", "sigma": 50}}},
     "campaign.vary.young_modulus.sigma"),
    ({"vary": {"radius": {"dist": "lognormal", "median": "3.5 um", "sigma": 30}}},
     "campaign.vary.radius.sigma"),
    ({"vary": {"side": {"dist": "normal", "mean": "220 um", "std": "5 m"}}},
     "campaign.vary.side.std"),
])
def test_a_distribution_drawing_beyond_plausible_magnitudes_is_refused(
        table: dict, field: str) -> None:
    with pytest.raises(InputError, match="six standard deviations") as e:
        spec_from_table(table)
    assert e.value.field == field and "\n" not in str(e.value)


def test_bounds_keep_a_wide_distribution_plausible() -> None:
    spec = spec_from_table({"vary": {"radius": {"dist": "lognormal", "median": "3.5 um",
                                                "sigma": 30, "low": "1 um", "high": "9 um"}},
                            "trials": 3})
    assert dict(spec.vary)["radius"].high == pytest.approx(9e-6)  # type: ignore[union-attr]
    # six standard deviations reach 0.6: plausible (the bound is the parameter's 0)
    assert parse_vary_option("friction=normal:0.3:0.05")[1] == Normal(0.3, 0.05, 0.0, math.inf)


def test_a_draw_that_is_not_finite_is_refused() -> None:
    from microdex.campaign.params import PARAMETERS

    for value in (math.inf, math.nan):
        with pytest.raises(InputError, match="must be finite"):
            PARAMETERS["friction"].check("campaign.vary.friction", value)


def test_compact_cli_syntax() -> None:
    assert parse_vary_option("friction=uniform:0.25:0.4") == ("friction", Uniform(0.25, 0.4))
    assert parse_vary_option("young_modulus=uniform:200GPa:600GPa") == (
        "young_modulus", Uniform(200e9, 600e9))
    assert parse_vary_option("stage_noise=1.5um") == ("stage_noise", Fixed(1.5e-6))
    n = parse_vary_option("radius=normal:3.5um:0.2um:3um:4um")[1]
    assert n == Normal(3.5e-6, 0.2e-6, 3e-6, 4e-6)
    assert parse_vary_option("friction=choice:0.2:0.3")[1] == Choice((0.2, 0.3))
    ln = parse_vary_option("finger_pull_off=lognormal:20uN:0.3")[1]
    assert isinstance(ln, LogNormal) and (ln.median, ln.sigma) == (pytest.approx(20e-6), 0.3)
    s = parse_sweep_option("calibration_error=0um:20um:5")
    assert s.parameter == "calibration_error" and len(s.values) == 5
    assert parse_sweep_option("friction=0.1,0.2").values == (0.1, 0.2)


@pytest.mark.parametrize(("text", "field"), [
    ("frction=uniform:0.1:0.2", "--vary frction"),
    ("friction=triangle:0.1:0.2", "--vary friction"),
    ("friction=uniform:0.1", "--vary friction"),
    ("friction", "--vary"),
    ("young_modulus=uniform:200um:600GPa", "--vary young_modulus.low"),
])
def test_bad_vary_options_name_the_field(text: str, field: str) -> None:
    with pytest.raises(InputError) as e:
        parse_vary_option(text)
    assert e.value.field == field


@pytest.mark.parametrize(("vary", "sweep", "field"), [
    (["friction=0.3", "friction=0.4"], [], "--vary"),
    ([], ["friction=0.1,0.2", "friction=0.3,0.4"], "--sweep"),
    (["friction=0.3"], ["friction=0.1,0.2"], "--vary and --sweep"),
])
def test_a_parameter_given_twice_on_the_command_line_is_refused(
        vary: list[str], sweep: list[str], field: str) -> None:
    """`--vary friction=0.3 --vary friction=0.4` ran at 0.4 without a word."""
    from microdex.campaign.spec import parse_options

    with pytest.raises(InputError) as e:
        parse_options(vary, sweep)
    assert e.value.field == field and e.value.value == "friction"
    assert "given twice" in str(e.value)


def test_bad_sweep_option() -> None:
    with pytest.raises(InputError) as e:
        parse_sweep_option("calibration_error=0um:20um")
    assert e.value.field == "--sweep calibration_error"


def test_overrides_replace_by_name() -> None:
    spec = spec_from_table(TABLE)
    new = spec.with_overrides(trials=2, seed=9, vary=[parse_vary_option("calibration_error=1um")],
                              sweep=[parse_sweep_option("friction=0.1:0.4:7")])
    assert new.trials == 2 and new.seed == 9
    assert dict(new.vary)["calibration_error"] == Fixed(1e-6)
    assert [s.parameter for s in new.sweep] == ["friction"]
    assert "friction" not in dict(new.vary)


def test_trials_depend_only_on_seed_index_and_name() -> None:
    spec = spec_from_table(TABLE)
    a = [trial(spec, k).values for k in range(spec.total_trials)]
    assert a == [trial(spec, k).values for k in range(spec.total_trials)]
    # dropping another parameter does not change this one's draws
    fewer = CampaignSpec(trials=5, seed=3, vary=(("friction", Uniform(0.25, 0.4)),),
                         sweep=spec.sweep)
    assert [trial(fewer, k).values["friction"] for k in range(25)] == [v["friction"] for v in a]
    assert len({v["friction"] for v in a}) == 25
    other = CampaignSpec(trials=5, seed=4, vary=fewer.vary, sweep=spec.sweep)
    assert trial(other, 0).values["friction"] != a[0]["friction"]
    # cells: row-major, trials per cell
    assert [trial(spec, k).cell for k in (0, 4, 5, 24)] == [0, 0, 1, 4]
    assert trial(spec, 7).values["calibration_error"] == pytest.approx(5e-6)
    for v in a:
        assert 0.25 <= v["friction"] < 0.4 and v["substrate_adhesion"] >= 0
        assert v["radius"] in (3e-6, 3.5e-6)


def test_distributions_have_their_moments() -> None:
    spec = spec_from_table({"trials": 4000, "vary": {
        "friction": {"dist": "normal", "mean": 0.3, "std": 0.02},
        "finger_pull_off": {"dist": "lognormal", "median": "20 uN", "sigma": 0.5}}})
    v = [trial(spec, k).values for k in range(4000)]
    mu = np.array([x["friction"] for x in v])
    po = np.array([x["finger_pull_off"] for x in v])
    assert abs(mu.mean() - 0.3) < 0.002 and abs(mu.std() - 0.02) < 0.002
    assert abs(np.median(po) / 20e-6 - 1) < 0.05
    assert abs(np.log(po).std() - 0.5) < 0.03


def test_perturbation_maps_every_parameter(paper_220) -> None:
    spec = spec_from_table({"seed": 1, "vary": {
        "friction": 0.3, "substrate_adhesion": "5 kPa", "substrate_friction": 0.2,
        "finger_pull_off": "10 uN", "young_modulus": "300 GPa", "yield_strength": "3 GPa",
        "radius": "3 um", "length": "240 um", "side": "200 um",
        "calibration_error": "10 um", "stage_noise": "0.5 um", "tilt": "1 deg"}})
    t = trial(spec, 0)
    p = perturbation(paper_220, spec, t)
    assert (p.friction, p.substrate_adhesion, p.substrate_friction) == (0.3, 5e3, 0.2)
    assert p.finger_pull_off == pytest.approx(10e-6)
    assert (p.young_modulus, p.yield_strength) == (300e9, 3e9)
    assert p.radius == pytest.approx(3e-6) and p.length == pytest.approx(240e-6)
    assert p.side == pytest.approx(200e-6) and p.stage_noise == pytest.approx(0.5e-6)
    off = np.asarray(p.base_offset)
    assert np.linalg.norm(off, axis=1) == pytest.approx([10e-6] * 3)
    assert len({round(math.atan2(y, x), 6) for x, y in off}) == 3  # own direction each
    tilt = np.asarray(p.tilt)
    assert np.linalg.norm(tilt, axis=1) == pytest.approx([240e-6 * math.sin(math.radians(1))] * 3)
    sc = p.apply_scene(paper_220)
    assert sc.body.edge_lengths[0] == pytest.approx(200e-6)


def test_stage_offset_is_a_gaussian_bias(paper_220) -> None:
    spec = spec_from_table({"trials": 400, "vary": {"stage_offset": "1.5 um"}})
    off = np.array([perturbation(paper_220, spec, trial(spec, k)).base_offset
                    for k in range(400)])
    assert off.shape == (400, 3, 2)
    assert abs(off.std() / 1.5e-6 - 1) < 0.05 and abs(off.mean()) < 0.1e-6


def test_wilson_interval() -> None:
    lo, hi = wilson(50, 100)
    assert (lo, hi) == pytest.approx((0.4038, 0.5962), abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert wilson(10, 10)[1] == 1.0
    assert wilson(0, 0) == (0.0, 1.0)
    assert ranked_causes(["a", None, "b", "b", "c", "a", "b"]) == [("b", 3), ("a", 2), ("c", 1)]


def test_metrics_of_the_nominal_plan(paper_220_plan) -> None:
    from microdex.sim import simulate

    tr = simulate(paper_220_plan)
    row = trace_metrics(tr, 0.25, (20e-6,) * 3)
    assert row["success"] and row["cause"] is None and row["failure_phase"] is None
    assert row["pose_error_um"] < 1e-3 and abs(row["angle_error_deg"]) < 1e-3
    # the pick-up fingers 2 and 3 squeeze with 450 uN plus the pull-off share
    assert 450 <= row["peak_force2_uN"] < 600 and 450 <= row["peak_force3_uN"] < 600
    # sticking contacts lie in their cones: a positive margin, zero without friction
    assert row["min_friction_margin_uN"] > 0
    m = friction_margins(tr, 0.0, (0.0,) * 3)
    assert np.nanmax(m) <= 1e-12


def test_margins_and_peak_forces_are_those_of_each_sample_computed_alone(
        paper_220_plan) -> None:
    """friction_margins and the peak forces against a per-sample, per-finger computation
    in plain Python: N = -f.n, |T| = |f x n|, n = (tip - contact) / |tip - contact|."""
    from microdex.sim import simulate

    tr = simulate(paper_220_plan)
    mu, pull = 0.3, (10e-6, 20e-6, 30e-6)
    m = friction_margins(tr, mu, pull)
    row = trace_metrics(tr, mu, pull)
    peak = [0.0] * 3
    for k in range(len(tr.t)):
        for i in range(3):
            fx, fy = (float(v) for v in tr.force[k, i])
            peak[i] = max(peak[i], math.hypot(fx, fy))
            dx, dy = (float(v) for v in tr.tip[k, i] - tr.contact[k, i])
            d = math.hypot(dx, dy)
            if not (tr.mode[k, i] == "stick" and tr.substrate[k] == "lifted" and d > 0):
                assert math.isnan(m[k, i])
                continue
            n = -(fx * dx + fy * dy) / d
            t = abs(fx * dy - fy * dx) / d
            if n < 0:
                assert math.isnan(m[k, i])
            else:
                assert m[k, i] == pytest.approx(mu * (n + pull[i]) - t, rel=1e-9, abs=1e-18)
    for i in range(3):
        assert row[f"peak_force{i + 1}_uN"] == pytest.approx(peak[i] * 1e6, rel=1e-12)
    assert np.isfinite(m).sum() > 100  # the test saw held, sticking contacts


def test_vector_lengths_have_the_bits_of_numpys_norm() -> None:
    from microdex.campaign.metrics import _length

    rng = np.random.default_rng(4)
    v = rng.normal(size=(500, 3, 2)) * 10.0 ** rng.integers(-200, 200, (500, 3, 1))
    v[0, 0] = (np.nan, 1.0)
    v[0, 1] = (np.inf, -2.0)
    v[0, 2] = (0.0, -0.0)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):  # both overflow
        assert _length(v).tobytes() == np.linalg.norm(v, axis=2).tobytes()


def test_campaign_file_names_its_scene(tmp_path, examples_dir) -> None:
    src = load_campaign(examples_dir / "campaign_paper_220.toml")
    assert src.scene_path.name == "paper_220um.toml"
    assert src.spec.trials >= 1000
    assert set(dict(src.spec.vary)) >= {"young_modulus", "yield_strength", "friction",
                                        "substrate_adhesion", "stage_noise"}
    f = tmp_path / "c.toml"
    f.write_text('[campaign]\ntrials = 3\n', encoding="utf-8")
    with pytest.raises(InputError) as e:
        load_campaign(f)
    assert e.value.field == "campaign.scene"
    s = tmp_path / "s.toml"
    s.write_text((examples_dir / "paper_220um.toml").read_text(encoding="utf-8")
                 + '\n[campaign]\ntrials = 7\n[campaign.vary]\nfriction = 0.3\n',
                 encoding="utf-8")
    src = load_campaign(s)
    assert src.spec.trials == 7 and dict(src.spec.vary)["friction"] == Fixed(0.3)


@pytest.mark.parametrize(("table", "needs"), [
    ({"trials": 10**10}, "needs 1e+10"),
    ({"trials": 1000, "sweep": {"friction": {"from": 0.1, "to": 0.4, "steps": 10**9}}},
     "needs 1e+09"),
    ({"trials": 2000, "sweep": {"friction": {"from": 0.1, "to": 0.4, "steps": 10},
                                "radius": {"from": "3 um", "to": "4 um", "steps": 10}}},
     "needs 200000")])
def test_the_trials_budget_refuses_before_any_work(table: dict, needs: str) -> None:
    """A campaign of 1e10 trials listed them all first (7 GB in 20 s); a sweep of 1e9
    steps made its grid. Refused at once, naming the budget; a raised budget lets it in."""
    start = time.process_time()
    with pytest.raises(InputError) as e:
        spec_from_table(table)
    assert time.process_time() - start < 1.0
    assert e.value.field == "budget trials" and needs in str(e.value), str(e.value)
    assert "--budget trials=N" in str(e.value)
    if table["trials"] == 2000:
        with using(Budgets(trials=200_000)):
            assert spec_from_table(table).total_trials == 200_000
