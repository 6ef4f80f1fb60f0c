"""The planner's moves: each turns an intended state into a Segment and the next state."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from microdex.errors import PlanningError
from microdex.mechanics import outward_normals, stiffness
from microdex.mechanics.fibre import FibreLaw, scene_fibre_law
from microdex.model import FINGER_COUNT, Scene
from microdex.planning.grasp import grasp_direction, rolled_contacts, spring_equilibrium
from microdex.planning.segments import (
    Segment,
    path_samples,
    sample_count,
    to_world,
    turned,
)

Array = NDArray[np.float64]

STEP = 4e-6  # largest base move between two samples
ANGLE_STEP = math.radians(2.0)  # largest object turn between two samples


@dataclass(frozen=True)
class Grip:
    """Two fingers (indices 0-2) on the object's left (x = -W/2) and right (x = +W/2) edges."""

    left: int
    right: int
    y_left: float
    y_right: float
    bending: float

    def bent(self, bending: float) -> Grip:
        """The same grip at another bending (a constructor call: `replace` is slower)."""
        return Grip(self.left, self.right, self.y_left, self.y_right, bending)


@dataclass(frozen=True)
class State:
    """The planner's intended state between moves.

    `hold`, when known, is the grip at rest at this pose: bases, contacts and forces of
    every finger (each (3, 2)), of which the gripping fingers' rows count.
    """

    pose: Array  # (3,)
    base: Array  # (3, 2)
    grip: Grip | None
    hold: tuple[Array, Array, Array] | None = None


def ending_state(pose: Array, base: Array, contact: Array, force: Array,
                 grip: Grip | None) -> State:
    """The state at the last sample of a move that ends with the grip at rest."""
    return State(pose, base[-1].copy(), grip, (base[-1], contact[-1], force[-1]))


@dataclass(frozen=True)
class Geometry:
    """Constants of one scene used by every move."""

    width: float  # W, distance between the grasped edges
    half_height: float  # half the length of the grasped edges
    radius: float
    k: float
    gap: float
    level: float
    vertices: Array
    normals: Array  # (k, 2) outward edge normals, object frame
    offsets: Array  # (k,) each edge's distance from the centre along its normal
    law: FibreLaw  # the fibre's force law: bending <-> force (k is its small-load stiffness)

    @classmethod
    def of(cls, scene: Scene) -> Geometry:
        """The geometry of `scene` (kept for the last scene's parts it is made of: one plan
        asks for it thrice, of two scenes with other tasks; scenes are immutable)."""
        parts = _geometry_parts(scene)
        for known, g in _last_geometry:
            if all(a is b for a, b in zip(known, parts, strict=True)):
                return g
        g = cls._of(scene)
        _last_geometry[:] = [(parts, g)]
        return g

    @classmethod
    def _of(cls, scene: Scene) -> Geometry:
        b = scene.body
        normals = outward_normals(b.points)
        offsets = np.einsum("kj,kj->k", b.points, normals)
        if b.shape in ("square", "rectangle"):
            width, half = float(b.edge_lengths[0]), float(b.edge_lengths[1]) / 2
        else:
            width, half = _grip_frame(b.points, normals, offsets)
        return cls(width=width, half_height=half,
                   radius=scene.finger.radius, k=stiffness(scene.finger),
                   gap=scene.station.clearance, level=scene.substrate.level, vertices=b.points,
                   normals=normals, offsets=offsets, law=scene_fibre_law(scene))

    def spring_force(self, bending: Array) -> Array:
        """Force vectors (..., 2) of bending vectors (..., 2) under the fibre law."""
        mag = np.hypot(bending[..., 0], bending[..., 1])
        ratio = np.divide(self.law.force(mag), mag, out=np.full_like(mag, self.k),
                          where=mag > 0)
        return np.asarray(ratio[..., None] * bending)


_last_geometry: list[tuple[tuple[object, ...], Geometry]] = []  # Geometry.of's last parts, geometry


