"""Placing after an odd quarter turn by tumbling a square or rectangle over a corner
(DESIGN.md §5, the substrate as a third support).

The grip picks the object up low on its side edges, `CORNER_INSET` from the lower corners,
tilts it by `TILT` towards the corner it will tumble over and lowers it onto that corner
(`corner_down`). The free finger lands on the top edge `CORNER_INSET` from the far upper
corner (`corner_land`) and the gripping finger beside the pivot leaves (`corner_leave`): the
two fingers left push along the lines from their contacts to the pivot, so the corner's
reaction passes through it and no torque is left. Then the object turns on the pivot to
its new face (`tumble`) with the forces F sin psi and F cos psi (psi the tilt of the old
bottom face), whose sum is vertical up to the insets: s |cos 2 psi| / (L + s sin 2 psi) of
friction at the corner for a square of side L; each finger needs s / L, eq. (5), L the
length of its line to the pivot (on a W x H rectangle W for the side finger, H for the top
one), whatever psi. Near the end the top finger keeps `TOP_FLOOR` F (against stage noise),
which the corner's friction takes. It seats flat and the fingers retract. The gripped pair
never has to change, so no finger crosses another's support.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from microdex.mechanics.contact import corner_pull_off
from microdex.model import FINGER_COUNT
from microdex.planning.checks import Check
from microdex.planning.gait import third_finger
from microdex.planning.moves import ANGLE_STEP, STEP, Grip, State, held, turn
from microdex.planning.routing import approach, retreat, route
from microdex.planning.segments import Segment, path_samples, sample_count, to_world

if TYPE_CHECKING:
    from microdex.planning.planner import _Planner

Array = NDArray[np.float64]

CORNER_INSET = 20e-6  # m: contacts this far from the corners next to the pivot's lines
TILT = math.radians(20.0)  # the tilt at which the corner comes down
TOP_FLOOR = 0.1  # of F: the top finger keeps this much near the end, against stage noise
SEAT_TURN = math.radians(0.5)  # the bases turn this far past flat, so that the face seats


def _world(pose: Array, pts: Array) -> Array:
    return to_world(pose, pts)


def _dirs(pose: Array, vec: Array) -> Array:
    zero = pose.copy()
    zero[:, :2] = 0.0
    return to_world(zero, vec)


class Tumble:
    """Builds the tumble's segments on a planner (its geometry, routes and clearances) and
    the intended equilibrium checks of the states on the corner."""

    def __init__(self, p: _Planner, sign: int) -> None:
        self.p, self.sign = p, sign
        g = p.g
        self.a, self.b = g.width / 2, g.half_height  # half width (x), half height (y)
        self.inset = CORNER_INSET
        sg = float(sign)
        self.pivot = np.array([-sg * self.a, -self.b])  # object frame
        self.n = {"stay": np.array([sg, 0.0]), "leave": np.array([-sg, 0.0]),
                  "top": np.array([0.0, 1.0])}
        self.force_scale = p.task.rotation_force
        self.cone: list[float] = []  # corner |R_t| / (R_n + A_c) per sample on the corner
        self.normal: list[float] = []  # corner R_n
        self.finger_cone: list[float] = []  # fingers |T| / N on the corner

    def contact0(self, role: str, y0: float) -> Array:
        """Object-frame contact of a role at the start (the side contacts at height y0)."""
        a, sg = self.a, float(self.sign)
        if role == "top":
            return np.array([-sg * (a - self.inset), self.b])
        return np.array([self.n[role][0] * a, y0])

    def rolled(self, role: str, c0: Array, dth: Array) -> Array:
        """Contacts rolled by dth (n,): along the edge's CCW tangent by -R_d dth, eq. (6)."""
        n = self.n[role]
        t = np.array([-n[1], n[0]])
        return c0[None] - self.p.g.radius * dth[:, None] * t[None]

    def pose_on_pivot(self, pivot_w: Array, th: Array) -> Array:
        c, s = np.cos(th), np.sin(th)
        px, py = self.pivot
        pose = np.empty((len(th), 3))
        pose[:, 0] = pivot_w[0] - (c * px - s * py)
        pose[:, 1] = pivot_w[1] - (s * px + c * py)
        pose[:, 2] = th
        return pose

    def record(self, pose: Array, contact: Array, force: Array, roles: dict[int, str]
               ) -> None:
        """The intended corner reaction and the cones of the samples on the corner."""
        a_c = corner_pull_off(self.p.scene.substrate.adhesion, self.p.scene.body.thickness)
        touching = np.isfinite(contact[..., 0])
        f = np.where(touching[..., None], force, 0.0)
        r = -f.sum(axis=1)
        self.normal += list(r[:, 1])
        load = r[:, 1] + a_c
        self.cone += list(np.where(load > 0, np.abs(r[:, 0]) / np.maximum(load, 1e-30),
                                   np.inf))
        for i, role in roles.items():
            n_w = _dirs(pose, np.repeat(self.n[role][None], len(pose), 0))
            fn = -(force[:, i] * n_w).sum(axis=1)
            ft = np.abs(force[:, i, 0] * n_w[:, 1] - force[:, i, 1] * n_w[:, 0])
            on = touching[:, i] & (fn > 0)
            self.finger_cone += list(np.where(on, ft / np.maximum(fn, 1e-30), 0.0))

    def checks(self) -> list[Check]:
        mu, mu_s = self.p.scene.contact.friction, self.p.scene.substrate.friction
        a_c = corner_pull_off(self.p.scene.substrate.adhesion, self.p.scene.body.thickness)
        return [Check("corner friction cone", "(5)", float(max(self.cone, default=0.0)), mu_s),
                Check("corner normal force", "(14)", float(min(self.normal, default=0.0)),
                      -a_c, "N", False),
                Check("tumble friction cone", "(5)", float(max(self.finger_cone, default=0.0)),
                      mu)]


