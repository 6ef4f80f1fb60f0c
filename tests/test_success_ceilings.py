"""What any plan or controller can reach under the paper's uncertainty
(examples/campaign_paper_220.toml), from the spec's distributions and two conditions every
success needs, not from the planner or the simulator (docs/campaign.md, "Ceilings"):

- the lift: the side grip F holds the object off the substrate only if 2 mu (F + A_fo) >=
  f_ad S, eq. (2) and (14), and the fibre survives it only if its root stress F H_d R_d / I
  stays within R_e, (13a);
- the release: the last fibre's pull-off A_fo is held by the substrate only if f_ad S >=
  A_fo, the least of (R3) over the pull-off's directions (docs/planner.md, "Release at low
  adhesion").

An open-loop plan commands a bending d, so its grip is k d with the draw's own stiffness
k = 3 E I / H_d³, eq. (1); a closed loop can squeeze to each draw's need. Monte Carlo over
the spec's independent uniform draws (10^6 samples), R_e integrated in closed form: the
chance that a uniform R_e holds a stress is linear in it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from microdex.campaign.dists import Fixed, Uniform
from microdex.campaign.source import load_campaign

SPEC = Path(__file__).resolve().parents[1] / "examples" / "campaign_paper_220.toml"
N = 1_000_000


@pytest.fixture(scope="module")
def draws() -> dict[str, np.ndarray]:
    src = load_campaign(SPEC)
    rng = np.random.default_rng(12)
    out = {}
    for name, dist in src.spec.vary:
        if name == "yield_strength":  # integrated, not drawn
            assert isinstance(dist, Uniform)
            out["yield_low"], out["yield_high"] = np.full(N, dist.low), np.full(N, dist.high)
        elif isinstance(dist, Uniform):
            out[name] = rng.uniform(dist.low, dist.high, N)
        else:
            assert isinstance(dist, Fixed)
    f, body = src.scene.finger, src.scene.body
    out["radius"], out["length"] = np.full(N, f.radius), np.full(N, f.length)
    out["face"] = np.full(N, float(np.ptp(body.points[:, 0])) * body.thickness)
    return out


def _success_bound(d: dict[str, np.ndarray], grip: np.ndarray) -> float:
    """The chance that grip forces `grip` lift the object, that the fibre survives them
    and that a release can hold: the mean over the draws of the lift's and the release's
    verdict times the chance that R_e, uniform, is at least the root stress."""
    inertia = math.pi * d["radius"] ** 4 / 4
    adhesion = d["substrate_adhesion"] * d["face"]
    lifts = adhesion <= 2 * d["friction"] * (grip + d["finger_pull_off"])
    released = adhesion >= d["finger_pull_off"]
    stress = grip * d["length"] * d["radius"] / inertia
    low, high = d["yield_low"], d["yield_high"]
    survives = np.clip((high - stress) / (high - low), 0.0, 1.0)
    return float(np.mean((lifts & released) * survives))


def test_no_controller_reaches_90_percent(draws: dict[str, np.ndarray]) -> None:
    """Issue 13's 90 %: squeezing exactly what each draw needs, at most 89.9 % of the draws
    can succeed (on the 1000 draws of the spec's seed, 896: docs/campaign.md)."""
    d = draws
    need = np.maximum(d["substrate_adhesion"] * d["face"] / (2 * d["friction"])
                      - d["finger_pull_off"], 0.0)
    ceiling = _success_bound(d, need * (1 + 1e-9))  # (2) met, not lost to rounding
    assert 0.895 < ceiling < 0.9 - 3 * math.sqrt(0.09 / N)


def test_no_open_loop_plan_reaches_70_percent(draws: dict[str, np.ndarray]) -> None:
    """Issue 14's 70 % open loop: over every commanded bending 1-150 um, at most 69.1 % of the
    draws can succeed (best at 36 um, about 325 uN on the nominal fibre)."""
    d = draws
    inertia = math.pi * d["radius"] ** 4 / 4
    k = 3 * d["young_modulus"] * inertia / d["length"] ** 3
    best = max(_success_bound(d, k * bend) for bend in np.linspace(1e-6, 150e-6, 150))
    assert 0.68 < best < 0.7 - 3 * math.sqrt(0.21 / N)
