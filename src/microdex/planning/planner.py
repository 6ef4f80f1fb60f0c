"""The manipulation planner: grasp, lift, rotate with finger gaiting, translate, place, release."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from numpy.typing import NDArray

from microdex.budgets import active
from microdex.errors import PlanningError
from microdex.model import FINGER_COUNT, Scene, Task
from microdex.planning import budgets, gait, placing
from microdex.planning.blend import blended_strokes, squeeze_and_pull_off
from microdex.planning.checks import Check
from microdex.planning.clearance import Clearance
from microdex.planning.grasp import landing_contact
from microdex.planning.hand_over import simultaneous_bases
from microdex.planning.homeward import homeward
from microdex.planning.margins import demanded_grasp_force
from microdex.planning.moves import (
    Grip,
    State,
    arrival,
    compliant,
    compliant_moves,
    detached,
    held,
    lift,
    linear_bases,
    squeeze,
    turn,
)
from microdex.planning.overlap import overlapped
from microdex.planning.routing import approach, retreat
from microdex.planning.run_in import RUN_SHARES, kept_entry, run_in_approach
from microdex.planning.segments import Segment

Array = NDArray[np.float64]
TOL = 1e-9


@dataclass(frozen=True)
class Regrasp:
    """One finger change: `new` takes over from `replaced` on the `edge` ("left"/"right")."""

    new: int
    replaced: int
    edge: str
    theta: float


@dataclass(frozen=True)
class GaitPlan:
    """The planner's output before timing: segments, the gait and the forces used."""

    segments: list[Segment]
    pickup: tuple[int, int]
    regrasps: list[Regrasp]
    steps: list[float]
    grasp_force: float
    first_contacts: list[tuple[float, float]]  # (y_left, y_right) at the start of each turn
    support_gap: float  # least separation of two supports over the whole sequence (m)
    extra_checks: tuple[Check, ...] = ()  # checks of the states on a corner (tumble.py)


def rotation_steps(total: float, max_step: float) -> list[float]:
    """Split a rotation into equal steps of at most `max_step` (one grasp each)."""
    if abs(total) < TOL:
        return []
    n = math.ceil(abs(total) / max_step - 1e-9)
    return [total / n] * n


