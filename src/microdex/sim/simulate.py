"""`simulate_bases`: the quasi-static simulator's entry point (paper §IV.D, DESIGN.md §1)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from microdex.budgets import PLAUSIBLE, active
from microdex.errors import InputError
from microdex.mechanics.supports import support_templates
from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.sim.checks import (
    check_supports,
    fibre_events,
    load_events,
    measured_stage_limit_events,
    stage_limit_events,
    substrate_events,
    support_events,
    travel_events,
)
from microdex.sim.engine import Run, Stop
from microdex.sim.geometry import geometry_of
from microdex.sim.outcome import ANGLE_TOL, POSITION_TOL, is_failure, judge
from microdex.sim.perturb import EffectiveBases, Perturbation
from microdex.sim.record import Record
from microdex.sim.state import MODE_NAMES, STUCK, SUBSTRATE_NAMES
from microdex.sim.trace import Event, Trace

TIME_TOL = 1e-6  # s: mode changes are located to this precision (bisection of the step)
SEAT_TOL = math.radians(1.0)  # rad: largest tilt at which a landing object seats on a face
PULL_OFF_MODELS = ("cone", "worst_case")  # how the finger pull-off enters the contacts
STAGE_CHECKS = (True, False, "commanded", "measured")  # values of check_stage_limits


def _check_inputs(t: ArrayLike, base: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    ta = np.asarray(t, dtype=float)
    ba = np.asarray(base, dtype=float)
    if ta.ndim != 1 or len(ta) < 1:
        raise InputError("t", ta.shape, "must be a 1-D array of at least one time (s)")
    if ba.shape != (len(ta), FINGER_COUNT, 2):
        raise InputError("base", ba.shape, f"must have shape ({len(ta)}, {FINGER_COUNT}, 2)")
    if not np.all(np.isfinite(ta)):
        raise InputError("t", "NaN/inf", "must be finite")
    if not np.all(np.isfinite(ba)):
        bad = np.argwhere(~np.isfinite(ba))[0]
        raise InputError(f"base[{bad[0]}, {bad[1]}]", ba[tuple(bad)], "must be finite metres")
    if len(ta) > 1 and not np.all(np.diff(ta) > 0):
        raise InputError("t", "non-increasing", "must be strictly increasing")
    far = PLAUSIBLE["length"][1]
    if (np.abs(ba) > far).any():
        bad = np.argwhere(np.abs(ba) > far)[0]
        raise InputError(f"base[{bad[0]}, {bad[1]}]", float(ba[tuple(bad)]),
                         f"must be within {far:g} m of the work frame's origin")
    if ta[-1] - ta[0] > active().duration:
        raise active().refuse("duration", float(ta[-1] - ta[0]), "the simulated bases (s)")
    return ta, ba


def _phase_dict(p: Any) -> dict[str, Any]:
    if isinstance(p, Mapping):
        return dict(p)
    try:
        return {"name": str(p.name), "t_start": float(p.t_start), "t_end": float(p.t_end),
                "fingers": [int(f) for f in getattr(p, "fingers", ())]}
    except AttributeError:
        rule = "must be dicts or objects with name, t_start, t_end"
        raise InputError("phases", p, rule) from None


LET_GO_GRACE = 0.25  # s a slipping fibre is given to be let go before its slip counts


class FailureWatch:
    """Says when a run has certainly failed: a failure event, or an unplanned slip that
    ended with the fibre still on, or, while the object is held, whose fibre was not let go
    within LET_GO_GRACE (the rule of `outcome.letting_go`; on the substrate a fibre may
    take its time to slide off)."""

    def __init__(self, allowed_slip: Sequence[tuple[float, float]] | None) -> None:
        self.allowed_slip = allowed_slip
        self.seen = 0
        self.slipping: dict[int, float] = {}  # finger -> start of its unplanned slip

    def __call__(self, events: list[dict[str, Any]], t: float) -> bool:
        if len(events) == self.seen and not self.slipping:  # nothing new, nothing pending
            return False
        for d in events[self.seen:]:
            e = Event.from_dict(d)
            if e.finger in self.slipping:
                if e.kind == "slip_end":
                    return True
                if e.kind == "contact_lost" and (not e.values.get("held", False) or
                                                 int(e.values.get("contacts_left", 0)) >= 2):
                    del self.slipping[e.finger]
            if is_failure(e, self.allowed_slip):
                if e.kind != "slip_start" or e.finger is None:
                    return True
                self.slipping[e.finger] = e.t if e.values.get("held", False) else math.inf
        self.seen = len(events)
        return any(t - t0 > LET_GO_GRACE for t0 in self.slipping.values())

    def first(self, events: list[dict[str, Any]], ts: Sequence[float]) -> int | None:
        """The index of the first time in `ts` (increasing, no new events between them) at
        which the watch, called at each in turn, says the run has failed; None if none."""
        if not ts:
            return None
        if self(events, ts[0]):
            return 0
        if not self.slipping:  # nothing new and nothing pending: never, at any later time
            return None
        t0 = min(self.slipping.values())  # t - t0 > GRACE for some t0 iff for the smallest
        return next((q for q in range(1, len(ts)) if ts[q] - t0 > LET_GO_GRACE), None)


class GrowingRun:
    """The true run of bases commanded piece by piece and read between the pieces (a
    digital twin's truth). `extend(t, base)` simulates the samples after the last ones and
    returns the engine's record of all so far (`t`, `pose`, `tip`, `bases`, ...): the states
    that `simulate_bases` of all the samples at once, with the same scene, `perturb` and
    `seed`, goes through, bit for bit (tests/test_sim_growing.py). `stop` (`engine.Stop`)
    ends the run early."""

    def __init__(self, scene: Scene, *, perturb: Perturbation | None = None,
                 seed: int | None = None, time_tol: float = TIME_TOL,
                 seat_tol: float = SEAT_TOL, pull_off: str = "cone",
                 stop: Stop | None = None) -> None:
        pert = perturb or Perturbation()
        self.scene = sc = pert.apply_scene(scene)
        self.geometry = g = geometry_of(sc, pert.pull_offs(sc),
                                        worst_case=pull_off == "worst_case")
        self._bases = EffectiveBases(pert, np.random.default_rng(0 if seed is None else seed))
        p0 = sc.initial_pose
        self._run = Run(g, (p0.x, p0.y, p0.theta), sc.body.resting_edge(), time_tol,
                        seat_tol, stop)

    @property
    def record(self) -> Record:
        """The record of every sample simulated so far."""
        return self._run.rec

    def extend(self, t: ArrayLike, base: ArrayLike) -> Record:
        """Simulate samples at times `t` (n,), after the last, of bases `base` (n, 3, 2)."""
        ta, ba = _check_inputs(t, base)
        if self._run.t and not ta[0] > self._run.t[-1]:
            raise InputError("t", float(ta[0]),
                             f"must follow the last sample at {self._run.t[-1]:.6g} s")
        return self._grow(ta, ba)

    def _grow(self, ta: np.ndarray, ba: np.ndarray) -> Record:
        eff = self._bases(ba)
        return self._run.extend(ta.tolist(), eff.reshape(len(ta), -1))


def simulate_bases(
    t: ArrayLike,
    base: ArrayLike,
    scene: Scene,
    *,
    phases: Sequence[Mapping[str, Any]] | None = None,
    perturb: Perturbation | None = None,
    seed: int | None = None,
    target_pose: Pose | None = None,
    allowed_slip: Sequence[tuple[float, float]] | None = None,
    supports: Sequence[ArrayLike] | str | None = None,
    position_tol: float = POSITION_TOL,
    angle_tol: float = ANGLE_TOL,
    time_tol: float = TIME_TOL,
    seat_tol: float = SEAT_TOL,
    require_resting: bool = True,
    stop_at_failure: bool = False,
    pull_off: str = "cone",
    check_stage_limits: bool | str = False,
) -> Trace:
    """Simulate commanded finger bases `base` (N, 3, 2) at times `t` (N,) on `scene`.

    Driven only by the bases and the physics: the object starts at rest on the substrate
    at `scene.initial_pose`, fingers free. At every sample the massless object's equilibrium
    under the finger springs f_i = k (B_i - F_i) (eq. (1)) and the contacts is solved
    (generalising P = -K^-1 F_ext, eq. (20)); mode changes are located by bisection to
    `time_tol` seconds. `perturb` and `seed` (default 0) make the run reproducible.
    `target_pose`, `allowed_slip` (time intervals where slip is planned), `position_tol`
    and `angle_tol` define success; `supports` (3 convex polygons in each base's frame, or
    "station" for the triangles of `scene.station`) enables the support collision check.
    `phases` (dicts or objects with name, t_start, t_end, fingers) are passed through to
    the trace. `require_resting=False` judges a run that ends with the object held.
    `stop_at_failure` ends the run soon after its first failure (campaigns only need the
    verdict): the trace is then cut there. `pull_off` "cone" lets every finger's pull-off
    widen its friction cone, |T| <= mu (N + A_fo); "worst_case" is the paper's: the pull-off
    holds a fibre on down to N = -A_fo but adds no friction, so holding fingers count no
    pull-off and the finger that leaves pulls with its full pull-off.
    `check_stage_limits` reports `stage_limit` when the bases move faster or accelerate
    more than `scene.stages` allow: True or "commanded" takes them as commanded (every
    sample; `simulate_plan`'s default); "measured" as readings that carry the stages'
    positioning error (a twin's encoders): only rates beyond the limit by more than that
    error explains (`checks.measured_stage_limit_events`); False checks nothing.
    """
    ta, ba = _check_inputs(t, base)
    for name, v in (("position_tol", position_tol), ("angle_tol", angle_tol),
                    ("time_tol", time_tol), ("seat_tol", seat_tol)):
        if not (v > 0 and math.isfinite(v)):
            raise InputError(name, v, "must be a positive number")
    if check_stage_limits not in STAGE_CHECKS:
        raise InputError("check_stage_limits", check_stage_limits,
                         'must be True, False, "commanded" or "measured"')
    if pull_off not in PULL_OFF_MODELS:
        raise InputError("pull_off", pull_off, f"must be one of {', '.join(PULL_OFF_MODELS)}")
    if allowed_slip is not None:
        allowed_slip = [(float(a), float(b)) for a, b in allowed_slip]
    watch = FailureWatch(allowed_slip) if stop_at_failure else None
    truth = GrowingRun(scene, perturb=perturb, seed=seed, time_tol=time_tol,
                       seat_tol=seat_tol, pull_off=pull_off, stop=watch)
    sc, g = truth.scene, truth.geometry
    sups: list[np.ndarray] | None
    if isinstance(supports, str):
        if supports != "station":
            raise InputError("supports", supports, 'must be polygons or "station"')
        sups = support_templates(sc.station)
    else:
        sups = check_supports(supports)
    rec = truth._grow(ta, ba)

    tt = np.asarray(rec.t)
    bb = rec.bases
    tip = rec.tip
    raw = list(rec.events)
    raw += load_events(tt, bb, tip, sc.finger, g.edge_min, g.law)
    raw += travel_events(tt, bb, sc.stages.travel)
    if check_stage_limits:
        cut = int(np.searchsorted(ta, tt[-1], side="right"))
        if check_stage_limits == "measured":
            raw += measured_stage_limit_events(ta[:cut], ba[:cut], sc.stages.velocity,
                                               sc.stages.acceleration, sc.stages.sigma)
        else:
            raw += stage_limit_events(ta, ba, sc.stages.velocity, sc.stages.acceleration,
                                      upto=cut)
    raw += substrate_events(tt, bb, tip, sc.finger.radius, g.level)
    raw += fibre_events(tt, bb, tip, sc.finger.radius)
    if sups is not None:
        raw += support_events(tt, bb, sups)
    events = tuple(sorted((Event.from_dict(e) for e in raw), key=lambda e: e.t))
    pose = rec.pose
    final = Pose(*(float(v) for v in pose[-1]))
    resting = int(rec.sub[-1]) == STUCK or not require_resting
    outcome = judge(events, final, resting, target_pose, allowed_slip,
                    position_tol, angle_tol, rec.unresolved)
    return Trace(
        t=tt,
        obj_pose=pose,
        base=bb,
        tip=tip,
        contact=rec.contact,
        force=rec.force,
        mode=np.asarray(MODE_NAMES)[rec.mode],
        substrate=np.asarray(SUBSTRATE_NAMES)[np.asarray(rec.sub)],
        events=events,
        outcome=outcome,
        phases=tuple(_phase_dict(p) for p in (phases or ())),
        unresolved=tuple(rec.unresolved),
    )
