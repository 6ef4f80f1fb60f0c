"""The scene reduced to plain floats for the simulator's hot loop.

The solver runs thousands of tiny (3 to 6 unknown) problems; NumPy's per-call overhead
(about a microsecond per operation) dominates arrays of two or three elements, so the
hot path works on Python floats and tuples. This module precomputes them once per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from microdex.mechanics import stiffness
from microdex.mechanics.fibre import FibreLaw, scene_fibre_law
from microdex.model import FINGER_COUNT, Scene


@dataclass(frozen=True)
class SimGeometry:
    """Constants of one simulation run, SI floats (object frame for the polygon)."""

    k: float  # finger stiffness 3EI/H^3, eq. (1)
    radius: float  # R_d
    mu: float  # finger/object friction
    pull_off: tuple[float, ...]  # A_fo per finger
    mu_s: float  # substrate friction
    adhesion: float  # f_ad^{s/o}, Pa
    level: float  # substrate line y = level
    thickness: float
    vx: tuple[float, ...]  # vertex i (start of edge i)
    vy: tuple[float, ...]
    tx: tuple[float, ...]  # unit tangent of edge i (from vertex i to i+1)
    ty: tuple[float, ...]
    length: tuple[float, ...]  # edge lengths
    lref: float  # reference length (circumradius) for scaling torques and angles
    edge_min: float  # shortest edge, the L of eq. (13b)
    law: FibreLaw  # the fibre's force law (linear eq. (1) or the elastica)
    worst_case: bool = False  # the paper's worst-case pull-off: no friction from adhesion
    peel: bool = False  # `[model] face = "peel"`: the face on the substrate can peel off

    def friction_limit(self, finger: int, normal: float) -> float:
        """Largest |T| of a sticking contact: mu (N + A_fo), or in the paper's worst case
        mu max(N, 0) (the pull-off holds a fibre on but widens no cone: a holding finger
        counts no pull-off, the finger that leaves its full pull-off)."""
        if self.worst_case:
            return self.mu * normal if normal > 0 else 0.0
        return self.mu * (normal + self.pull_off[finger])

    @property
    def linear(self) -> bool:
        """Is the fibre a linear spring (f = k d)?"""
        return self.law.table is None

    @property
    def n_edges(self) -> int:
        """Number of polygon edges."""
        return len(self.vx)

    def sub_pull_off(self, edge: int) -> float:
        """Substrate pull-off of the face standing on `edge`, eq. (14): f_ad * (edge x h)."""
        return self.adhesion * self.length[edge] * self.thickness


def geometry_of(scene: Scene, pull_off: tuple[float, ...] | None = None,
                worst_case: bool = False) -> SimGeometry:
    """Precompute the floats the solver needs from a scene (`pull_off` per finger overrides;
    `worst_case`: adhesion holds the fibres on but adds no friction)."""
    pts = scene.body.points
    n = len(pts)
    vx = tuple(float(p[0]) for p in pts)
    vy = tuple(float(p[1]) for p in pts)
    tx, ty, ln = [], [], []
    for i in range(n):
        dx, dy = vx[(i + 1) % n] - vx[i], vy[(i + 1) % n] - vy[i]
        d = math.hypot(dx, dy)
        tx.append(dx / d)
        ty.append(dy / d)
        ln.append(d)
    if pull_off is None:
        pull_off = (scene.contact.finger_pull_off,) * FINGER_COUNT
    return SimGeometry(
        k=stiffness(scene.finger),
        radius=scene.finger.radius,
        mu=scene.contact.friction,
        pull_off=tuple(float(a) for a in pull_off),
        mu_s=scene.substrate.friction,
        adhesion=scene.substrate.adhesion,
        level=scene.substrate.level,
        thickness=scene.body.thickness,
        vx=vx,
        vy=vy,
        tx=tuple(tx),
        ty=tuple(ty),
        length=tuple(ln),
        lref=scene.body.circumradius,
        edge_min=min(ln),
        law=scene_fibre_law(scene),
        worst_case=worst_case,
        peel=scene.model.face == "peel",
    )


def nearest_edge(g: SimGeometry, qx: float, qy: float) -> tuple[float, int, float]:
    """Signed distance of an object-frame point to the polygon, the nearest edge and abscissa.

    Returns (distance, edge, s) with s the abscissa along the edge from its start vertex,
    clamped to the edge. At a vertex the edge whose normal points most towards the point wins.
    """
    n = g.n_edges
    best_plane, best_e = -math.inf, 0
    for e in range(n):
        # outward normal n = (ty, -tx)
        d = (qx - g.vx[e]) * g.ty[e] - (qy - g.vy[e]) * g.tx[e]
        if d > best_plane:
            best_plane, best_e = d, e
    if best_plane <= 0.0:  # inside: least penetration
        e = best_e
        s = (qx - g.vx[e]) * g.tx[e] + (qy - g.vy[e]) * g.ty[e]
        return best_plane, e, min(max(s, 0.0), g.length[e])
    best_d, best_plane2, best_e2, best_s = math.inf, -math.inf, 0, 0.0
    tie = 1e-9 * g.lref
    for e in range(n):
        s = (qx - g.vx[e]) * g.tx[e] + (qy - g.vy[e]) * g.ty[e]
        sc = min(max(s, 0.0), g.length[e])
        d = math.hypot(qx - g.vx[e] - sc * g.tx[e], qy - g.vy[e] - sc * g.ty[e])
        plane = (qx - g.vx[e]) * g.ty[e] - (qy - g.vy[e]) * g.tx[e]
        # at a shared vertex both edges are as near: the edge facing the point wins
        if d < best_d - tie or (d <= best_d + tie and plane > best_plane2):
            best_d, best_plane2, best_e2, best_s = d, plane, e, sc
    return best_d, best_e2, best_s


def plane_distance(g: SimGeometry, qx: float, qy: float) -> float:
    """Largest signed distance to an edge line: a lower bound of the true distance (convex)."""
    best = -math.inf
    for e in range(g.n_edges):
        d = (qx - g.vx[e]) * g.ty[e] - (qy - g.vy[e]) * g.tx[e]
        if d > best:
            best = d
    return best