def _spring_bases(p: _Planner, tip: Array, force: Array) -> Array:
    """Bases that make the forces `force` (..., 2) at the tips: tip + bending along f."""
    mag = np.hypot(force[..., 0], force[..., 1])
    bend = p.g.law.bending(mag)
    ratio = np.divide(bend, mag, out=np.zeros_like(mag), where=mag > 0)
    return np.asarray(tip + ratio[..., None] * force)


def build(p: _Planner, state: State, sign: int) -> tuple[list[Segment], list[Check]] | None:
    """From the held, lifted state (grip low on its side edges, theta = 0 in the grip's
    frame): tilt, carry over the pivot's target, lower, land, leave, tumble, seat, retract.
    None when a piece is not clear of the supports or the substrate."""
    tb = Tumble(p, sign)
    g, rd = p.g, p.g.radius
    grip = state.grip
    assert grip is not None
    segs: list[Segment] = []
    seg, st = turn(g, state, sign * TILT)
    segs.append(seg)
    # the pivot's place: the object ends on its face at the task's target, its centre a
    # half height b beside the pivot
    x_end = p.scene.initial_pose.x + p.task.translation[0]
    pivot_w = np.array([x_end + sign * tb.b, g.level])
    th0 = float(st.pose[2])
    touch = tb.pose_on_pivot(pivot_w, np.array([th0]))[0]
    above = touch.copy()
    above[1] = st.pose[1]
    seg, st = held(g, "translate", st, above, grip.bending)
    segs.append(seg)
    seg, st = held(g, "corner_down", st, touch, grip.bending)
    segs.append(seg)
    tilted = st.grip
    assert tilted is not None
    stay, leave = (grip.right, grip.left) if sign > 0 else (grip.left, grip.right)
    top = third_finger(grip.left, grip.right)
    y_stay = tilted.y_right if sign > 0 else tilted.y_left
    y_leave = tilted.y_left if sign > 0 else tilted.y_right
    roles = {stay: "stay", leave: "leave", top: "top"}
    c_obj = {stay: tb.contact0("stay", y_stay), leave: tb.contact0("leave", y_leave),
             top: tb.contact0("top", 0.0)}
    pose = st.pose[None]
    n_top = _dirs(pose, tb.n["top"][None][None])[0, 0]
    tip_top = _world(pose, (c_obj[top] + rd * tb.n["top"])[None][None])[0, 0]
    r = approach(p.space, "corner_land", st, {top: (tip_top + g.gap * n_top, n_top)})
    if r is None:
        return None
    segs += r[0]
    st = r[1]
    f_tumble = _tumble_forces(p, tb, pivot_w, c_obj, {stay: "stay", top: "top"},
                              np.array([th0]), th0)
    hold = st.hold
    assert hold is not None
    grip_force = {i: hold[2][i].copy() for i in (stay, leave)}
    end_land = {stay: grip_force[stay] + f_tumble[stay][0], leave: grip_force[leave],
                top: f_tumble[top][0]}
    loaded, st = _load(p, tb, "corner_land", st, c_obj, roles, end_land, lead=top)
    segs += loaded
    n_leave = _dirs(pose, tb.n["leave"][None][None])[0, 0]
    end_leave = {stay: f_tumble[stay][0], top: f_tumble[top][0], leave: np.zeros(2)}
    left, st = _load(p, tb, "corner_leave", st, c_obj, roles, end_leave, lead=leave,
                     detaching=True)
    segs += left
    # the instant it lets go, the leaving fibre pulls with its pull-off (the paper's worst
    # case): the corner must still hold the other two
    pull = np.zeros((1, FINGER_COUNT, 2))
    pull[0, stay], pull[0, top] = f_tumble[stay][0], f_tumble[top][0]
    pull[0, leave] = p.scene.contact.finger_pull_off * n_leave
    tb.record(pose, np.zeros((1, FINGER_COUNT, 2)), pull, {})
    away = _away(p, tb, leave, pivot_w)
    # the two fingers on the corner hold still while the third goes (moves.free_path keeps
    # the rows of the grip's fingers from the state's hold)
    holding = State(st.pose, st.base, Grip(stay, top, 0.0, 0.0, 0.0), st.hold)
    r = route(p.space, "corner_leave", holding, leave, away, n_leave, arriving=False)
    if r is None:
        return None
    segs += r[0]
    st = r[1]
    seg, st = _tumble(p, tb, st, pivot_w, c_obj, {stay: "stay", top: "top"}, th0)
    segs.append(seg)
    seg, st = _seat(p, tb, st, pivot_w, c_obj, {stay: "stay", top: "top"}, th0)
    segs.append(seg)
    if not p.space.clear(segs):
        return None
    normals = {i: _dirs(st.pose[None], tb.n[roles[i]][None][None])[0, 0] for i in (stay, top)}
    seg, st = _open(p, st, normals)
    segs.append(seg)
    back = retreat(p.space, "retract", st, normals)
    if back is None or not p.space.clear(back[0]):
        return None
    return segs + back[0], tb.checks()


