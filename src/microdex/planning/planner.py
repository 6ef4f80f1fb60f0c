"""The manipulation planner: grasp, lift, rotate with finger gaiting, translate, place, release."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from microdex.budgets import active
from microdex.errors import PlanningError
from microdex.model import FINGER_COUNT, Scene, Task
from microdex.planning import budgets, gait, release
from microdex.planning.checks import Check
from microdex.planning.grasp import grasp_direction, landing_contact
from microdex.planning.margins import demanded_grasp_force
from microdex.planning.moves import (
    ANGLE_STEP,
    STEP,
    Geometry,
    Grip,
    State,
    compliant,
    free_move,
    free_path,
    held,
    lift,
    squeeze,
    turn,
)
from microdex.planning.segments import Segment, path_samples, sample_count, to_world
from microdex.planning.supports import support_gaps

Array = NDArray[np.float64]
TOL = 1e-9
PRESS = 0.5e-6  # m: a placed polygon's bases go this far down before they open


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
    def __init__(self, scene: Scene, task: Task) -> None:
        self.scene, self.task = scene, task
        self.g = Geometry.of(scene)
        self.layout = scene.station
        self.pull_off = scene.substrate_pull_off()
        self.grasp_force = grasp_force(scene, task)
        self.eps_grasp = float(self.g.law.bending(self.grasp_force))  # fibre law, (1)
        self.eps_rot = float(self.g.law.bending(task.rotation_force))
        self.eps_release = float(self.g.law.bending(min(task.release_force, task.rotation_force)))
        self.steps = rotation_steps(task.rotation, task.max_rotation_step)
        circum = scene.body.circumradius
        self.lift_height = (self.g.level + circum + self.layout.clearance) - \
            scene.initial_pose.y
        self.park_radius = circum + self.layout.park_distance
        self.min_gap = 2 * self.g.radius + self.layout.clearance / 3
        self.slide_end = self.g.level + self.g.radius + self.layout.clearance  # tip height
        self._cleared: dict[int, bool] = {}
        self._gaps: dict[int, float] = {}
        self._kept: list[Segment] = []  # keeps checked segments alive, so ids stay unique
        self._attempts = 0
        self._search_limit = budgets.search_limit()
        # what follows the last turn: translate, place and release (`finish`), or a tumble
        self.tail: Callable[[State], list[Segment] | None] = self.finish
        self.release_checks: list[Check] = []  # the release states' checks (`finish`)

    # -- geometry helpers ------------------------------------------------------------------
    def park(self, finger: int, centre: Array) -> Array:
        """Where an idle finger waits: beyond the object along its support direction."""
        phi = self.layout.support_directions[finger]
        p = centre[:2] + self.park_radius * np.array([math.cos(phi), math.sin(phi)])
        p[1] = max(p[1], self.g.level + self.g.radius + self.layout.clearance)
        return p

    def edge_base(self, pose: Array, on_left: bool, y: float, y_partner: float,
                  bending: float) -> Array:
        """World base of a finger at contact y on the left/right edge, grasping with a
        partner at y_partner on the other edge, with the given bending, (10) and (11)."""
        yl, yr = (y, y_partner) if on_left else (y_partner, y)
        u = grasp_direction(self.g.width, np.array(yl), np.array(yr))
        sign = 1.0 if on_left else -1.0
        tip = np.array([-sign * (self.g.width / 2 + self.g.radius), y])
        return to_world(pose[None], (tip + sign * bending * u)[None])[0]

    def approach(self, phase: str, state: State, targets: dict[int, tuple[Array, Array]]
                 ) -> tuple[list[Segment], State] | None:
        """Bring idle fingers one by one to (base, outward normal) targets by clear routes."""
        segs: list[Segment] = []
        for i, (b, n) in targets.items():
            r = self.route(phase, state, i, b, n, arriving=True)
            if r is None:
                return None
            segs += r[0]
            state = r[1]
        return segs, state

    def retreat(self, phase: str, state: State, fingers: dict[int, Array]
                ) -> tuple[list[Segment], State] | None:
        """Move fingers off their edges along the outward normals, then by clear routes to
        their parks."""
        segs: list[Segment] = []
        for i, n in fingers.items():
            s0, state = free_path(self.g, phase, state, i, (state.base[i] + self.g.gap * n)[None])
            r = self.route(phase, state, i, self.park(i, state.pose), n, arriving=False)
            if r is None:
                return None
            segs += [s0, *r[0]]
            state = r[1]
        return segs, state

    def route(self, phase: str, state: State, finger: int, goal: Array, normal: Array,
              arriving: bool) -> tuple[list[Segment], State] | None:
        """The first clear route of an idle finger: straight, out along the edge normal,
        or around the object either way."""
        start = state.base[finger]
        edge_point = goal if arriving else start
        out = self.straight_out(edge_point, normal)

        def candidates() -> Iterator[list[Array]]:
            yield [goal[None]]
            yield [out[None], goal[None]]
            for direction in (1.0, -1.0):
                arc = self.orbit(state.pose, start, goal, direction)
                yield [arc[:1], arc[1:], goal[None]]

        for legs in candidates():
            segs, end = [], state
            for leg in legs:
                seg, end = free_path(self.g, phase, end, finger, leg)
                segs.append(seg)
            if all(self.misses_object(sg) for sg in segs) and self.clear(segs):
                return segs, end
        return None

    def orbit(self, pose: Array, start: Array, goal: Array, direction: float) -> Array:
        """Waypoints on a circle around the object from `start`'s bearing to `goal`'s,
        turning `direction` (+1 CCW), kept above the substrate."""
        c = pose[:2]
        a0 = math.atan2(*(start - c)[::-1])
        a1 = math.atan2(*(goal - c)[::-1])
        sweep = (a1 - a0) % (2 * math.pi)
        if direction < 0:
            sweep -= 2 * math.pi
        n = max(int(abs(sweep) / math.radians(3)), 2)
        angles = a0 + np.linspace(0.0, sweep, n)
        radius = self.scene.body.circumradius + self.g.radius + self.layout.clearance
        pts = c[None] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        pts[:, 1] = np.maximum(pts[:, 1], self.g.level + self.g.radius + self.layout.clearance)
        return np.asarray(pts)

    def misses_object(self, seg: Segment) -> bool:
        """Every free fibre of a free move stays clear of the object (conservatively).

        During a free move the object is held still: its polygon is that of the first pose.
        """
        x, y, theta = seg.pose[0]
        c, s = math.cos(theta), math.sin(theta)
        normal = self.g.normals @ np.array([[c, s], [-s, c]])  # edge normals, work frame
        offset = self.g.offsets + normal @ np.array([x, y])
        free = ~np.isfinite(seg.contact[..., 0])  # (n, FINGER_COUNT)
        dist = (seg.base @ normal.T - offset).max(axis=2)  # outside the polygon by
        return bool((dist[free] >= self.g.radius * 0.999).all())

    def straight_out(self, point: Array, normal: Array) -> Array:
        """A point out from `point` along `normal`, stopping short of the substrate."""
        far = self.g.width / 2 + self.layout.park_distance
        floor = self.g.level + self.g.radius + self.layout.clearance / 2
        if normal[1] < 0:
            far = min(far, max(point[1] - floor, 0.0) / -normal[1])
        return np.asarray(point + far * normal)

    def outward(self, pose: Array, on_left: bool) -> Array:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        sign = -1.0 if on_left else 1.0
        return np.array([sign * c, sign * s])

    # -- safety of a piece of plan ---------------------------------------------------------
    def clear(self, segs: list[Segment]) -> bool:
        """Supports never overlap and nothing lifted touches the substrate."""
        return all(self._clear(seg) for seg in segs)

    def _clear(self, seg: Segment) -> bool:
        # segments are immutable and live as long as the planner: check each one once
        known = self._cleared.get(id(seg))
        if known is not None:
            return known
        ok = bool(self.support_gap(seg) > 0
                  and (seg.base[..., 1] - self.g.radius).min() >= self.g.level - TOL)
        if ok and seg.phase in ("rotate", "regrasp", "translate"):
            corners = to_world(seg.pose, np.repeat(self.g.vertices[None], len(seg.s), 0))
            ok = bool(corners[..., 1].min() >= self.g.level)
        self._cleared[id(seg)] = ok
        return ok

    def support_gap(self, seg: Segment) -> float:
        """Least separation of any two supports over a segment (computed once for each)."""
        gap = self._gaps.get(id(seg))
        if gap is None:
            gap = float(support_gaps(self.layout, seg.base).min())
            self._gaps[id(seg)] = gap
            self._kept.append(seg)
        return gap

    # -- phases ----------------------------------------------------------------------------
    def pick_up(self, left: int, right: int, y: float = 0.0, start: Array | None = None
                ) -> tuple[list[Segment], State] | None:
        """Approach (from the parks, or from the bases `start`), grasp at height y on both
        side edges, lift."""
        pose0 = self.scene.initial_pose.as_array()
        base = (np.array([self.park(i, pose0) for i in range(FINGER_COUNT)]) if start is None
                else start.copy())
        state = State(pose0, base, None)
        gap = self.g.gap
        grip = Grip(left, right, y, y, -gap)
        pre = {left: (self.edge_base(pose0, True, y, y, -gap), self.outward(pose0, True)),
               right: (self.edge_base(pose0, False, y, y, -gap),
                       self.outward(pose0, False))}
        r = self.approach("approach", state, pre)
        if r is None:
            return None
        segs, state = r
        s, state = squeeze(self.g, "grasp", state, grip, -gap, self.eps_grasp)
        segs.append(s)
        pulled, state = lift(self.g, state, self.lift_height, self.pull_off)
        segs += pulled
        s, state = held(self.g, "lift", state, state.pose, self.eps_rot)
        segs.append(s)
        return segs, state

    def regrasp(self, state: State, choice: gait.RegraspChoice, dtheta_next: float
                ) -> tuple[list[Segment], State, Regrasp] | None:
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
        pose, eps, gap = state.pose, self.eps_rot, self.g.gap
        new_grip = (Grip(free, grip.right, y_new, grip.y_right, eps) if on_left
                    else Grip(grip.left, free, grip.y_left, y_new, eps))
        r = self.approach("regrasp", state, {
            free: (self.edge_base(pose, on_left, y_new, partner_y, -gap),
                   self.outward(pose, on_left))})
        if r is None:
            return None
        segs, st = r
        side = -1 if on_left else 1
        refs = {grip.left: (-1, grip.y_left), grip.right: (1, grip.y_right),
                free: (side, y_new)}
        landed = self.edge_base(pose, on_left, y_new, partner_y, eps)
        s, b = compliant(self.g, "regrasp", st, refs, {free: landed}, lead=free,
                         detaching=False)
        if not self.clear([s]):
            return None
        segs.append(s)
        st = State(pose, b, grip)
        partner = new_grip.right if on_left else new_grip.left
        leave = self.edge_base(pose, on_left, replaced_y, partner_y, -gap)
        partner_base = self.edge_base(pose, not on_left, partner_y, y_new, eps)
        s, b = compliant(self.g, "regrasp", st, refs, {replaced: leave, partner: partner_base},
                         lead=replaced, detaching=True)
        if not self.clear([s]):
            return None
        segs.append(s)
        st = State(pose, b, new_grip)
        back = self.retreat("regrasp", st, {replaced: self.outward(pose, on_left)})
        if back is None:
            return None
        segs += back[0]
        st = back[1]
        return segs, st, Regrasp(free + 1, replaced + 1, "left" if on_left else "right",
                                 float(pose[2]))

    def rotations(self, state: State, k: int
                  ) -> tuple[list[Segment], State, list[Regrasp], list[tuple[float, float]]] | None:
        """Depth-first search over the regrasp choices of steps k.. for a clear sequence."""
        grip = state.grip
        assert grip is not None
        first = (grip.y_left, grip.y_right)
        seg, st = turn(self.g, state, self.steps[k])
        if not self.clear([seg]):
            return None
        if k == len(self.steps) - 1:
            tail = self.tail(st)
            if tail is None or not self.clear(tail):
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
        g2 = state.grip
        assert g2 is not None
        free = gait.third_finger(g2.left, g2.right)
        for choice in gait.regrasp_orders(self.layout, float(state.pose[2]), dtheta_next,
                                          g2.left, g2.right, free):
            r = self.regrasp(state, choice, dtheta_next)
            if r is not None:
                yield r

    def finish(self, state: State) -> list[Segment] | None:
        """Translate, place, release by sliding along the edges, open, retract; with the
        "press" release (release.py) the free finger presses the top edge while the side
        fibres open and lifts off last."""
        segs: list[Segment] = []
        dx, dy = self.task.translation
        grip = state.grip
        assert grip is not None
        if abs(dx) > TOL or abs(dy) > TOL:
            s, state = held(self.g, "translate", state, state.pose + np.array([dx, dy, 0.0]),
                            grip.bending, carry_idle=True)
            segs.append(s)
        if not self.task.release:
            return segs
        if self.scene.body.shape == "polygon":
            released = self._release_polygon(state)
            return None if released is None else segs + released
        rest = state.pose.copy()
        rest[1] = self.g.level + self.g.half_height
        s, state = held(self.g, "place", state, rest, grip.bending)
        segs.append(s)
        s, state = held(self.g, "release", state, rest, self.eps_release)
        segs.append(s)
        slid = self._slide(state)
        segs.append(slid)
        state = State(state.pose, slid.base[-1].copy(), state.grip,
                      (slid.base[-1].copy(), slid.contact[-1].copy(), slid.force[-1].copy()))
        strategy = release.release_strategy(self.scene)
        press = release.press_force(self.scene)
        self.release_checks = release.release_checks(self.scene, strategy, press)
        top, up = gait.third_finger(grip.left, grip.right), np.array([0.0, 1.0])
        tip = state.pose[:2] + np.array([0.0, self.g.half_height + self.g.radius])
        if strategy == "press":
            r = self.approach("release", state, {top: (tip + self.g.gap * up, up)})
            if r is None:
                return None
            segs += r[0]
            s, state = release.press_move(self.g, "release", r[1], top, tip, press, True)
            segs.append(s)
        assert state.hold is not None
        on_top = (state.hold[1][top].copy(), state.hold[2][top].copy())
        opened = self._open(state)
        up_sides = opened.base[-1].copy()
        up_sides[[grip.left, grip.right], 1] = state.pose[1]
        state = State(state.pose, opened.base[-1].copy(), None)
        lifted, state = free_move(self.g, "retract", state, {grip.left: up_sides[grip.left],
                                                            grip.right: up_sides[grip.right]})
        away = {grip.left: self.outward(state.pose, True),
                grip.right: self.outward(state.pose, False)}
        if strategy == "press":
            opened, lifted = (release.pressing(sg, top, *on_top) for sg in (opened, lifted))
            s, state = release.press_move(self.g, "retract", state, top, tip, press, False)
            segs += [opened, lifted, s]
            away[top] = up
        else:
            segs += [opened, lifted]
        back = self.retreat("retract", state, away)
        return None if back is None else segs + back[0]

    def _release_polygon(self, state: State) -> list[Segment] | None:
        """Place a polygon on its lowest edge, drop the squeeze to `release_force`, press the
        bases `PRESS` down (the fibres stick, (2): k PRESS < mu N, so the object is pushed
        onto the substrate), open straight out along the gripped edges' normals (they need
        not be vertical, so the fibres do not slide down them), retreat to the parks."""
        grip = state.grip
        assert grip is not None
        g = self.g
        rest = state.pose.copy()
        c, sn = math.cos(rest[2]), math.sin(rest[2])
        rest[1] = g.level - float((sn * g.vertices[:, 0] + c * g.vertices[:, 1]).min())
        segs: list[Segment] = []
        s, state = held(g, "place", state, rest, grip.bending)
        segs.append(s)
        s, state = held(g, "release", state, rest, self.eps_release)
        segs.append(s)
        normals = {grip.left: self.outward(rest, True), grip.right: self.outward(rest, False)}
        hold = state.hold
        assert hold is not None
        n_rel = float(g.law.force(self.eps_release))
        t_max = self.scene.contact.friction * n_rel
        if not g.k * PRESS < t_max:
            raise PlanningError("release press", "(2)", f"pressing {PRESS * 1e6:.3g} µm needs "
                                f"{g.k * PRESS * 1e6:.4g} µN of friction, above μN = "
                                f"{t_max * 1e6:.4g} µN at the release force")
        out = self.eps_release + g.gap
        n_press = len(path_samples(sample_count(PRESS, 0.0, STEP, ANGLE_STEP)))
        n_open = len(path_samples(sample_count(out, 0.0, STEP, ANGLE_STEP)))
        for pressing, n in ((True, n_press), (False, n_open)):
            sp = path_samples(n)
            pose, base, contact, force = _at_rest(state, n)
            down = sp * PRESS if pressing else np.full(n, PRESS)
            away = np.zeros(n) if pressing else sp * out
            normal = g.law.force(np.maximum(self.eps_release - away, 0.0))
            tangential = np.minimum(g.k * down, self.scene.contact.friction * normal)
            on = normal > 0
            for i, nw in normals.items():
                base[:, i] = hold[0][i][None] + away[:, None] * nw[None]
                base[:, i, 1] -= down
                contact[:, i] = np.where(on[:, None], hold[1][i][None], np.nan)
                force[:, i] = (normal / n_rel)[:, None] * hold[2][i][None]
                force[:, i, 1] -= np.where(on, tangential, 0.0)
            seg = Segment("release", sp, pose, base, contact, force,
                          (grip.left + 1, grip.right + 1))
            segs.append(seg)
            state = State(state.pose, seg.base[-1].copy(), state.grip)
        back = self.retreat("retract", State(state.pose, state.base, None), normals)
        return None if back is None else segs + back[0]

    def _slide(self, state: State) -> Segment:
        """Slide both fibres down their edges: stick until |T| = mu N, then slip, (2)."""
        grip = state.grip
        assert grip is not None
        g, mu = self.g, self.scene.contact.friction
        n_force = float(g.law.force(grip.bending))
        t_slip = mu * n_force
        # each fibre slides from its own contact (rolling has moved the contacts along
        # the edges) to just above the substrate
        y_edge = state.pose[1] + math.cos(state.pose[2]) * np.array([grip.y_left, grip.y_right])
        travel = y_edge - self.slide_end + t_slip / g.k
        s = path_samples(sample_count(float(travel.max()), 0.0, STEP, ANGLE_STEP))
        pose, base, contact, force = _at_rest(state, len(s))
        for i, on_left in ((grip.left, True), (grip.right, False)):
            nx = self.outward(state.pose, on_left)[0]
            down = s * travel[0 if on_left else 1]
            t = np.minimum(g.k * down, t_slip)  # downward force on the object
            base[:, i, 1] -= down
            contact[:, i, 0] = state.pose[0] + nx * g.width / 2
            contact[:, i, 1] = y_edge[0 if on_left else 1] - down + t / g.k
            force[:, i, 0] = -nx * n_force
            force[:, i, 1] = -t
        return Segment("release", s, pose, base, contact, force, (grip.left + 1, grip.right + 1))

    def _open(self, state: State) -> Segment:
        """Move both bases straight out until the fibres leave their edges."""
        grip = state.grip
        assert grip is not None
        g, mu = self.g, self.scene.contact.friction
        out = grip.bending + g.gap
        s = path_samples(sample_count(out, 0.0, STEP, ANGLE_STEP))
        pose, base, contact, force = _at_rest(state, len(s))
        normal = g.law.force(np.maximum(grip.bending - s * out, 0.0))
        on = normal > 0
        for i, on_left in ((grip.left, True), (grip.right, False)):
            nx = self.outward(state.pose, on_left)[0]
            base[:, i, 0] += nx * s * out
            contact[:, i, 0] = np.where(on, state.pose[0] + nx * g.width / 2, np.nan)
            # friction stays at its slip limit while the fibre relaxes down the edge
            contact[:, i, 1] = np.where(
                on, self.slide_end - mu * (grip.bending - g.law.bending(normal)), np.nan)
            force[:, i, 0] = -nx * normal
            force[:, i, 1] = -mu * normal
        return Segment("release", s, pose, base, contact, force, (grip.left + 1, grip.right + 1))


def _at_rest(state: State, n: int) -> tuple[Array, Array, Array, Array]:
    """n samples of the state held still: pose, bases, no contacts, no forces."""
    return (np.repeat(state.pose[None], n, axis=0), np.repeat(state.base[None], n, axis=0),
            np.full((n, FINGER_COUNT, 2), np.nan), np.zeros((n, FINGER_COUNT, 2)))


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
        return GaitPlan(segs, pair, regrasps, p.steps, p.grasp_force,
                        firsts, min(p.support_gap(sg) for sg in segs), tuple(p.release_checks))
    raise PlanningError("support clearance", "", "no finger gait keeps the three supports "
                        "apart and the object off the substrate for this task")


def _gait_search(p: _Planner, first_turn: float, y: float = 0.0
                 ) -> tuple[tuple[int, int], list[Segment], list[Regrasp],
                            list[tuple[float, float]]] | None:
    """The first clear gait over the pick-up pairs: pick up at height y, the turns with their
    regrasps, then `p.tail`; the pair (numbered from 1), segments, regrasps and each turn's
    first grip, or None."""
    for left, right in gait.pickup_orders(p.layout, first_turn):
        picked = p.pick_up(left, right, y)
        if picked is None or not p.clear(picked[0]):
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
            if tail is None or not p.clear(tail):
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
        return GaitPlan(segs, pair, regrasps, [*p.steps, sign * tumble.TILT], p.grasp_force,
                        [*firsts, *tilt_first], min(p.support_gap(sg) for sg in segs),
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
        if picked is None or not q.clear(picked[0]):
            continue
        built = tumble.build(q, picked[1], sign)
        if built is None:
            continue
        more = tumble.unframed(picked[0] + built[0], round(held_turn / math.pi))
        return GaitPlan(a.segments + more, a.pickup, a.regrasps, [*a.steps, sign * tumble.TILT],
                        a.grasp_force, [*a.first_contacts, (y, y)],
                        min(a.support_gap, *(q.support_gap(sg) for sg in more)),
                        tuple(built[1]))
    return None
