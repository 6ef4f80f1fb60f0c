"""The verdict on a simulated manipulation: success, or the first cause of failure."""

from __future__ import annotations

import math
from collections.abc import Sequence

from microdex.model import Pose
from microdex.sim.trace import Event, Outcome

POSITION_TOL = 5e-6  # m, default tolerance on the final centre
ANGLE_TOL = math.radians(0.5)  # rad, default tolerance on the final angle

# always failures
FAILURE_KINDS = frozenset({
    "dropped", "overload", "over_bending", "support_collision", "corner_on_substrate",
    "travel_exceeded", "finger_on_substrate", "stage_limit", "fibre_collision",
})


def _within(t: float, intervals: Sequence[tuple[float, float]]) -> bool:
    return any(a <= t <= b for a, b in intervals)


def is_failure(e: Event, allowed_slip: Sequence[tuple[float, float]] | None) -> bool:
    """Is this event a failure?

    Always: dropped, overload, over_bending, support_collision, corner_on_substrate,
    travel_exceeded, finger_on_substrate, stage_limit, fibre_collision. A `slip_start` of
    a finger pushing on the object (N >= 0; a finger pulled beyond zero normal force is
    letting go, its cone shrinks to nothing at the pull-off; the object sliding on the
    substrate is judged by the final pose): when `allowed_slip` intervals are given, any
    such slip outside them; otherwise (the physical rule) such a slip while the object is
    held off the substrate, or while it rests there if the slipping friction pulls it away
    from the substrate (`lift` > 0: the fibre fails to take it off; a fibre whose friction
    presses the object onto the substrate slides off it). A `contact_lost`: while the
    object is held off the substrate and fewer than two contacts remain (the grasp is gone).
    """
    if e.kind in FAILURE_KINDS:
        return True
    if e.kind == "slip_start":
        if e.finger is None or float(e.values.get("normal", 0.0)) < 0.0:
            return False
        if allowed_slip is not None:
            return not _within(e.t, allowed_slip)
        if e.values.get("held", False):
            return True
        return float(e.values.get("lift", 0.0)) > 0.0  # failing to take it off the substrate
    if e.kind == "contact_lost":
        return bool(e.values.get("held", False)) and int(e.values.get("contacts_left", 2)) < 2
    return False


def letting_go(events: Sequence[Event]) -> list[Event]:
    """Slips of a fibre that is being let go: it slides until it loses its contact, with no
    slip_end between, and the object stays grasped by two other contacts (or rests).

    The paper assumes the finger to detach is the one whose adhesion is largest (§II.C):
    how it slides on its way off does not disturb the grasp, which is judged by the events
    of the fingers that stay. A loss at the instant the object is dropped lets go of nothing.
    """
    drops = {e.t for e in events if e.kind == "dropped"}
    out = []
    for i, e in enumerate(events):
        if e.kind != "slip_start" or e.finger is None:
            continue
        nxt = next((n for n in events[i + 1:] if n.finger == e.finger
                    and n.kind in ("slip_end", "contact_lost")), None)
        if nxt is not None and nxt.kind == "contact_lost" and nxt.t not in drops and (
                not nxt.values.get("held", False) or int(nxt.values.get("contacts_left", 0)) >= 2):
            out.append(e)
    return out


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    w = math.remainder(a, 2 * math.pi)
    return math.pi if w == -math.pi else w


def judge(
    events: Sequence[Event], final: Pose, resting: bool, target: Pose | None,
    allowed_slip: Sequence[tuple[float, float]] | None,
    position_tol: float = POSITION_TOL, angle_tol: float = ANGLE_TOL,
    unresolved: Sequence[float] = (),
) -> Outcome:
    """Success when no failure event occurred, the object rests on the substrate and, with a
    target, its final pose is within `position_tol` (centre distance) and `angle_tol`."""
    err = None
    if target is not None:
        err = (final.x - target.x, final.y - target.y, wrap_angle(final.theta - target.theta))
    released = letting_go(events)
    fails = sorted((e for e in events if is_failure(e, allowed_slip) and e not in released),
                   key=lambda e: e.t)
    if fails and (not unresolved or fails[0].t <= min(unresolved)):
        return Outcome(False, fails[0].kind, final, err, fails[0])
    if unresolved:  # the simulator could not resolve the contacts: no verdict of success
        return Outcome(False, "unresolved", final, err)
    if not resting:
        return Outcome(False, "not_resting", final, err)
    if err is not None and (math.hypot(err[0], err[1]) > position_tol
                            or abs(err[2]) > angle_tol):
        return Outcome(False, "pose_error", final, err)
    return Outcome(True, None, final, err)
