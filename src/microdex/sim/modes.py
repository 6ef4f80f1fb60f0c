"""Mode checks and mode changes: the active set of the contacts (stick, slip, free; substrate).

A solution found with given modes is *consistent* when every sticking contact lies in its
friction cone with adhesion, |T| <= mu (N + A_fo) (mu max(N, 0) in the paper's worst case,
`SimGeometry.friction_limit`), every contact holds, N >= -A_fo, every
sliding contact keeps sliding forward, no free tip overlaps the object, the substrate holds
the object while the pull away is below the pull-off A_so (eq. (14)) and the friction limit,
with `[model] face = "peel"` the face on the substrate takes the fingers' moment
(`face_moment_limit`: past it the face peels off about one end), and a lifted object stays
above the substrate. `violations` lists what breaks; `transition` applies the mode changes
and names the events.
"""

from __future__ import annotations

import math
from typing import Any

from microdex.sim import corner
from microdex.sim.corner_snap import corner_snap
from microdex.sim.geometry import SimGeometry, nearest_edge, plane_distance
from microdex.sim.state import (
    DROPPED,
    FREE,
    LIFTED,
    PIVOT,
    SLIDING,
    SLIP,
    STICK,
    STUCK,
    FingerMode,
    Modes,
    Sol,
)

SUB = -1  # "finger" index of the substrate contact in violation lists
Violation = tuple[int, str]
EventDict = dict[str, Any]


def force_tol(g: SimGeometry) -> float:
    """Force tolerance of the mode tests: 1e-9 of k times the object size (~1e-12 N)."""
    return 1e-9 * g.k * g.lref


def sum_tol(g: SimGeometry, sol: Sol) -> float:
    """Tolerance of a test on the sum of the finger forces: `force_tol` plus 1e-6 of the
    forces summed (their sum is known no better: a squeeze of 2 x 450 µN seated on the
    substrate leaves ~1e-10 N, which must not lift an object without adhesion)."""
    total = 0.0  # (the sum in finger order, as sum() would: no generator per call)
    for fx, fy in zip(sol.fx, sol.fy, strict=True):
        total += abs(fx) + abs(fy)
    return force_tol(g) + 1e-6 * total


def dist_tol(g: SimGeometry) -> float:
    """Distance tolerance of the geometric tests: 1e-9 of the object size."""
    return 1e-9 * g.lref


def friction_lift(g: SimGeometry, sol: Sol, i: int) -> float:
    """The component away from the substrate (+y) of finger i's friction on the object, T t:
    the force minus its normal part, f + N n, with n = (tip - contact) / R_d. Within
    `force_tol` of zero it is zero: a friction along a level top edge (a pressing fibre
    dragged sideways) has a rounding error of ~1e-21 N there, and lifts nothing."""
    ny = (sol.tipy[i] - sol.cy[i]) / g.radius
    lift = sol.fy[i] + sol.N[i] * ny
    return 0.0 if abs(lift) <= force_tol(g) else lift


def face_moment(g: SimGeometry, modes: Modes, sol: Sol) -> float:
    """Moment of the finger forces about the middle of the face on the substrate (N m, CCW
    positive): sum (c_i - m) x f_i, m the face's midpoint at the solved pose."""
    e = modes.sub_edge
    f = (e + 1) % g.n_edges
    c, s = math.cos(sol.th), math.sin(sol.th)
    ux, uy = 0.5 * (g.vx[e] + g.vx[f]), 0.5 * (g.vy[e] + g.vy[f])
    mx, my = sol.x + c * ux - s * uy, sol.y + s * ux + c * uy
    out = 0.0
    for cx, cy, fx, fy in zip(sol.cx, sol.cy, sol.fx, sol.fy, strict=True):
        if fx or fy:  # (a free finger's contact is NaN and its force zero)
            out += (cx - mx) * fy - (cy - my) * fx
    return out