class _Planner:
    """The gait search: its parameters (forces, bendings, heights, the rotation steps) and
    its steps, picking up, regrasping and turning; the tail (`placing.finish`, or a tumble)
    follows the last turn. Geometry and clearances live in `space` (clearance.py), the
    idle fingers' routes in routing.py."""

    def __init__(self, scene: Scene, task: Task) -> None:
        self.scene, self.task = scene, task
        self.space = Clearance(scene)
        self.g = self.space.g
        self.layout = scene.station
        self.pull_off = scene.substrate_pull_off()
        self.grasp_force = grasp_force(scene, task)
        self.eps_grasp = float(self.g.law.bending(self.grasp_force))  # fibre law, (1)
        self.eps_rot = float(self.g.law.bending(task.rotation_force))
        self.eps_release = float(self.g.law.bending(min(task.release_force, task.rotation_force)))
        self.steps = rotation_steps(task.rotation, task.max_rotation_step)
        self.lift_height = lift_height(scene)
        self.min_gap = 2 * self.g.radius + self.layout.clearance / 3
        self.slide_end = self.g.level + self.g.radius + self.layout.clearance  # tip height
        self._attempts = 0
        self._search_limit = budgets.search_limit()
        # what follows the last turn: translate, place and release (`finish`), or a tumble
        self.tail: Callable[[State], list[Segment] | None] = partial(placing.finish, self)
        self.release_checks: list[Check] = []  # the release states' checks (`finish`)
        # each stroke's start and angle, to sample it again finer (`[task] overlap_free_moves`)
        self.strokes: dict[Segment, tuple[State, float]] = {}

    def pick_up(self, left: int, right: int, y: float = 0.0, start: Array | None = None
                ) -> tuple[list[Segment], State] | None:
        """Approach (from the parks, or from the bases `start`), grasp at height y on both
        side edges, lift and relax the grip to F_r (while rising with
        `[task] relax_while_rising`, else after); with `[task] blend_lift_and_place` the
        squeeze and the pull-off are one diagonal move (blend.py), which the pair may enter
        moving, run in together along the grasp line (run_in.py), where that reaches the
        detachment no later."""
        sp = self.space
        pose0 = self.scene.initial_pose.as_array()
        base = (np.array([sp.park(i, pose0) for i in range(FINGER_COUNT)]) if start is None
                else start.copy())
        state = State(pose0, base, None)
        gap = self.g.gap
        grip = Grip(left, right, y, y, -gap)
        pre = {left: (sp.edge_base(pose0, True, y, y, -gap), sp.outward(pose0, True)),
               right: (sp.edge_base(pose0, False, y, y, -gap), sp.outward(pose0, False))}
        r = approach(sp, "approach", state, pre)
        relax = self.task.relax_while_rising  # one diagonal move: rise and relax to F_r
        if self.task.blend_lift_and_place:  # the plain approach or a run-in (run_in.py)
            run_ins = [e for e in (run_in_approach(sp, state, pre, share)
                                   for share in RUN_SHARES) if e is not None]
            entry = r or (run_ins[0] if run_ins else None)
            if entry is None:
                return None
            s, state, detach = squeeze_and_pull_off(self.g, entry[1], grip, gap,
                                                    self.eps_grasp, self.pull_off,
                                                    self.lift_height)
            kept = kept_entry(r, run_ins, [s], self.scene.stages)
            assert kept is not None
            segs = kept[0]
            follow, state = detached(self.g, state, s.base[-1], detach, self.lift_height,
                                     self.eps_rot if relax else self.eps_grasp)
            segs = [*segs, s, follow]
        elif r is None:
            return None
        else:
            segs, state = r
            s, state = squeeze(self.g, "grasp", state, grip, -gap, self.eps_grasp)
            pulled, state = lift(self.g, state, self.lift_height, self.pull_off,
                                 self.eps_rot if relax else None)
            segs += [s, *pulled]
        if not relax:
            s, state = held(self.g, "lift", state, state.pose, self.eps_rot)
            segs.append(s)
        return segs, state

    def resampled(self, stroke: Segment, samples: int) -> Segment | None:
        """A stroke of the search sampled again in `samples` samples (None if not one)."""
        known = self.strokes.get(stroke)
        return None if known is None else turn(self.g, known[0], known[1], samples)[0]

    def regrasp(self, state: State, choice: gait.RegraspChoice, dtheta_next: float
                ) -> tuple[list[Segment], State, Regrasp] | None:
        """The free finger lands beside the one it replaces (grasp.landing_contact), takes
        the load over and the replaced finger retreats to its park; None if not clear."""
        self._attempts += 1
        if self._attempts > self._search_limit:
            raise active().refuse("regrasps", self._attempts,
                                  "the gait search (regrasp candidates tried, "
                                  f"{budgets.SEARCH_PER_REGRASP} per budgeted regrasp)")
        grip = state.grip
        assert grip is not None
        free = gait.third_finger(grip.left, grip.right)
        on_left = choice.replace_left
        replaced = grip.left if on_left else grip.right
        partner_y = grip.y_right if on_left else grip.y_left
        replaced_y = grip.y_left if on_left else grip.y_right
        y_new = landing_contact(partner_y, replaced_y, self.g.radius, dtheta_next, on_left,
                                self.min_gap, choice.far_side)
        if abs(y_new) > self.g.half_height - self.g.radius - self.layout.clearance / 3:
            return None
        sp, pose, eps, gap = self.space, state.pose, self.eps_rot, self.g.gap
        new_grip = (Grip(free, grip.right, y_new, grip.y_right, eps) if on_left
                    else Grip(grip.left, free, grip.y_left, y_new, eps))
        side = -1 if on_left else 1
        refs = {grip.left: (-1, grip.y_left), grip.right: (1, grip.y_right),
                free: (side, y_new)}
        goal = sp.edge_base(pose, on_left, y_new, partner_y, -gap)
        # the commanded bases first (where most candidates fail: the supports), from where
        # every clear approach ends (moves.arrival); then the retreat, the hand-over's
        # equilibria and the approach
        partner = new_grip.right if on_left else new_grip.left
        if self.task.simultaneous_hand_over:  # (iii): one move, landing while unloading
            found = simultaneous_bases(sp, state, refs, free, replaced, partner, on_left, goal,
                                       eps)
            if found is None:
                return None
            st, both, goal = found
            end = both[1][-1]
        else:
            st = arrival(self.g, state, {free: goal})
            land = linear_bases(st, {free: sp.edge_base(pose, on_left, y_new, partner_y, eps)})
            if not sp.bases_clear(land[1]):
                return None
            mid = State(pose, land[1][-1].copy(), grip)
            off = linear_bases(mid, {
                replaced: sp.edge_base(pose, on_left, replaced_y, partner_y, -gap),
                partner: sp.edge_base(pose, not on_left, partner_y, y_new, eps)})
            if not sp.bases_clear(off[1]):
                return None
            end = off[1][-1]
        back = retreat(sp, "regrasp", State(pose, end.copy(), new_grip),
                       {replaced: sp.outward(pose, on_left)})
        if back is None:
            return None
        if self.task.simultaneous_hand_over:
            handover = [compliant(self.g, "regrasp", st, refs, both, lead=free, detaching=True,
                                  leaving=replaced)]
        else:
            handover = compliant_moves(self.g, "regrasp", refs, [(st, land, free, False),
                                                                  (mid, off, replaced, True)])
        if not sp.clear(handover):
            return None
        r = approach(sp, "regrasp", state, {free: (goal, sp.outward(pose, on_left))})
        if r is None:
            return None
        return [*r[0], *handover, *back[0]], back[1], Regrasp(
            free + 1, replaced + 1, "left" if on_left else "right", float(pose[2]))

    def rotations(self, state: State, k: int
                  ) -> tuple[list[Segment], State, list[Regrasp], list[tuple[float, float]]] | None:
        """Depth-first search over the regrasp choices of steps k.. for a clear sequence."""
        grip = state.grip
        assert grip is not None
        first = (grip.y_left, grip.y_right)
        seg, st = turn(self.g, state, self.steps[k])
        if self.task.overlap_free_moves or self.task.blend_lift_and_place:
            self.strokes[seg] = (state, self.steps[k])
        if not self.space.clear([seg]):
            return None
        if k == len(self.steps) - 1:
            tail = self.tail(st)
            if tail is None or not self.space.clear(tail):
                return None
            return [seg, *tail], st, [], [first]
        for segs, after, swaps in self.regrasps(st, self.steps[k + 1]):
            rest = self.rotations(after, k + 1)
            if rest is not None:
                return [seg, *segs, *rest[0]], rest[1], [*swaps, *rest[2]], [first, *rest[3]]
        return None

    def regrasps(self, state: State, dtheta_next: float
                 ) -> Iterator[tuple[list[Segment], State, list[Regrasp]]]:
        """Clear finger changes before the next turn, best first: one regrasp, then two in a
        row (the released finger at once takes over from the other one)."""
        singles = []
        for r in self._single_regrasps(state, dtheta_next):
            singles.append(r)
            yield r[0], r[1], [r[2]]
        for segs, mid, swap in singles:
            for segs2, after, swap2 in self._single_regrasps(mid, dtheta_next):
                if swap2.new != swap.replaced:
                    continue
                yield [*segs, *segs2], after, [swap, swap2]

    def _single_regrasps(self, state: State, dtheta_next: float
                         ) -> Iterator[tuple[list[Segment], State, Regrasp]]:
        """The clear single regrasps of the free finger, in the gait's order."""
        g2 = state.grip
        assert g2 is not None
        free = gait.third_finger(g2.left, g2.right)
        for choice in gait.regrasp_orders(self.layout, float(state.pose[2]), dtheta_next,
                                          g2.left, g2.right, free):
            r = self.regrasp(state, choice, dtheta_next)
            if r is not None:
                yield r


