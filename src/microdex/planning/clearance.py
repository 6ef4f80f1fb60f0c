"""Where a finger may be and whether a piece of plan is safe: the parks, the bases on the
edges, the orbits around the object, and the support and substrate clearances."""

from __future__ import annotations

import math
from weakref import WeakKeyDictionary

import numpy as np
from numpy.typing import NDArray

from microdex.kernels import kernel, numba_loaded
from microdex.mechanics.supports import least_support_gap, least_support_gaps
from microdex.model import FINGER_COUNT, Scene
from microdex.planning.moves import Geometry
from microdex.planning.segments import Segment

Array = NDArray[np.float64]
TOL = 1e-9


class Clearance:
    """The scene's geometry for routing fingers, and the clearance of segments.

    Segments are immutable, so each one's support gap and clearance are computed once and
    cached on the segment (weakly: an entry goes with its segment).
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.g = Geometry.of(scene)
        self.layout = scene.station
        self.park_radius = scene.body.circumradius + self.layout.park_distance
        self._cleared: WeakKeyDictionary[Segment, bool] = WeakKeyDictionary()
        self._gaps: WeakKeyDictionary[Segment, float] = WeakKeyDictionary()
        self._pending: list[tuple[Array, float]] = []  # `bases_clear`'s last bases and gaps
        self._edge_cache: dict[tuple[float, float, float], tuple[Array, Array, Array, Array]] = {}
        self._still: dict[tuple[float, float], bool] = {}  # `_lifted_clear`'s poses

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
        r = (yr - yl) / self.g.width  # the grasp direction u (grasp.grasp_direction), (4)
        ux = 1 / math.sqrt(1 + r * r)
        sign = 1.0 if on_left else -1.0
        push = sign * bending
        tx = -sign * (self.g.width / 2 + self.g.radius) + push * ux
        ty = y + push * (r * ux)
        c, s = math.cos(pose[2]), math.sin(pose[2])  # to the work frame, (11)
        return np.array([c * tx - s * ty + pose[0], s * tx + c * ty + pose[1]])

    def outward(self, pose: Array, on_left: bool) -> Array:
        """The outward normal of the left/right gripped edge at `pose`."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        sign = -1.0 if on_left else 1.0
        return np.array([sign * c, sign * s])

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

    def straight_out(self, point: Array, normal: Array) -> Array:
        """A point out from `point` along `normal`, stopping short of the substrate."""
        far = self.g.width / 2 + self.layout.park_distance
        floor = self.g.level + self.g.radius + self.layout.clearance / 2
        if normal[1] < 0:
            far = min(far, max(point[1] - floor, 0.0) / -normal[1])
        return np.asarray(point + far * normal)

    def misses_object(self, seg: Segment) -> bool:
        """Every free fibre of a free move stays clear of the object (conservatively).

        During a free move the object is held still (its polygon is that of the first pose)
        and the contacts do not change: the free fibres are those free at the first sample.
        """
        row = seg.contact[0, :, 0].tolist()
        free = [i for i in range(FINGER_COUNT) if not math.isfinite(row[i])]
        if not free:
            return True
        nx, ny, offset, edges = self._edges(seg.pose[0])
        if numba_loaded():  # compiled (fast_clearance.py), the same numbers
            least = kernel("microdex.planning.fast_clearance", "least_clearance")(
                np.ascontiguousarray(seg.base), np.array(free), edges)
            return bool(least >= self.g.radius * 0.999)
        # the free fibres' bases, one per row (one fibre: a view)
        base = seg.base[:, free[0]] if len(free) == 1 else seg.base[:, free].reshape(-1, 2)
        dist = nx * base[:, 0]  # edge by base
        dist += ny * base[:, 1]
        dist -= offset
        # out of some edge: the farthest out of each base (a NaN base: out of none)
        return float(dist.max(axis=0).min()) >= self.g.radius * 0.999

    def _edges(self, pose: Array) -> tuple[Array, Array, Array, Array]:
        """The object's edge normals (x and y, each (k, 1)) and offsets (k, 1) in the work
        frame at `pose`, and the three as the columns of one array (k, 3) (kept for the last
        poses: a regrasp's free moves share one)."""
        key = (float(pose[0]), float(pose[1]), float(pose[2]))
        known = self._edge_cache.get(key)
        if known is None:
            x, y, theta = key
            c, s = math.cos(theta), math.sin(theta)
            normal = self.g.normals @ np.array([[c, s], [-s, c]])  # edge normals, work frame
            offset = self.g.offsets + normal @ np.array([x, y])
            known = (normal[:, :1].copy(), normal[:, 1:].copy(), offset[:, None],  # contiguous
                     np.column_stack([normal, offset]))
            if len(self._edge_cache) >= 64:
                self._edge_cache.clear()
            self._edge_cache[key] = known
        return known

    def clear(self, segs: list[Segment]) -> bool:
        """Supports never overlap and nothing lifted touches the substrate."""
        self._gap_all(segs)
        return all(self._clear(seg) for seg in segs)

    def least_gap(self, segs: list[Segment]) -> float:
        """Least separation of any two supports over the segments (`support_gap`; inf for
        none), the unknown ones in one pass."""
        self._gap_all(segs)
        return min((self.support_gap(seg) for seg in segs), default=math.inf)

    def _gap_all(self, segs: list[Segment]) -> None:
        """The support gaps of the segments not yet known, in one pass (the same numbers as
        one by one: each is the least over its own samples)."""
        todo = [seg for seg in segs if seg not in self._gaps and seg not in self._cleared
                and self._checked_gap(seg.base) is None]
        if len(todo) > 1:
            for seg, gap in zip(todo, least_support_gaps(self.layout, [sg.base for sg in todo]),
                                strict=True):
                self._gaps[seg] = gap

    def _clear(self, seg: Segment) -> bool:
        """One segment's clearance (cached): supports apart, fibres above the substrate and,
        while the object is lifted, its corners too."""
        known = self._cleared.get(seg)
        if known is not None:
            return known
        # bases that `bases_clear` passed are above the substrate: not tested again
        ok = self._checked_gap(seg.base) is not None or self._above(seg.base)
        if ok and seg.phase in ("rotate", "regrasp", "translate"):
            if _still(seg.pose):  # the object held still (a free move)
                ok = self._lifted_clear(float(seg.pose[0, 1]), float(seg.pose[0, 2]))
            else:
                ok = bool(self._corners(seg.pose).min() >= self.g.level)
        ok = ok and self.support_gap(seg) > 0
        self._cleared[seg] = ok
        return ok

    def _corners(self, pose: Array) -> Array:
        """The heights of the object's corners (k, n) at poses (n, 3), (11)."""
        theta, v = pose[:, 2], self.g.vertices
        return np.asarray(np.sin(theta) * v[:, 0, None] + np.cos(theta) * v[:, 1, None]
                          + pose[:, 1])

    def _lifted_clear(self, y: float, theta: float) -> bool:
        """Whether the object at height y and angle theta is above the substrate (kept for
        the last poses: a regrasp's free moves share one)."""
        known = self._still.get((y, theta))
        if known is None:
            known = bool(self._corners(np.array([[0.0, y, theta]])).min() >= self.g.level)
            if len(self._still) >= 64:
                self._still.clear()
            self._still[(y, theta)] = known
        return known

    def _above(self, base: Array) -> bool:
        """Every fibre of the bases (n, 3, 2) above the substrate."""
        return bool(base[..., 1].min() - self.g.radius >= self.g.level - TOL)

    def _checked_gap(self, base: Array) -> float | None:
        """The support gap `bases_clear` found for these very bases, if it did."""
        return next((g for b, g in self._pending if b is base), None)

    def bases_clear(self, base: Array) -> bool:
        """The checks of `_clear` that need only the bases (n, 3, 2): fibres above the
        substrate, supports apart (a cheap test before a move's equilibrium is solved)."""
        if not self._above(base):
            return False
        gap = least_support_gap(self.layout, base)
        self._pending = [*self._pending[-3:], (base, gap)]  # for the segments to carry them
        return gap > 0

    def support_gap(self, seg: Segment) -> float:
        """Least separation of any two supports over a segment (computed once for each)."""
        gap = self._gaps.get(seg)
        if gap is None:
            gap = self._checked_gap(seg.base)
            if gap is None:
                gap = least_support_gap(self.layout, seg.base)
            self._gaps[seg] = gap
        return gap


def _still(pose: Array) -> bool:
    """Whether the poses (n, 3) are all the first one (the ends compared first, in floats)."""
    return pose[0].tolist() == pose[-1].tolist() and bool((pose == pose[0]).all())