def face_moment_limit(g: SimGeometry, modes: Modes, pull: float) -> float:
    """Largest moment the face on the substrate resists under the fingers' net pull `pull`
    (sum f_y): its adhesion is a tensile stress of at most f_ad (pull-off f_ad S, eq. (14))
    and its compression is unbounded, so the best it does is pull at f_ad all along its
    length L and push with the rest at one end: (A_so - pull) L / 2. Past it the face peels
    off, turning about that end."""
    return (g.sub_pull_off(modes.sub_edge) - pull) * 0.5 * g.length[modes.sub_edge]


def world_vertices_y(g: SimGeometry, x: float, y: float, th: float) -> list[float]:
    """Heights of the polygon vertices in the work frame."""
    c, s = math.cos(th), math.sin(th)
    return [y + s * vx + c * vy for vx, vy in zip(g.vx, g.vy, strict=True)]


def base_distance(g: SimGeometry, sol: Sol, bx: float, by: float) -> float:
    """Signed distance from a base (a free tip) to the object polygon at the solved pose."""
    c, s = math.cos(sol.th), math.sin(sol.th)
    dx, dy = bx - sol.x, by - sol.y
    qx, qy = c * dx + s * dy, -s * dx + c * dy
    d = plane_distance(g, qx, qy)
    if d >= g.radius:  # a convex polygon is at least this far
        return d
    return nearest_edge(g, qx, qy)[0]


def vertex_side(g: SimGeometry, v: int, angle: float) -> str:
    """Has the direction `angle` (object frame) from vertex v to the tip left the vertex's
    normal cone? "to_in" (over the edge ending at v), "to_out" (the edge starting at v), ""."""
    ux, uy = math.cos(angle), math.sin(angle)
    e_in = (v - 1) % g.n_edges
    tol = 1e-6  # rad: a little hysteresis against chatter between a vertex and its edges
    if ux * g.tx[e_in] + uy * g.ty[e_in] < -tol:
        return "to_in"
    if ux * g.tx[v] + uy * g.ty[v] > tol:
        return "to_out"
    return ""


def touch_mode(g: SimGeometry, at: Sol, bx: float, by: float) -> FingerMode:
    """A new sticking contact where the tip at (bx, by) meets the polygon: on an edge, or on
    a vertex when the tip lies in the vertex's normal cone."""
    c, s = math.cos(at.th), math.sin(at.th)
    dx, dy = bx - at.x, by - at.y
    qx, qy = c * dx + s * dy, -s * dx + c * dy
    _, e, sa = nearest_edge(g, qx, qy)
    if sa <= 0.0 or sa >= g.length[e]:
        v = e if sa <= 0.0 else (e + 1) % g.n_edges
        wx, wy = qx - g.vx[v], qy - g.vy[v]
        if wx or wy:
            ang = math.atan2(wy, wx)
            if not vertex_side(g, v, ang):
                return FingerMode(STICK, -1, g.radius * (ang + at.th), at.th, 0.0, True, v)
    return FingerMode(STICK, e, sa, at.th, 0.0, True)