def lift_height(scene: Scene) -> float:
    """How far the lift raises the object: its circumcircle one clearance above the
    substrate."""
    return (scene.substrate.level + scene.body.circumradius + scene.station.clearance) - \
        scene.initial_pose.y


def grasp_force(scene: Scene, task: Task) -> float:
    """The task's normal grasp force, or "auto": (2) with `grasp_margin`, plus what two
    standard deviations of the two stages' relative positioning error (sqrt(2) sigma)
    demand (margins.demanded_grasp_force)."""
    if task.grasp_force is not None:
        return task.grasp_force
    return demanded_grasp_force(scene, task.grasp_margin)


def build_sequence(scene: Scene, task: Task) -> GaitPlan:
    """Search the gait and build every segment of the plan (not yet timed)."""
    p = _Planner(scene, task)
    quarter = task.rotation / (math.pi / 2)
    if (task.release and abs(quarter - round(quarter)) <= 1e-6 and round(quarter) % 2
            and scene.body.shape != "polygon"):
        return _tumbled(p)
    found = _gait_search(p, p.steps[0] if p.steps else 0.0)
    if found is not None:
        pair, segs, regrasps, firsts = found
        segs = _shortened(p, segs)
        return GaitPlan(segs, pair, regrasps, p.steps, p.grasp_force, firsts,
                        p.space.least_gap(segs), tuple(p.release_checks))
    raise PlanningError("support clearance", "", "no finger gait keeps the three supports "
                        "apart and the object off the substrate for this task")


def _shortened(p: _Planner, segs: list[Segment]) -> list[Segment]:
    """The found gait's segments with `[task] overlap_free_moves` (overlap.py), then
    `blend_lift_and_place` (blend.py, on the strokes as overlapped) applied, and last the
    last stroke's idle finger stopped short of its park (homeward.py, with the overlap)."""
    if p.task.overlap_free_moves:
        segs = overlapped(p.space, segs, p.resampled)
    if p.task.blend_lift_and_place:
        segs = blended_strokes(p, segs)
    if p.task.overlap_free_moves:
        segs = homeward(p.space, segs)
    return segs