def _open(p: _Planner, st: State, normals: dict[int, Array]) -> tuple[Segment, State]:
    """The fingers on the resting square move straight out along their edge normals until
    they are `gap` off: the forces relax with the bending."""
    assert st.hold is not None
    g = p.g
    bend = {i: float(g.law.bending(float(np.hypot(*st.hold[2][i])))) for i in normals}
    out = max(bend[i] + g.gap for i in normals)
    s = path_samples(sample_count(out, 0.0, STEP, ANGLE_STEP))
    n = len(s)
    pose = np.repeat(st.pose[None], n, axis=0)
    base = np.repeat(st.base[None], n, axis=0)
    contact = np.full((n, FINGER_COUNT, 2), np.nan)
    force = np.zeros((n, FINGER_COUNT, 2))
    for i, nw in normals.items():
        d = s * (bend[i] + g.gap)
        base[:, i] += d[:, None] * nw[None]
        left = bend[i] - d  # remaining bending along the force
        f0 = st.hold[2][i]
        on = left > 0
        mag = np.where(on, g.law.force(np.maximum(left, 0.0)), 0.0)
        force[:, i] = mag[:, None] * (f0 / max(float(np.hypot(*f0)), 1e-30))[None]
        contact[:, i] = np.where(on[:, None], st.hold[1][i][None], np.nan)
    touching = tuple(sorted(i + 1 for i in normals))
    seg = Segment("retract", s, pose, base, contact, force, touching)
    return seg, State(st.pose, base[-1].copy(), None)


def _tumble_forces(p: _Planner, tb: Tumble, pivot_w: Array, c_obj: dict[int, Array],
                   roles: dict[int, str], th: Array, th0: float) -> dict[int, Array]:
    """Forces of the two fingers on the corner at angles th: along the lines from their
    (rolled) contacts to the pivot, F sin psi (stay) and F max(cos psi, `TOP_FLOOR`) (top),
    psi = |theta|: near the end the corner's friction takes the floor's push."""
    pose = tb.pose_on_pivot(pivot_w, th)
    psi = np.abs(th)
    out = {}
    for i, role in roles.items():
        cw = _world(pose, tb.rolled(role, c_obj[i], th - th0)[:, None])[:, 0]
        u = pivot_w[None] - cw
        u /= np.hypot(u[:, 0], u[:, 1])[:, None]
        mag = tb.force_scale * (np.sin(psi) if role == "stay" else
                                np.maximum(np.cos(psi), TOP_FLOOR))
        out[i] = mag[:, None] * u
    return out


