"""A tip slipping round a vertex of the object: where it stops (`corner_snap`).

Used by `modes.transition` when a vertex slip's equilibrium lies behind the tip (issue 11,
finding 8: the modes cycled edge -> vertex -> edge at one instant).
"""

from __future__ import annotations

import math

from microdex.sim.geometry import SimGeometry
from microdex.sim.solver import solve
from microdex.sim.state import STICK, FingerMode, Modes, Sol

SNAP_STEPS = 24  # directions tried across a vertex's normal cone by `corner_snap`
SNAP_BISECT = 40


def corner_snap(
    g: SimGeometry, modes: Modes, who: int, start: float, ref: Sol, base: list[float],
    ftol: float,
) -> FingerMode:
    """Where a tip slipping on a vertex stops when its slip equilibrium lies behind it.

    Turning the tip about the vertex by dphi changes the friction excess |T| - mu (N + A_fo)
    by about (N - k R_d + mu T) dphi: once N > k R_d - mu T the slip equilibrium on the
    vertex is unstable (it moves against the slip) and the quasi-static tip snaps on round
    the corner in its slip direction, from the object-frame direction `start`, to the first
    direction of the vertex's normal cone where it sticks (scan and bisection; `start` itself
    when it holds there), is pulled off (FREE), or else onto the next edge (fresh stick).
    `ftol` is the force tolerance of the mode tests.
    """
    fm = modes.fingers[who]
    v, sg, rd = fm.vertex, fm.sigma, g.radius
    e_in = (v - 1) % g.n_edges
    a_in = math.atan2(-g.tx[e_in], g.ty[e_in])  # the normals bounding the cone (object frame)
    a_out = math.atan2(-g.tx[v], g.ty[v])
    end = a_out if sg > 0 else a_in
    span = ((end - start) * sg) % (2 * math.pi)  # what is left of the cone ahead
    if span > math.pi:  # started (numerically) just past the far side
        span = 0.0

    def trial(psi: float) -> tuple[FingerMode, int]:
        """Stick at object-frame direction psi: (mode, -1 lost / 0 cone broken / 1 holds)."""
        m = FingerMode(STICK, -1, rd * (psi + ref.th), ref.th, 0.0, True, v)
        fingers = list(modes.fingers)
        fingers[who] = m
        s = solve(g, modes._replace(fingers=tuple(fingers)), base, ref)
        if s is None:
            return m, 0
        n = s.N[who]
        if n < -g.pull_off[who] - ftol:
            return m, -1
        return m, int(abs(s.T[who]) <= g.friction_limit(who, n) + ftol)

    m, ok = trial(start)
    if ok:
        return m if ok > 0 else FingerMode()
    lo = 0.0
    for j in range(1, SNAP_STEPS):
        hi = span * j / SNAP_STEPS
        m, ok = trial(start + sg * hi)
        if ok < 0:
            return FingerMode()
        if ok:
            for _ in range(SNAP_BISECT):  # the first direction that holds
                mid = 0.5 * (lo + hi)
                mm, okm = trial(start + sg * mid)
                if okm > 0:
                    hi, m = mid, mm
                else:
                    lo = mid
            return m
        lo = hi
    if sg > 0:
        return FingerMode(STICK, v, 0.0, ref.th, 0.0, True)
    return FingerMode(STICK, e_in, g.length[e_in], ref.th, 0.0, True)
