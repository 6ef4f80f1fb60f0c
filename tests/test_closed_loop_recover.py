"""Recovery of a released object that a fibre carried away (closedloop/recover.py).

The draw is trial 137 of examples/campaign_closed_loop.toml (seed 2026), the paper's
uncertainty: its true pull-off, 29.1 µN, in the camera's units (E 249 GPa: c = 400/249)
is 46.8 µN, beyond the 40 µN that the press planned for the scene's 20 µN holds, so the
supervisor stopped with "a fibre carried it". The held re-plan is off here (`NO_HELD`):
with it the supervisor takes another path on this draw, and nothing carries the object.
Truth is the simulator's trace of what the supervisor commanded; the press is checked
against the closed form (14) with the drawn values, which the supervisor never sees.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from microdex import load_scene
from microdex.campaign.design import perturbation, trial
from microdex.campaign.spec import spec_from_table
from microdex.closedloop.recover import outline_distance
from microdex.closedloop.supervisor import Policy
from microdex.closedloop.verdict import supervised_trial
from microdex.planning import plan
from microdex.sim import Perturbation
from microdex.sim.adapter import task_target

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = load_scene(EXAMPLES / "paper_220um.toml")
AREA = 220e-6 * 100e-6  # the resting face, S = L h (14)
SPEC = spec_from_table(tomllib.loads((EXAMPLES / "campaign_closed_loop.toml").read_text(
    encoding="utf-8"))["campaign"])
TRIAL = trial(SPEC, 137)  # E 249 GPa, R_e 3.88 GPa, μ 0.264, f_ad 4.10 kPa, A_fo 29.1 µN
DRAW = perturbation(SCENE, SPEC, TRIAL)
SEED = TRIAL.sim_seed  # the draw's stage noise
C = SCENE.finger.young_modulus / TRIAL.values["young_modulus"]  # camera's forces / true ones
NO_HELD = Policy(max_replans=0)  # the shift/roll correction after rotations, as in the draw


@pytest.fixture(scope="module")
def nominal():  # type: ignore[no-untyped-def]
    return plan(SCENE)


def _at_rest_after(run) -> bool:  # type: ignore[no-untyped-def]
    return bool(np.array_equal(run.base[-1], run.base[-2]))


def test_without_recovery_the_draw_is_carried_away(nominal) -> None:  # type: ignore[no-untyped-def]
    """Today's behaviour (recovery off): the press release leaves the object dragged."""
    trace, run = supervised_trial(nominal, DRAW, SEED,
                                  policy=dataclasses.replace(NO_HELD, recovery=None))
    assert run.stopped is not None and "a fibre carried it" in run.stopped
    x, _, _ = trace.obj_pose[-1]
    assert abs(x - task_target(SCENE).x) > 5e-6  # beyond the task's tolerance
    assert _at_rest_after(run)


def test_a_carried_object_is_put_back_and_pressed_off(nominal) -> None:  # type: ignore[no-untyped-def]
    """The supervisor puts it back and presses it off: the simulator finds the object
    resting on target with every fibre free, and the press it chose holds the side
    pull-off in the pressed face's cone with the drawn values, A_fo <= μ_s (A_so + P)
    (eq. (14), P in true units: the camera's over c)."""
    trace, run = supervised_trial(nominal, DRAW, SEED, policy=NO_HELD)
    kinds = [r["kind"] for r in run.log]
    assert run.stopped is None, run.stopped
    assert "carried" in kinds and "recovered" in kinds
    assert trace.outcome.success, trace.outcome.cause
    target = task_target(SCENE)
    x, y, th = trace.obj_pose[-1]
    assert math.hypot(x - target.x, y - target.y) < 1e-6 and abs(th - target.theta) < 1e-6
    free = np.hypot(*(trace.base[-1] - trace.tip[-1]).T)  # an unbent fibre: F = B (1)
    assert (free < 1e-9).all()
    press = [r for r in run.log if r["kind"] == "recover_press"][-1]["seen_uN"] * 1e-6 / C
    a_so, a_fo = DRAW.substrate_adhesion * AREA, DRAW.finger_pull_off
    assert a_fo <= SCENE.substrate.friction * (a_so + press)
    assert a_fo <= a_so  # the top fibre's vertical pull-off holds (R3): a release exists
    # no press beyond the largest force a fibre bore before the recovery, read from the log
    borne = max(math.hypot(*f) for r in run.log[:kinds.index("carried")]
                if r["kind"] == "measure" for f in r["forces_uN"] if None not in f)
    for r in run.log:
        if r["kind"] == "recover":
            assert r["press_uN"] <= r["cap_uN"] <= borne + 1e-3, (r, borne)


def test_without_a_release_it_stops_in_one_line_axes_at_rest(nominal) -> None:  # type: ignore[no-untyped-def]
    """A pull-off of 250 µN above the face's hold A_so = 10 kPa · S = 220 µN: no release
    exists ((R3)); the recovery stops the run in one line, the log ends with the stop, and
    no fibre was bent beyond its strength on the way."""
    trace, run = supervised_trial(nominal, Perturbation(finger_pull_off=250e-6), 0)
    assert not trace.events_of("overload") and not trace.events_of("over_bending")
    assert run.stopped is not None and "a fibre carried it" in run.stopped
    assert "recovering the released object" in run.stopped and "\n" not in run.stopped
    assert run.log[-1]["kind"] == "stop" and _at_rest_after(run)
    assert any(r["kind"] == "recover" for r in run.log)


@pytest.mark.parametrize("tip, distance, normal", [
    ((0.0, 150e-6), 40e-6, (0.0, 1.0)),  # above the top edge
    ((-130e-6, 0.0), 20e-6, (-1.0, 0.0)),  # left of the left edge
    ((113e-6, 114e-6), math.hypot(3e-6, 4e-6), (0.6, 0.8)),  # off the upper right corner
    ((0.0, 100e-6), -10e-6, (0.0, 1.0)),  # inside, nearest the top edge
])
def test_outline_distance_of_a_square(tip: tuple[float, float], distance: float,
                                      normal: tuple[float, float]) -> None:
    square = np.array([[-110e-6, -110e-6], [110e-6, -110e-6], [110e-6, 110e-6],
                       [-110e-6, 110e-6]])
    for points in (square, square[::-1]):  # either orientation of the vertices
        d, n = outline_distance(points, np.array(tip))
        assert d == pytest.approx(distance, abs=1e-12)
        assert n == pytest.approx(normal, abs=1e-9)