def _gait_search(p: _Planner, first_turn: float, y: float = 0.0
                 ) -> tuple[tuple[int, int], list[Segment], list[Regrasp],
                            list[tuple[float, float]]] | None:
    """The first clear gait over the pick-up pairs: pick up at height y, the turns with their
    regrasps, then `p.tail`; the pair (numbered from 1), segments, regrasps and each turn's
    first grip, or None."""
    for left, right in gait.pickup_orders(p.layout, first_turn):
        picked = p.pick_up(left, right, y)
        if picked is None or not p.space.clear(picked[0]):
            continue
        segs, state = picked
        regrasps: list[Regrasp] = []
        firsts: list[tuple[float, float]] = []
        if p.steps:
            r = p.rotations(state, 0)
            if r is None:
                continue
            more, state, regrasps, firsts = r
        else:
            tail = p.tail(state)
            if tail is None or not p.space.clear(tail):
                continue
            more = tail
        return (left + 1, right + 1), segs + more, regrasps, firsts
    return None


def _tumbled(p: _Planner) -> GaitPlan:
    """An odd quarter turn placed by tumbling over a corner (tumble.py) after the turns by a
    multiple of 180° (rolling, regrasps), over the pick-up pairs; refused with the pair
    switch's reasons (pair_switch.py) when no tumble is clear."""
    from microdex.planning import tumble
    from microdex.planning.pair_switch import refuse_switch

    sign = 1 if p.task.rotation > 0 else -1
    held_turn = p.task.rotation - sign * math.pi / 2
    half_turns = round(held_turn / math.pi)
    p.steps = rotation_steps(held_turn, p.task.max_rotation_step)
    # the grip picks up near the corners that will be the lower ones after the held turns
    y = tumble.grip_height(p) * (1 if half_turns % 2 == 0 else -1)
    checks: list[Check] = []
    tilt_first: list[tuple[float, float]] = []

    def tail(state: State) -> list[Segment] | None:
        framed = tumble.reframed(state, half_turns)
        built = tumble.build(p, framed, sign)
        if built is None:
            return None
        checks[:] = built[1]
        assert framed.grip is not None
        tilt_first[:] = [(framed.grip.y_left, framed.grip.y_right)]
        return tumble.unframed(built[0], half_turns)

    p.tail = tail
    found = (_gait_search(p, p.steps[0] if p.steps else sign * tumble.TILT, y)
             if p.scene.body.shape in ("square", "rectangle") else None)
    if found is not None:
        pair, segs, regrasps, firsts = found
        if p.task.overlap_free_moves:
            segs = overlapped(p.space, segs, p.resampled)
        return GaitPlan(segs, pair, regrasps, [*p.steps, sign * tumble.TILT], p.grasp_force,
                        [*firsts, *tilt_first], p.space.least_gap(segs),
                        tuple(checks))
    if half_turns and p.scene.body.shape in ("square", "rectangle"):
        two = _placed_then_tumbled(p.scene, p.task, held_turn, sign)
        if two is not None:
            return two
    refuse_switch(p.scene, p.task)
    raise AssertionError("refuse_switch returns only by raising")


def _placed_then_tumbled(scene: Scene, task: Task, held_turn: float, sign: int
                         ) -> GaitPlan | None:
    """The turns by a multiple of 180° placed and released in place as usual, then the
    square picked up again, low, and tumbled by the odd quarter turn to the target."""
    from microdex.planning import tumble

    first = replace(task, rotation=held_turn, translation=(0.0, 0.0))
    try:
        a = build_sequence(replace(scene, task=first), first)
    except PlanningError:
        return None
    quarter = replace(task, rotation=sign * math.pi / 2)
    q = _Planner(replace(scene, task=quarter), quarter)
    y = tumble.grip_height(q)
    for left, right in gait.pickup_orders(q.layout, sign * tumble.TILT):
        picked = q.pick_up(left, right, y, start=a.segments[-1].base[-1])
        if picked is None or not q.space.clear(picked[0]):
            continue
        built = tumble.build(q, picked[1], sign)
        if built is None:
            continue
        more = tumble.unframed(picked[0] + built[0], round(held_turn / math.pi))
        return GaitPlan(a.segments + more, a.pickup, a.regrasps, [*a.steps, sign * tumble.TILT],
                        a.grasp_force, [*a.first_contacts, (y, y)],
                        min(a.support_gap, q.space.least_gap(more)),
                        tuple(built[1]))
    return None