def _load(p: _Planner, tb: Tumble, phase: str, st: State, c_obj: dict[int, Array],
          roles: dict[int, str], end: dict[int, Array], lead: int,
          detaching: bool = False) -> tuple[list[Segment], State]:
    """Forces change linearly to `end` at the fixed pose on the corner: a combination of two
    equilibria, so each sample is one. `lead` first comes from `gap` off onto its edge at
    zero force (it lands), or, `detaching`, ends at zero force and then goes `gap` off."""
    g, rd = p.g, p.g.radius
    pose1 = st.pose[None]
    tips = {i: _world(pose1, (c_obj[i] + rd * tb.n[roles[i]])[None][None])[0, 0] for i in end}
    n_lead = _dirs(pose1, tb.n[roles[lead]][None][None])[0, 0]
    hold = st.hold
    assert hold is not None
    segs: list[Segment] = []
    base0 = st.base.copy()
    if not detaching:  # touch: the lead's base from `gap` off to its tip
        touch = _free(p, phase, st, {lead: tips[lead]})
        segs.append(touch)
        base0 = touch.base[-1].copy()
    start = {i: (np.zeros(2) if i == lead and not detaching else hold[2][i]) for i in end}
    move = max(float(np.hypot(*(end[i] - start[i]))) / g.k for i in end)
    s = path_samples(sample_count(move, 0.0, STEP, ANGLE_STEP))
    n = len(s)
    pose = np.repeat(st.pose[None], n, axis=0)
    base = np.repeat(base0[None], n, axis=0)
    contact = np.full((n, FINGER_COUNT, 2), np.nan)
    force = np.zeros((n, FINGER_COUNT, 2))
    for i in end:
        f = start[i][None] + s[:, None] * (end[i] - start[i])[None]
        base[:, i] = _spring_bases(p, tips[i][None], f)
        contact[:, i] = _world(pose1, c_obj[i][None][None])[0, 0][None]
        force[:, i] = f
    if detaching:
        contact[-1, lead] = np.nan
    tb.record(pose, contact, force, {i: roles[i] for i in end})
    fingers = tuple(sorted(i + 1 for i in end))
    segs.append(Segment(phase, s, pose, base, contact, force, fingers,
                        (lead + 1,) if detaching else ()))
    last = State(st.pose, base[-1].copy(), st.grip, (base[-1], contact[-1], force[-1]))
    if detaching:  # off: `gap` out along its normal
        off = _free(p, phase, last, {lead: tips[lead] + g.gap * n_lead})
        segs.append(off)
        last = State(st.pose, off.base[-1].copy(), st.grip, (off.base[-1], contact[-1],
                                                             force[-1]))
    return segs, last


def _free(p: _Planner, phase: str, st: State, targets: dict[int, Array]) -> Segment:
    """Free fingers move straight to `targets`; the others keep the state's hold."""
    assert st.hold is not None
    move = max(float(np.hypot(*(t - st.base[i]))) for i, t in targets.items())
    s = path_samples(sample_count(move, 0.0, STEP, ANGLE_STEP))
    n = len(s)
    pose = np.repeat(st.pose[None], n, axis=0)
    base = np.repeat(st.base[None], n, axis=0)
    contact = np.repeat(st.hold[1][None], n, axis=0)
    force = np.repeat(st.hold[2][None], n, axis=0)
    for i, t in targets.items():
        base[:, i] = st.base[i][None] + s[:, None] * (t - st.base[i])[None]
        contact[:, i], force[:, i] = np.nan, 0.0
    touching = tuple(sorted(int(i) + 1 for i in np.flatnonzero(np.isfinite(contact[0, :, 0]))))
    return Segment(phase, s, pose, base, contact, force, touching)


def _away(p: _Planner, tb: Tumble, finger: int, pivot_w: Array) -> Array:
    """Where the finger that left waits: along its support direction from the square's
    final place, beyond where the others go straight out from it on their way to their
    parks (`_Planner.straight_out`), above the substrate."""
    centre = pivot_w + np.array([-tb.sign * tb.b, tb.a])
    phi = p.layout.support_directions[finger]
    far = p.space.park_radius + p.g.width + p.layout.park_distance
    q = centre + far * np.array([math.cos(phi), math.sin(phi)])
    q[1] = max(q[1], p.g.level + p.g.radius + p.layout.clearance)
    return np.asarray(q)