def violations(
    g: SimGeometry, modes: Modes, sol: Sol | None, prev: Sol, base: list[float]
) -> list[Violation]:
    """What is inconsistent in `sol` (solved with `modes`); `prev` is the start of the step.

    The substrate lets go when the fingers' net pull sum f_y exceeds A_so (eq. (14)): with two
    fingers each must carry A_so / 2 by friction, which needs N >= A_so / (2 mu), eq. (2).
    """
    if sol is None:
        return [(SUB, "nosolve")]
    if modes.sub == DROPPED:
        return []
    out: list[Violation] = []
    ftol, dtol = force_tol(g), dist_tol(g)
    rtol = 1e-5 * dtol  # slip reversal
    for i, fm in enumerate(modes.fingers):
        if fm.mode == FREE:
            if base_distance(g, sol, base[2 * i], base[2 * i + 1]) < g.radius - dtol:
                out.append((i, "touch"))
            continue
        n, t, a = sol.N[i], sol.T[i], g.pull_off[i]
        if n < -a - ftol:
            out.append((i, "lost"))
            continue
        s = sol.s[i]
        if fm.vertex >= 0:
            side = vertex_side(g, fm.vertex, s / g.radius - sol.th)
            if side:
                out.append((i, side))
                continue
        elif s < -dtol or s > g.length[fm.edge] + dtol:
            out.append((i, "off_edge"))
            continue
        if fm.mode == STICK:
            if abs(t) > g.friction_limit(i, n) + ftol:  # Coulomb cone with adhesion
                out.append((i, "slip"))
        elif not fm.fresh and prev.s[i] == prev.s[i] and (not g.worst_case or n > 0):
            # (in the worst case a fibre pulled off, N <= 0, slides without friction)
            # the slip part of the motion (on an edge, rolling moves the contact by -R_d dth)
            ds = s - prev.s[i]
            if fm.vertex < 0:
                ds += g.radius * (sol.th - prev.th)
            if fm.sigma * ds < -rtol:
                out.append((i, "stick"))
    if modes.sub >= PIVOT:
        return out + corner.pivot_violations(g, modes, sol, prev, sum_tol(g, sol), dtol)
    fx, fy = sol.force_sum()
    if modes.sub in (STUCK, SLIDING):
        a_so = g.sub_pull_off(modes.sub_edge)
        stol = sum_tol(g, sol)
        if fy > a_so + stol:
            out.append((SUB, "detach"))
        elif g.peel and abs(face_moment(g, modes, sol)) > face_moment_limit(g, modes,
                                                                           fy - stol):
            out.append((SUB, "peel"))
        elif modes.sub == STUCK and abs(fx) > g.mu_s * (a_so - fy) + stol:
            out.append((SUB, "slide"))
        elif modes.sub == SLIDING and modes.sigma_s * (sol.x - prev.x) < -rtol:
            out.append((SUB, "stop"))
    elif (modes.sub == LIFTED
          and sol.y - g.lref < g.level - dtol  # cheap test first: centre high enough?
          and min(world_vertices_y(g, sol.x, sol.y, sol.th)) < g.level - dtol):
        out.append((SUB, "land"))
    return out


def _event(t: float, kind: str, finger: int | None, **values: Any) -> EventDict:
    return {"t": t, "kind": kind, "finger": None if finger is None else finger + 1, **values}


def _seat(g: SimGeometry, sol: Sol) -> tuple[float, int, float, float, float]:
    """Tilt of the face nearest the substrate and the pose that lays it flat about its low vertex.

    Returns (tilt, edge, x, y, theta).
    """
    c, s = math.cos(sol.th), math.sin(sol.th)
    best, edge = -math.inf, 0
    for e in range(g.n_edges):
        tx, ty = c * g.tx[e] - s * g.ty[e], s * g.tx[e] + c * g.ty[e]
        down = tx  # -n_y with n = (t_y, -t_x)
        if down > best:
            best, edge = down, e
    tx, ty = c * g.tx[edge] - s * g.ty[edge], s * g.tx[edge] + c * g.ty[edge]
    tilt = math.atan2(ty, tx)  # angle of the edge to the +x axis (normal vs -y)
    ys = world_vertices_y(g, sol.x, sol.y, sol.th)
    j = min(range(len(ys)), key=ys.__getitem__)
    wx = sol.x + c * g.vx[j] - s * g.vy[j]
    th2 = sol.th - tilt
    c2, s2 = math.cos(th2), math.sin(th2)
    x2 = wx - (c2 * g.vx[j] - s2 * g.vy[j])
    y2 = g.level - (s2 * g.vx[j] + c2 * g.vy[j])
    return tilt, edge, x2, y2, th2


def on_face_end(g: SimGeometry, modes: Modes, at: Sol, v: int) -> Modes:
    """The object resting stuck on vertex v (an end of the face on the substrate) at `at`."""
    c, s = math.cos(at.th), math.sin(at.th)
    px = at.x + c * g.vx[v] - s * g.vy[v]
    return modes._replace(sub=PIVOT, ax=px, ay=g.level, ath=at.th, pivot=v, corner=False)


def face_ends(g: SimGeometry, modes: Modes, at: Sol) -> list[Modes]:
    """The object peeled onto either end of its face (the mode search's options)."""
    e = modes.sub_edge
    return [on_face_end(g, modes, at, v) for v in (e, (e + 1) % g.n_edges)]


