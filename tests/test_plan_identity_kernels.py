"""Both ways of computing a plan give the recorded plans (tests/data/plan_reference.json,
as test_plan_identity.py checks them): in numpy, as a process that has not loaded numba
plans (`microdex plan`), and with the compiled kernels (microdex.kernels), as one that has
(a simulation, a campaign's worker, the web server). The test session itself may have
loaded numba (test_plan_identity.py then sees the compiled plans only), so each case is
fingerprinted here both ways."""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import sys

import pytest
from plan_fingerprint import CASES, REFERENCE, fingerprint
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.planning import Plan, plan

REF = json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_way_gives_the_recorded_plan(kernels_path: str, name: str) -> None:
    got = fingerprint(name)
    for key in sorted(set(REF[name]) | set(got)):
        assert got.get(key) == REF[name].get(key), f"{name} ({kernels_path}): {key} changed"


OPTIONS = ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
           "blend_lift_and_place")


def _plan_with_options(example: str, degrees: float, dx: float) -> Plan:
    scene = load_scene(EXAMPLES / f"{example}.toml")
    return plan(scene, dataclasses.replace(scene.task, rotation=math.radians(degrees),
                                           translation=(dx, 0.0),
                                           **dict.fromkeys(OPTIONS, True)))


@pytest.mark.parametrize(("example", "degrees", "dx"), [
    ("paper_220um", 180, 0.0), ("paper_220um", 360, 100e-6), ("paper_220um", 720, 0.0),
    ("su8_400um", 540, 0.0)])
def test_the_fast_plans_options_give_the_same_plan_both_ways(
        monkeypatch: pytest.MonkeyPatch, example: str, degrees: float, dx: float) -> None:
    """With the four options (not among the recorded cases) the compiled kernels give the
    numpy plan, every array and check to the bit."""
    importlib.import_module("numba")
    compiled = _plan_with_options(example, degrees, dx)
    monkeypatch.delitem(sys.modules, "numba")
    numpy = _plan_with_options(example, degrees, dx)
    for a, b in zip(dataclasses.astuple(compiled.samples), dataclasses.astuple(numpy.samples),
                    strict=True):
        assert a.tobytes() == b.tobytes()
    assert compiled.checks == numpy.checks and compiled.phases == numpy.phases