def _geometry_parts(scene: Scene) -> tuple[object, ...]:
    """The parts of a scene its Geometry is made of (`Geometry._of`)."""
    return scene.body, scene.finger, scene.station, scene.substrate, scene.model


def _grip_frame(points: Array, normals: Array, offsets: Array) -> tuple[float, float]:
    """A polygon in its grip frame (planning/polygon.py): the distance between its edges of
    normals +x and -x, and the half length of their common stretch about the centroid."""
    right = np.flatnonzero(np.abs(normals[:, 0] - 1) < 1e-9)
    left = np.flatnonzero(np.abs(normals[:, 0] + 1) < 1e-9)
    if len(right) != 1 or len(left) != 1:
        raise PlanningError("grip pair", "", "the polygon has no pair of parallel edges "
                            "facing +x and -x in its grip frame")
    r, lf = int(right[0]), int(left[0])
    if abs(offsets[r] - offsets[lf]) > 1e-6 * (offsets[r] + offsets[lf]):
        raise PlanningError("grip pair", "", f"edges {r} and {lf} are {offsets[r] * 1e6:.4g} µm "
                            f"and {offsets[lf] * 1e6:.4g} µm from the centroid: the grasp "
                            "(10a)/(10b) is planned with the centroid midway")
    n = len(points)
    ys = [points[[e, (e + 1) % n], 1] for e in (r, lf)]
    low, high = max(y.min() for y in ys), min(y.max() for y in ys)
    half = float(min(-low, high))
    if not half > 0:
        raise PlanningError("grip pair", "", f"edges {r} and {lf} share no stretch level with "
                            "the centroid")
    return float(offsets[r] + offsets[lf]), half


_NO_CONTACT = np.full((1, FINGER_COUNT, 2), np.nan)  # one sample of every finger free


def _free(n: int) -> tuple[Array, Array]:
    """Contacts and forces of n samples with every finger free: NaN and zero."""
    return _NO_CONTACT.repeat(n, axis=0), np.zeros((n, FINGER_COUNT, 2))


def state_arrays(n: int, state: State) -> tuple[Array, Array, Array]:
    """n samples of the state's bases, no contact and no force (to be filled by a move)."""
    return state.base[None].repeat(n, axis=0), *_free(n)


def grasp_samples(g: Geometry, pose: Array, grip: Grip, y_left: Array | float,
                  y_right: Array | float, bending: Array, base: Array, contact: Array,
                  force: Array) -> None:
    """Write the two gripping fingers' bases (10a)/(10b) via (11), contacts and forces in place.

    The contacts' y are per sample or, when the contacts stay, one float each. A negative
    bending means the fibre is short of its edge by that much: no contact.
    """
    u = grasp_direction(g.width, y_left, y_right)
    eu = bending[:, None] * u  # the bending along C1C2, (10a)/(10b) (grasp.two_finger_bases)
    pts = np.empty((len(pose), 4, 2))
    pts[:, 0, 0] = -g.width / 2 - g.radius + eu[:, 0]
    pts[:, 0, 1] = y_left + eu[:, 1]
    pts[:, 1, 0] = g.width / 2 + g.radius - eu[:, 0]
    pts[:, 1, 1] = y_right - eu[:, 1]
    pts[:, 2, 0], pts[:, 2, 1] = -g.width / 2, y_left
    pts[:, 3, 0], pts[:, 3, 1] = g.width / 2, y_right
    c, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    world = turned(c[:, None], sn[:, None], pose[:, 0, None], pose[:, 1, None], pts)
    base[:, grip.left], base[:, grip.right] = world[:, 0], world[:, 1]
    contact[:, grip.left], contact[:, grip.right] = world[:, 2], world[:, 3]
    off = bending < 0
    if off.any():  # short of its edge: no contact
        contact[off, grip.left] = contact[off, grip.right] = np.nan
    f = turned(c, sn, 0.0, 0.0, g.law.force(np.maximum(bending, 0.0))[:, None] * u)
    force[:, grip.left] = f
    force[:, grip.right] = -f