def _peel(g: SimGeometry, modes: Modes, at: Sol, t: float) -> tuple[Modes, EventDict]:
    """The face on the substrate peels off under the fingers' moment: the object rests on
    the face's end it turns about (the start vertex of the edge for a CCW moment, whose far
    end rises; the end vertex for a CW one), stuck there (corner.py judges it next)."""
    moment = face_moment(g, modes, at)
    e = modes.sub_edge
    v = e if moment > 0 else (e + 1) % g.n_edges
    fy = at.force_sum()[1]
    new = on_face_end(g, modes, at, v)
    return new, _event(t, "substrate_detach", None, reason="peel", pull=fy,
                       pull_off=g.sub_pull_off(e), moment=moment,
                       moment_limit=face_moment_limit(g, modes, fy), vertex=v)


def transition(
    g: SimGeometry, modes: Modes, viol: list[Violation], sol: Sol | None, ref: Sol,
    base: list[float], t: float, seat_tol: float,
) -> tuple[Modes, list[EventDict]]:
    """Apply the mode changes for `viol` found in `sol` (`ref`: last consistent state)."""
    at = sol if sol is not None else ref
    fingers = list(modes.fingers)
    sub = modes
    events: list[EventDict] = []
    held = modes.sub == LIFTED
    # the substrate's detach and slide tests read the finger forces: decide them again once
    # the fingers' own changes are made (a fibre let go at the same instant pulls no more)
    fingers_change = any(who != SUB for who, _ in viol)
    for who, kind in viol:
        if who == SUB and fingers_change and kind in ("detach", "peel", "slide",
                                                      "corner_lift", "corner_slide"):
            continue
        if who == SUB and kind.startswith("corner_"):
            snapped = None
            if kind == "corner_slide":  # does it slide on at once? (corner.slide_snap)
                sg = 1.0 if at.force_sum()[0] > 0 else -1.0
                snapped = corner.slide_snap(g, sub, ref, base, sg, dist_tol(g))
            sub, evs = corner.pivot_transition(g, sub, kind, at, ref, t, snapped)
            events.extend(evs)
            continue
        if who != SUB:
            fm = fingers[who]
            if kind == "touch":
                new = touch_mode(g, at, base[2 * who], base[2 * who + 1])
                fingers[who] = new
                if new.vertex >= 0:
                    events.append(_event(t, "contact_made", who, edge=None, vertex=new.vertex))
                else:
                    events.append(_event(t, "contact_made", who, edge=new.edge,
                                         abscissa=new.s0))
            elif kind == "off_edge":  # past the end of the edge: onto its vertex
                s = at.s[who]
                v = fm.edge if s < 0 else (fm.edge + 1) % g.n_edges
                # the tip's direction is the edge normal (t_y, -t_x) turned by theta
                ang = math.atan2(-g.tx[fm.edge], g.ty[fm.edge]) + at.th
                # a slipping tip slips on round the corner (sigma keeps its sense: from the
                # edge in to the edge out is +1 on both); the stick test decides after. (A
                # tip caught at the edge's normal could be turned back onto the edge by the
                # object's turn on a corner of its own and cycle edge -> vertex -> edge.)
                # A sticking tip is caught there; the cone test decides after.
                mode, sg = (SLIP, fm.sigma) if fm.mode == SLIP else (STICK, 0.0)
                fingers[who] = FingerMode(mode, -1, g.radius * ang, at.th, sg, True, v)
            elif kind in ("to_in", "to_out") and fm.mode == SLIP and fm.sigma * (
                    1.0 if kind == "to_out" else -1.0) < 0:  # slip equilibrium behind
                fingers[who] = corner_snap(g, sub._replace(fingers=tuple(fingers)), who,
                                           fm.s0 / g.radius - fm.th0, ref, base, force_tol(g))
                if fingers[who].mode == FREE:
                    left = sum(1 for f in fingers if f.mode != FREE)
                    events.append(_event(t, "contact_lost", who, normal=-g.pull_off[who],
                                         pull_off=g.pull_off[who], reason="corner",
                                         held=held, contacts_left=left))
            elif kind in ("to_in", "to_out"):  # off the vertex onto an edge
                v = fm.vertex
                e = (v - 1) % g.n_edges if kind == "to_in" else v
                sa = g.length[e] if kind == "to_in" else 0.0
                fingers[who] = FingerMode(STICK, e, sa, at.th, 0.0, True)
            elif kind == "lost":
                fingers[who] = FingerMode()
                left = sum(1 for f in fingers if f.mode != FREE)
                events.append(_event(t, "contact_lost", who, normal=at.N[who],
                                     pull_off=g.pull_off[who], reason=kind, held=held,
                                     contacts_left=left))
            elif kind == "slip":
                sg = 1.0 if at.T[who] > 0 else -1.0
                fingers[who] = fm._replace(mode=SLIP, sigma=sg, fresh=True, s0=at.s[who],
                                           th0=at.th)
                n, tt = at.N[who], at.T[who]
                events.append(_event(t, "slip_start", who, normal=n, tangential=tt,
                                     limit=g.friction_limit(who, n), held=held,
                                     lift=friction_lift(g, at, who)))
            elif kind == "stick" and fm.vertex >= 0:  # sticks at the first direction it can
                fingers[who] = corner_snap(g, sub._replace(fingers=tuple(fingers)), who,
                                           ref.s[who] / g.radius - ref.th, ref, base,
                                           force_tol(g))
                if fingers[who].mode == FREE:
                    left = sum(1 for f in fingers if f.mode != FREE)
                    events.append(_event(t, "contact_lost", who, normal=-g.pull_off[who],
                                         pull_off=g.pull_off[who], reason="corner",
                                         held=held, contacts_left=left))
                else:
                    events.append(_event(t, "slip_end", who, held=held))
            elif kind == "stick":
                fingers[who] = FingerMode(STICK, fm.edge, ref.s[who], ref.th, 0.0, True,
                                          fm.vertex)
                events.append(_event(t, "slip_end", who, held=held))
            continue
        fx, fy = at.force_sum()
        if kind == "nosolve":
            if modes.sub == SLIDING:
                sub = sub._replace(sub=STUCK, ax=ref.x, ay=modes.ay, ath=modes.ath)
                events.append(_event(t, "slip_end", None, contact="substrate"))
            else:
                fingers = [FingerMode() for _ in fingers]
                sub = sub._replace(sub=DROPPED, ax=ref.x, ay=ref.y, ath=ref.th)
                events.append(_event(t, "dropped", None, x=ref.x, y=ref.y, theta=ref.th))
        elif kind == "detach":
            sub = sub._replace(sub=LIFTED)
            events.append(_event(t, "substrate_detach", None, pull=fy,
                                 pull_off=g.sub_pull_off(modes.sub_edge)))
        elif kind == "peel":
            sub, ev = _peel(g, sub, at, t)
            events.append(ev)
        elif kind == "slide":
            sub = sub._replace(sub=SLIDING, sigma_s=1.0 if fx > 0 else -1.0)
            events.append(_event(t, "slip_start", None, contact="substrate", tangential=fx,
                                 limit=g.mu_s * (g.sub_pull_off(modes.sub_edge) - fy),
                                 held=False))
        elif kind == "stop":
            sub = sub._replace(sub=STUCK, ax=ref.x, ay=modes.ay, ath=modes.ath)
            events.append(_event(t, "slip_end", None, contact="substrate", held=False))
        elif kind == "land":
            tilt, edge, x2, y2, th2 = _seat(g, at)
            if abs(tilt) <= seat_tol:
                sub = sub._replace(sub=STUCK, ax=x2, ay=y2, ath=th2, sub_edge=edge)
                events.append(_event(t, "substrate_attach", None, tilt=tilt, edge=edge))
            else:  # it rests on its corner now: corner.py judges the touch
                sub, ev = corner.touch(g, sub, at, t, tilt)
                events.append(ev)
    return sub._replace(fingers=tuple(fingers)), events


def settled(modes: Modes) -> Modes:
    """Modes after an accepted step: clear the `fresh` marks."""
    if not any(fm.fresh for fm in modes.fingers):
        return modes
    return modes._replace(fingers=tuple(fm._replace(fresh=False) for fm in modes.fingers))