def _tumble(p: _Planner, tb: Tumble, st: State, pivot_w: Array, c_obj: dict[int, Array],
            roles: dict[int, str], th0: float) -> tuple[Segment, State]:
    """Turn on the pivot from th0 to the face (+-90°), then press `PRESS` past flat."""
    rd = p.g.radius
    th1 = tb.sign * math.pi / 2
    arc = 2 * math.hypot(tb.a, tb.b) * abs(th1 - th0)  # the far corner's path
    s = path_samples(sample_count(arc, th1 - th0, STEP, ANGLE_STEP))
    th = th0 + s * (th1 - th0)
    pose = tb.pose_on_pivot(pivot_w, th)
    forces = _tumble_forces(p, tb, pivot_w, c_obj, roles, th, th0)
    n = len(s)
    base = np.repeat(st.base[None], n, axis=0)
    contact = np.full((n, FINGER_COUNT, 2), np.nan)
    force = np.zeros((n, FINGER_COUNT, 2))
    for i, role in roles.items():
        c_rolled = tb.rolled(role, c_obj[i], th - th0)
        n_w = _dirs(pose, np.repeat(tb.n[role][None], n, 0))
        cw = _world(pose, c_rolled[:, None])[:, 0]
        contact[:, i] = cw
        force[:, i] = forces[i]
        base[:, i] = _spring_bases(p, cw + rd * n_w, forces[i])
    tb.record(pose, contact, force, roles)
    seg = Segment("tumble", s, pose, base, contact, force, tuple(sorted(i + 1 for i in roles)))
    return seg, State(pose[-1].copy(), base[-1].copy(), None, (base[-1], contact[-1], force[-1]))


def _seat(p: _Planner, tb: Tumble, st: State, pivot_w: Array, c_obj: dict[int, Array],
          roles: dict[int, str], th0: float) -> tuple[Segment, State]:
    """The bases go on turning by `SEAT_TURN` past flat, the forces kept at their final
    values: the object, flat on its new face, stays (the simulator seats it)."""
    rd = p.g.radius
    th1 = tb.sign * math.pi / 2
    s = path_samples(sample_count(2 * math.hypot(tb.a, tb.b) * SEAT_TURN, SEAT_TURN, STEP,
                                  ANGLE_STEP))
    n = len(s)
    th = th1 + tb.sign * SEAT_TURN * s
    past = tb.pose_on_pivot(pivot_w, th)
    pose = np.repeat(tb.pose_on_pivot(pivot_w, np.array([th1]))[:1], n, axis=0)
    final = _tumble_forces(p, tb, pivot_w, c_obj, roles, np.array([th1]), th0)
    base = np.repeat(st.base[None], n, axis=0)
    assert st.hold is not None
    contact = np.repeat(st.hold[1][None], n, axis=0)
    force = np.repeat(st.hold[2][None], n, axis=0)
    for i, role in roles.items():
        c_rolled = tb.rolled(role, c_obj[i], th - th0)
        n_w = _dirs(past, np.repeat(tb.n[role][None], n, 0))
        tip = _world(past, c_rolled[:, None])[:, 0] + rd * n_w
        base[:, i] = _spring_bases(p, tip, np.repeat(final[i], n, axis=0))
    seg = Segment("tumble", s, pose, base, contact, force, tuple(sorted(i + 1 for i in roles)))
    return seg, State(pose[-1].copy(), base[-1].copy(), None, (base[-1], contact[-1], force[-1]))


def grip_height(p: _Planner) -> float:
    """The pick-up contacts' height on the side edges: `CORNER_INSET` above the lower
    corners (object frame)."""
    return -p.g.half_height + CORNER_INSET


def reframed(state: State, half_turns: int) -> State:
    """The same state in the grip's frame turned back by `half_turns` * 180° (a square or
    rectangle is the same after a half turn): the edge that is on the left in the work
    frame becomes the grip's left edge, so the tumble's geometry reads its pivot at the lower
    corner."""
    grip = state.grip
    assert grip is not None
    pose = state.pose - np.array([0.0, 0.0, half_turns * math.pi])
    if half_turns % 2:
        grip = replace(grip, left=grip.right, right=grip.left, y_left=-grip.y_right,
                       y_right=-grip.y_left)
    return State(pose, state.base, grip, state.hold)


def unframed(segs: list[Segment], half_turns: int) -> list[Segment]:
    """Segments planned in the `reframed` frame with the object's true angle."""
    if not half_turns:
        return segs
    out = []
    for seg in segs:
        pose = seg.pose.copy()
        pose[:, 2] += half_turns * math.pi
        out.append(replace(seg, pose=pose))
    return out