def held(g: Geometry, phase: str, state: State, pose_end: Array, bending_end: float,
         carry_idle: bool = False) -> tuple[Segment, State]:
    """Move (translate) the held object from the state's pose to `pose_end` (same angle),
    changing the grip's bending linearly; idle fingers follow when `carry_idle`."""
    grip = state.grip
    assert grip is not None
    move = float(np.hypot(*(pose_end[:2] - state.pose[:2])))
    db = abs(bending_end - grip.bending)
    s = path_samples(sample_count(move + db, 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None] + s[:, None] * (pose_end - state.pose)[None]
    base, contact, force = state_arrays(len(s), state)
    if carry_idle:
        idle = [i for i in range(FINGER_COUNT) if i not in (grip.left, grip.right)]
        base[:, idle] += (pose[:, None, :2] - state.pose[None, None, :2])
    bending = grip.bending + s * (bending_end - grip.bending)
    grasp_samples(g, pose, grip, grip.y_left, grip.y_right, bending, base, contact, force)
    seg = Segment(phase, s, pose, base, contact, force, touching_fingers(contact))
    return seg, ending_state(pose_end.copy(), base, contact, force,
                        grip.bent(bending_end))


def squeeze(g: Geometry, phase: str, state: State, grip: Grip, bending_from: float,
            bending_to: float) -> tuple[Segment, State]:
    """Close (or open) a two-finger grasp along its force line at a fixed object pose."""
    s = path_samples(sample_count(abs(bending_to - bending_from), 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = state_arrays(len(s), state)
    bending = bending_from + s * (bending_to - bending_from)
    grasp_samples(g, pose, grip, grip.y_left, grip.y_right, bending, base, contact, force)
    seg = Segment(phase, s, pose, base, contact, force, touching_fingers(contact))
    new_grip = grip.bent(bending_to) if bending_to >= 0 else None
    return seg, ending_state(state.pose.copy(), base, contact, force, new_grip)


def turn(g: Geometry, state: State, dtheta: float, samples: int = 0) -> tuple[Segment, State]:
    """Rotate the held object by dtheta about its centre, both fibres rolling, (6), (10), (11),
    in at least `samples` samples."""
    grip = state.grip
    assert grip is not None
    arc = (g.width / 2 + g.radius) * abs(dtheta)
    s = path_samples(max(sample_count(arc, dtheta, STEP, ANGLE_STEP), samples))
    pose = state.pose[None].repeat(len(s), axis=0)
    pose[:, 2] += s * dtheta
    yl, yr = rolled_contacts(grip.y_left, grip.y_right, g.radius, s * dtheta)
    base, contact, force = state_arrays(len(s), state)
    grasp_samples(g, pose, grip, yl, yr, np.full_like(s, grip.bending), base, contact, force)
    seg = Segment("rotate", s, pose, base, contact, force, touching_fingers(contact))
    new_grip = Grip(grip.left, grip.right, float(yl[-1]), float(yr[-1]), grip.bending)
    return seg, ending_state(pose[-1].copy(), base, contact, force, new_grip)


_GRIPPED = {(a, b): np.array([[i in (a, b)] for i in range(FINGER_COUNT)])
            for a in range(FINGER_COUNT) for b in range(FINGER_COUNT) if a != b}
"""Whether each finger (rows, (3, 1)) is one of a grip's (left, right) pair."""


def _held_row(g: Geometry, state: State, base: Array) -> tuple[Array, Array, Array]:
    """The bases `base` (3, 2), contacts and forces (3, 2 each) with the state's grip held at
    rest (computed once, the object at rest): its fingers' rows from `state.hold` or, when
    not known, `_rest_hold`; the other fingers free."""
    gr = state.grip
    if gr is None:
        return base, _NO_CONTACT[0], np.zeros((FINGER_COUNT, 2))
    hold = _rest_hold(g, state.pose, gr) if state.hold is None else state.hold
    on = _GRIPPED[gr.left, gr.right]
    return np.where(on, hold[0], base), np.where(on, hold[1], np.nan), np.where(on, hold[2], 0.0)


def _rest_hold(g: Geometry, pose: Array, grip: Grip) -> tuple[Array, Array, Array]:
    """The bases, contacts and forces (3, 2 each; the gripping fingers' rows count) of a grip
    at rest at `pose`: `grasp_samples` of that one sample."""
    base = np.zeros((1, FINGER_COUNT, 2))
    contact, force = _free(1)
    grasp_samples(g, pose[None], grip, grip.y_left, grip.y_right, np.array([grip.bending]),
                  base, contact, force)
    return base[0], contact[0], force[0]


def _held(g: Geometry, state: State, n: int) -> tuple[Array, Array, Array]:
    """n samples of the state's bases, contacts and forces with its grip held at rest as
    `_held_row` holds it."""
    base, contact, force = _held_row(g, state, state.base)
    return base[None].repeat(n, axis=0), contact[None].repeat(n, axis=0), \
        force[None].repeat(n, axis=0)


def arrival(g: Geometry, state: State, targets: dict[int, Array]) -> State:
    """The state in which free moves of idle fingers (index -> base target) end: every route
    (routing.route) ends with a straight leg to its goal, whose last sample is the goal
    exactly (`free_path`), the gripping fingers held as `_held_row` holds them."""
    base = state.base.copy()
    for i, t in targets.items():
        base[i] = t
    return State(state.pose, _held_row(g, state, base)[0], state.grip)


def free_move(g: Geometry, phase: str, state: State, targets: dict[int, Array]
              ) -> tuple[Segment, State]:
    """Move idle fingers (index -> base target) in straight lines; the held object stays."""
    move = max(float(np.hypot(*(t - state.base[i]))) for i, t in targets.items())
    s = path_samples(sample_count(move, 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = _held(g, state, len(s))
    for i, t in targets.items():
        base[:, i] = state.base[i][None] + s[:, None] * (t - state.base[i])[None]
    seg = Segment(phase, s, pose, base, contact, force, touching_fingers(contact))
    return seg, ending_state(state.pose.copy(), base, contact, force, state.grip)


def free_path(g: Geometry, phase: str, state: State, finger: int, waypoints: Array
              ) -> tuple[Segment, State]:
    """Move one idle finger along a polyline (m, 2) at a minimum-jerk pace over its length."""
    start = state.base[finger]
    if len(waypoints) == 1:  # one leg
        step = waypoints[0] - start
        total = float(np.hypot(step[0], step[1]))
    else:
        pts = np.concatenate((start[None], waypoints))
        steps = pts[1:] - pts[:-1]
        lengths = np.hypot(steps[:, 0], steps[:, 1])
        total = float(lengths.sum())
    s = path_samples(sample_count(total, 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = _held(g, state, len(s))  # the contacts: the same at every sample
    if total > 0 and len(waypoints) == 1:  # np.interp's line, its ends exact
        line = base[:, finger]
        np.multiply(s[:, None], step, out=line)
        line += start
        line[0], line[-1] = start, waypoints[0]
    elif total > 0:
        at = np.concatenate(([0.0], np.cumsum(lengths))) / total
        base[:, finger, 0] = np.interp(s, at, pts[:, 0])
        base[:, finger, 1] = np.interp(s, at, pts[:, 1])
    seg = Segment(phase, s, pose, base, contact, force, touching_fingers(contact[:1]))
    return seg, ending_state(state.pose.copy(), base, contact, force, state.grip)


def lift(g: Geometry, state: State, height: float, pull_off: float,
         bending_end: float | None = None) -> tuple[list[Segment], State]:
    """Raise the bases by `height`: first the fibres bend along y until their tangential
    forces reach the pull-off (half each, (2)) and the object detaches, then it follows,
    the grip's bending changing linearly to `bending_end` if given."""
    grip = state.grip
    assert grip is not None
    detach = detach_bending(g, grip.bending, pull_off, height)
    s = path_samples(sample_count(detach, 0.0, STEP, ANGLE_STEP))
    pose = state.pose[None].repeat(len(s), axis=0)
    base, contact, force = state_arrays(len(s), state)
    grasp_samples(g, pose, grip, grip.y_left, grip.y_right, np.full_like(s, grip.bending), base,
                  contact, force)
    for i in (grip.left, grip.right):  # each fibre's bending: its squeeze plus the lift's
        bend = force[:, i] / max(float(g.law.force(grip.bending)), 1e-30) * grip.bending
        bend[:, 1] += s * detach
        force[:, i] = g.spring_force(bend)
        base[:, i, 1] += s * detach
    pull = Segment("lift", s, pose, base, contact, force, touching_fingers(contact))
    follow, end = detached(g, state, base[-1], detach, height,
                           grip.bending if bending_end is None else bending_end)
    return [pull, follow], end


def detach_bending(g: Geometry, bending: float, pull_off: float, height: float) -> float:
    """The y bending of a fibre squeezed by `bending` whose force along y is half the
    pull-off (2), (14); refused when the lift's `height` does not exceed it."""
    detach = pull_off / (2 * g.k)
    for _ in range(8):  # the y bending whose force (on the squeezed fibre) is half the pull-off
        total = math.hypot(bending, detach)
        detach = pull_off / 2 * total / float(g.law.force(total))
    if detach >= height:
        raise PlanningError("lift", "(2)", f"lift height {height * 1e6:.4g} µm is below the "
                            f"{detach * 1e6:.4g} µm of bending that detaches the object")
    return detach


def detached(g: Geometry, state: State, base: Array, detach: float, height: float,
             bending_end: float) -> tuple[Segment, State]:
    """After the pull-off from `state` (the object at rest, the bases now at `base`, bent
    by `detach` along y): the springs relax, the object sits at the bases' height and
    follows them up to `height` above its rest, the grip's bending changing linearly to
    `bending_end`."""
    grip = state.grip
    assert grip is not None
    up = state.pose.copy()
    up[1] += detach
    moved = State(up, base.copy(), grip)
    return held(g, "lift", moved, state.pose + np.array([0.0, height, 0.0]), bending_end)


def linear_bases(state: State, base_end: dict[int, Array]) -> tuple[Array, Array]:
    """Path parameters (n,) and bases (n, 3, 2) of some bases (index -> end) moved in
    straight lines at a minimum-jerk pace, the others still."""
    move = max(float(np.hypot(*(b - state.base[i]))) for i, b in base_end.items())
    s = path_samples(sample_count(move, 0.0, STEP, ANGLE_STEP))
    base = state.base[None].repeat(len(s), axis=0)
    for i, b in base_end.items():
        base[:, i] = state.base[i][None] + s[:, None] * (b - state.base[i])[None]
    return s, base


def compliant(g: Geometry, phase: str, state: State, ref_contacts: dict[int, tuple[int, float]],
              bases: tuple[Array, Array], lead: int, detaching: bool,
              leaving: int | None = None) -> Segment:
    """Move some bases linearly (`bases`: `linear_bases` from the state) while up to three
    fibres stick: the object's small motion and the forces follow from the springs'
    equilibrium, eq. (20).

    `ref_contacts` maps finger index -> (side -1 left / +1 right, contact y, object frame);
    finger `lead` is in contact only while its bending along the edge normal is positive;
    when `detaching`, it is being pulled off (its pull-off then holds it, the paper's
    worst case for the finger to detach). With `leaving` (a simultaneous hand-over,
    `hand_over_modes`) the lead lands while finger `leaving` is pulled off, each contact
    judged at the equilibrium itself; `detaching` then names `leaving`.
    """
    if leaving is not None:
        ref_contacts, on_modes = hand_over_modes(g, state, ref_contacts, bases, lead, leaving)
        return _compliant(g, phase, state, ref_contacts, bases, lead, on_modes,
                          (leaving + 1,) if detaching else ())
    return _compliant(g, phase, state, ref_contacts, bases, lead, None,
                      (lead + 1,) if detaching else ())


def _compliant(g: Geometry, phase: str, state: State, ref_contacts: dict[int, tuple[int, float]],
               bases: tuple[Array, Array], lead: int, on_modes: NDArray[np.bool_] | None,
               detaching: tuple[int, ...]) -> Segment:
    """`compliant` with the fingers in contact at each sample given (`on_modes`, (n, k) in
    the fingers' order) or, when None, the lead judged by its base against its tip at rest."""
    springs, marks = _springs(g, state, ref_contacts, bases, lead, on_modes)
    return _settled(g, phase, ref_contacts, [springs], marks, [detaching])[0]


def compliant_moves(g: Geometry, phase: str, ref_contacts: dict[int, tuple[int, float]],
                    moves: list[tuple[State, tuple[Array, Array], int, bool]]) -> list[Segment]:
    """`compliant` of several moves (state, bases, lead, detaching) of the same fibres on the
    same contacts (a hand-over's landing and unloading): the equilibria (20), contacts and
    forces of all their samples in one pass, the same numbers as one move at a time."""
    parts = [_springs(g, state, ref_contacts, bases, lead, None)
             for state, bases, lead, _ in moves]
    return _settled(g, phase, ref_contacts, [sp for sp, _ in parts], parts[0][1],
                    [(lead + 1,) if detaching else () for _, _, lead, detaching in moves])


@dataclass(frozen=True)
class _Springs:
    """One compliant move before its equilibrium: its path parameters and bases, the
    sticking fibres' bases (n, k, 2), their tips and contacts at rest (1, k, 2), the fibres
    in contact at each sample (n, k; None: all) and the state it starts from."""

    s: Array
    base: Array
    held: Array
    tips: Array
    contacts: Array
    on: NDArray[np.bool_] | None
    state: State


def _springs(g: Geometry, state: State, ref_contacts: dict[int, tuple[int, float]],
             bases: tuple[Array, Array], lead: int, on_modes: NDArray[np.bool_] | None
             ) -> tuple[_Springs, Array]:
    """A move's springs (`_Springs`) and the fibres' marks (`_rest_marks`); without
    `on_modes`, the lead fibre touches once its base is pushed past its tip's contact
    position, in along its edge's outward normal (side cos, side sin)."""
    s, base = bases
    fingers = sorted(ref_contacts)
    k = len(fingers)
    sides, marks, tips0, c0, (c, sn) = _rest_marks(g, state, ref_contacts)
    on = on_modes
    if on is None:
        li = fingers.index(lead)
        ahead = base[:, lead] - tips0[:, li]
        lead_on = ahead[:, 0] * (sides[li] * c) + ahead[:, 1] * (sides[li] * sn) < 0
        if not lead_on.all():
            on = np.ones((len(s), k), dtype=bool)
            on[:, li] = lead_on
    held = base if k == FINGER_COUNT else base[:, fingers]
    return _Springs(s, base, held, tips0, c0, on, state), marks


def _settled(g: Geometry, phase: str, ref_contacts: dict[int, tuple[int, float]],
             moves: list[_Springs], marks: Array, detaching: list[tuple[int, ...]]
             ) -> list[Segment]:
    """The segments of moves' springs at their equilibria (20), all samples at once: each
    sample's equilibrium, contacts and forces depend on that sample alone."""
    fingers = sorted(ref_contacts)
    k = len(fingers)
    every = k == FINGER_COUNT  # all three stick: the segment's arrays are theirs alone
    if len(moves) == 1:
        (m,) = moves
        held, tips, contacts, centre, on = m.held, m.tips, m.contacts, m.state.pose[None, :2], m.on
        rest = m.state.pose[None].repeat(len(m.s), axis=0)
    else:  # each move's rest values at each of its samples
        sizes = [len(m.s) for m in moves]
        held = np.concatenate([m.held for m in moves])
        tips, contacts, centre = (np.concatenate([a.repeat(n, axis=0) for a, n in zip(
            arrays, sizes, strict=True)]) for arrays in (
            [m.tips for m in moves], [m.contacts for m in moves],
            [m.state.pose[None, :2] for m in moves]))
        on = None if all(m.on is None for m in moves) else np.concatenate(
            [np.ones((len(m.s), k), dtype=bool) if m.on is None else m.on for m in moves])
        rest = np.concatenate([m.state.pose[None].repeat(len(m.s), axis=0) for m in moves])
    # every sample with all its springs: no `on` (one equilibrium for all); else the lead's
    # spring where it touches
    pose = rest + (spring_equilibrium(held, tips, contacts, centre, g.k) if on is None
                   else spring_equilibrium(held, tips, contacts, centre, g.k, on))
    moved = to_world(pose, marks)
    pushed = g.spring_force(held - moved[:, :k])
    out, start = [], 0
    for m, gone in zip(moves, detaching, strict=True):
        n = len(m.s)
        part = slice(start, start + n)
        start += n
        if m.on is None:
            touch, load = moved[part, k:], pushed[part]
        else:
            touch = np.where(m.on[..., None], moved[part, k:], np.nan)
            load = np.where(m.on[..., None], pushed[part], 0.0)
        if every:
            contact, force = touch, load
        else:
            contact, force = _free(n)
            contact[:, fingers], force[:, fingers] = touch, load
        out.append(Segment(phase, m.s, pose[part], m.base, contact, force,
                           touching_fingers(contact), gone))
    return out


def _rest_marks(g: Geometry, state: State, ref_contacts: dict[int, tuple[int, float]]
                ) -> tuple[list[int], Array, Array, Array, tuple[float, float]]:
    """The fingers' sides, their tips then contacts in the object frame (1, 2k, 2), the same
    at the state's pose (tips and contacts, each (1, k, 2)), and that pose's cos and sin."""
    fingers = sorted(ref_contacts)
    k = len(fingers)
    sides = [ref_contacts[i][0] for i in fingers]
    edge_x = [side * g.width / 2 for side in sides]
    points = ([(x + side * g.radius, ref_contacts[i][1])  # tips, then contacts
               for x, side, i in zip(edge_x, sides, fingers, strict=True)]
              + [(x, ref_contacts[i][1]) for x, i in zip(edge_x, fingers, strict=True)])
    marks = np.array([points])
    # at the pose before the move, (11): a few points, in floats (as `turned`)
    c, sn = float(np.cos(state.pose[2:])[0]), float(np.sin(state.pose[2:])[0])
    px, py = float(state.pose[0]), float(state.pose[1])
    rest = np.array([[(c * x - sn * y + px, sn * x + c * y + py) for x, y in points]])
    return sides, marks, rest[:, :k], rest[:, k:], (c, sn)


def hand_over_modes(g: Geometry, state: State, ref_contacts: dict[int, tuple[int, float]],
                    bases: tuple[Array, Array], landing: int, leaving: int
                    ) -> tuple[dict[int, tuple[int, float]], NDArray[np.bool_]]:
    """The contacts of a simultaneous hand-over of three fingers, judged at the springs'
    equilibrium (20) itself: the `landing` fibre touches where its unbent tip (its base)
    first reaches its edge on the object the other two hold, and sticks there; the
    `leaving` fibre is in contact while its bending along its edge's normal is positive
    (its pull-off counted by the checks, as for a sequential hand-over).

    Returns the references with the landing contact where it touched, and the fingers in
    contact at each sample (n, 3). PlanningError if the landing fibre never touches or the
    leaving one leaves first (the object would be dropped).
    """
    s, base = bases
    fingers = sorted(ref_contacts)
    li, di = fingers.index(landing), fingers.index(leaving)
    on = np.ones((len(s), len(fingers)), dtype=bool)
    on[:, li] = False
    pose = _held_pose(g, state, ref_contacts, base, on)
    side = ref_contacts[landing][0]
    x_obj, y_obj = _in_object_frame(pose, base[:, landing])
    short = side * x_obj - (g.width / 2 + g.radius)  # > 0: the tip short of its edge
    reached = np.flatnonzero(short <= 0)
    if not len(reached):
        raise PlanningError("hand-over", "(20)", f"finger {landing + 1} stays "
                            f"{float(short.min()) * 1e6:.4g} µm short of its edge")
    j = int(reached[0])
    at = 0.0 if j == 0 else float(short[j - 1] / (short[j - 1] - short[j]))
    y_touch = float(y_obj[j]) if j == 0 else float(y_obj[j - 1] + at * (y_obj[j] - y_obj[j - 1]))
    # the grip of the replaced fibre and its partner until then, at the samples and the touch
    pressed = _pressed(g, pose, base[:, leaving], ref_contacts[leaving][0])
    held = np.append(pressed[:j], pressed[j - 1] + at * (pressed[j] - pressed[j - 1])
                     if j else pressed[0])
    if not (held > 0).all():
        raise PlanningError("hand-over", "(20)", f"finger {leaving + 1}'s bending falls to "
                            f"{float(held.min()) * 1e6:.4g} µm before finger {landing + 1} "
                            "touches: the object would be dropped (the grip must exceed about "
                            f"k clearance/3 = {g.k * g.gap / 3 * 1e6:.4g} µN)")
    refs = {**ref_contacts, landing: (side, y_touch)}
    on[j:, li] = True
    pose = _held_pose(g, state, refs, base, on)
    pressed = _pressed(g, pose, base[:, leaving], ref_contacts[leaving][0])
    gone = np.flatnonzero(pressed[j:] <= 0)
    if len(gone):
        on[j + int(gone[0]):, di] = False
    return refs, on


def _held_pose(g: Geometry, state: State, ref_contacts: dict[int, tuple[int, float]],
               base: Array, on: NDArray[np.bool_]) -> Array:
    """The object's poses (n, 3) at the springs' equilibrium (20) of the fingers `on`."""
    _, _, tips0, c0, _ = _rest_marks(g, state, ref_contacts)
    return np.asarray(state.pose[None] + spring_equilibrium(
        base[:, sorted(ref_contacts)], tips0, c0, state.pose[None, :2], g.k, on))


def _pressed(g: Geometry, pose: Array, base: Array, side: int) -> Array:
    """A fibre's bending along its edge's inward normal (n,) at the object's poses (n, 3):
    how far its base (n, 2) is past its tip's place on the edge (side -1 left, +1 right)."""
    x_obj, _ = _in_object_frame(pose, base)
    return np.asarray((g.width / 2 + g.radius) - side * x_obj)


def _in_object_frame(pose: Array, point: Array) -> tuple[Array, Array]:
    """Work-frame points (n, 2) in the object frames of poses (n, 3), inverse of (11)."""
    c, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    dx, dy = point[:, 0] - pose[:, 0], point[:, 1] - pose[:, 1]
    return c * dx + sn * dy, -sn * dx + c * dy


def touching_fingers(contact: Array) -> tuple[int, ...]:
    """The fingers (1-3) in contact at some sample."""
    if len(contact) == 1:  # one sample (a free move's contacts): in floats
        x = contact[0, :, 0].tolist()
        return tuple(i + 1 for i in range(FINGER_COUNT) if math.isfinite(x[i]))
    on = np.logical_or.reduce(np.isfinite(contact[:, :, 0]), axis=0).tolist()
    return tuple(i + 1 for i in range(FINGER_COUNT) if on[i])
