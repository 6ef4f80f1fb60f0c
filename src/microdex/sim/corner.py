"""A corner of the object on the substrate: a unilateral point contact with friction and
adhesion (DESIGN.md §5, "the substrate as a third support").

While a vertex rests on the substrate line the object can only turn about it (stuck) or
turn and slide along the substrate (sliding). The substrate's reaction at the corner is
R = -sum f_i (the fingers' springs, eq. (1)); its normal part N_c = -sum f_y must stay above
minus the corner's pull-off A_c = f_ad h w_c (eq. (14) for the thin strip of width
`CORNER_WIDTH` along the corner's edge), and its tangential part must stay in the Coulomb
cone with adhesion |sum f_x| <= mu_s (N_c + A_c) while the corner sticks; sliding, it sits on
that limit opposing the motion. Past the pull-off the corner lifts off.

A corner pushed out of its cone whose sliding equilibrium lies behind it (moving the corner
forward raises the friction excess: a stiff grip turns the object as the corner goes) has no
quasi-static slide: it slides on at once, as the tip's corner snap does, to the first
abscissa where it sticks again, lifts off or another vertex comes down (`slide_snap`).

A corner touch is a failure (`corner_on_substrate`) when the physics says it upsets the
object, not by the plan's phase names: when the fingers push the corner out of its cone and
it slides farther than `CORNER_SLIDE_TOL` (a corner meeting the substrate under stage noise
slides by some 0.06 µm at a fraction of a µN before it is loaded: judged, like the face's
sliding, by the final pose). A corner that sticks is a support: the object may turn on it
(a tumble) and seats when a face comes down flat (within `seat_tol`, as a landing does).
"""

from __future__ import annotations

import math
from typing import Any

from microdex.mechanics.contact import corner_pull_off as mech_corner_pull_off
from microdex.sim.corner_snap import SNAP_BISECT
from microdex.sim.geometry import SimGeometry
from microdex.sim.state import LIFTED, PIVOT, PIVOT_SLIDING, SLIP, STICK, Modes, Sol

CORNER_SLIDE_TOL = 1e-6  # m: a corner sliding farther has upset the object
MAX_ITER = 30
RES_TOL = 1e-11  # residual tolerance relative to k * lref, as in the solver
MAX_DTH = 0.2  # rad: largest Newton step in angle
SNAP_FIRST = 1e-9  # m: first step of the slide snap's scan, doubled up to ...
SNAP_STEP = 2e-6  # m: ... this step, kept up to ...
SNAP_SPAN = 2.0  # ... this many circumradii


def corner_pull_off(g: SimGeometry) -> float:
    """Pull-off of a corner contact, eq. (14) on the strip h x w_c (mechanics.contact)."""
    return mech_corner_pull_off(g.adhesion, g.thickness)


def vertex_offset(g: SimGeometry, v: int, th: float) -> tuple[float, float]:
    """Vertex v relative to the centre in the work frame at angle th."""
    c, s = math.cos(th), math.sin(th)
    return c * g.vx[v] - s * g.vy[v], s * g.vx[v] + c * g.vy[v]


def pivot_x(g: SimGeometry, modes: Modes, sol: Sol) -> float:
    """Abscissa of the pivot vertex on the substrate at the solved pose."""
    return sol.x + vertex_offset(g, modes.pivot, sol.th)[0]


def solve_pivot(g: SimGeometry, modes: Modes, base: list[float], warm: Sol | None) -> Sol | None:
    """Equilibrium on a corner by Newton: unknowns theta (and the corner's abscissa when
    sliding) plus each sliding finger's abscissa; None when none is found or it is unstable.

    Rows: the torque about the corner; when sliding, sum f_x = sigma mu_s (A_c - sum f_y).
    The force rows of `solver.evaluate` (object free) are carried to the pivot by the chain
    rule x = p_x - r_vx(theta), y = level - r_vy(theta).
    """
    from microdex.sim.solver import _lin_solve, evaluate  # the corner builds on the solver

    v, lref = modes.pivot, g.lref
    sliding = modes.sub == PIVOT_SLIDING
    th = modes.ath if warm is None else warm.th
    px = modes.ax
    if sliding and warm is not None:
        px = warm.x + vertex_offset(g, v, warm.th)[0]
    slip = [i for i, fm in enumerate(modes.fingers) if fm.mode == SLIP]
    s_slip = []
    for i in slip:
        fm = modes.fingers[i]
        sw = warm.s[i] if warm is not None and not fm.fresh else math.nan
        s_slip.append(sw if sw == sw else fm.s0)
    free = modes._replace(sub=LIFTED)
    touching = any(fm.mode in (STICK, SLIP) for fm in modes.fingers)
    if not touching and not sliding:  # nothing acts on the massless object: it stays put
        rvx, rvy = vertex_offset(g, v, th)
        return evaluate(g, free, base, px - rvx, g.level - rvy, th, s_slip, False)[0]
    npose = 2 if sliding else 1
    tol = RES_TOL * g.k * lref
    ms = modes.sigma_s * g.mu_s
    a_c = corner_pull_off(g)
    for _ in range(MAX_ITER):
        rvx, rvy = vertex_offset(g, v, th)
        sol, r, j = evaluate(g, free, base, px - rvx, g.level - rvy, th, s_slip, True)
        fx, fy = r[0], r[1]
        n = len(r)
        # columns: d/d(theta lref) turning about the corner, d/dp_x, the finger slips
        cth = [j[i][0] * rvy / lref - j[i][1] * rvx / lref + j[i][2] for i in range(n)]
        cols = [cth] + ([[j[i][0] for i in range(n)]] if sliding else [])
        cols += [[j[i][3 + k] for i in range(n)] for k in range(len(slip))]
        torque = r[2] - (rvx * fy - rvy * fx) / lref
        dtorque = [cols[c][2] - (rvx * cols[c][1] - rvy * cols[c][0]) / lref
                   for c in range(len(cols))]
        dtorque[0] += (rvy * fy + rvx * fx) / (lref * lref)  # the lever turns with theta
        res = [torque]
        jm = [dtorque]
        if sliding:
            res.append(fx + ms * fy - ms * a_c)
            jm.append([cols[c][0] + ms * cols[c][1] for c in range(len(cols))])
        res += r[3:]
        jm += [[cols[c][i] for c in range(len(cols))] for i in range(3, n)]
        if max(abs(x) for x in res) < tol:
            if not slip and not sliding and -jm[0][0] <= 1e-9 * g.k:
                return None  # the turn about the corner is not restrained: unstable
            return sol
        dz = _lin_solve(jm, [-x for x in res], g.k)
        if dz is None:
            return None
        dth = dz[0] / lref
        if abs(dth) > MAX_DTH:
            f = MAX_DTH / abs(dth)
            dz = [d * f for d in dz]
            dth = dz[0] / lref
        th += dth
        if sliding:
            px += dz[1]
        for k in range(len(slip)):
            s_slip[k] += dz[npose + k]
        if not all(math.isfinite(x) for x in (th, px)):
            return None
    return None


def pivot_violations(
    g: SimGeometry, modes: Modes, sol: Sol, prev: Sol, stol: float, dtol: float,
) -> list[tuple[int, str]]:
    """What breaks the corner contact in `sol`: the corner lifts off (N_c < -A_c), a stuck
    corner leaves its cone, a sliding one reverses, another vertex reaches the substrate
    ("land")."""
    fx, fy = sol.force_sum()
    a_c = corner_pull_off(g)
    normal = -fy
    sub = -1
    if normal < -a_c - stol:
        return [(sub, "corner_lift")]
    out: list[tuple[int, str]] = []
    if modes.sub == PIVOT and abs(fx) > g.mu_s * (normal + a_c) + stol:
        out.append((sub, "corner_slide"))
    elif modes.sub == PIVOT_SLIDING:
        moved = pivot_x(g, modes, sol) - pivot_x(g, modes, prev)
        if modes.sigma_s * moved < -1e-5 * dtol:
            out.append((sub, "corner_stop"))
        elif not modes.corner and abs(pivot_x(g, modes, sol) - modes.ax) > CORNER_SLIDE_TOL:
            out.append((sub, "corner_slid"))  # from where this slide began
    c, s = math.cos(sol.th), math.sin(sol.th)
    for w in range(g.n_edges):
        if w != modes.pivot and sol.y + s * g.vx[w] + c * g.vy[w] < g.level - dtol:
            out.append((sub, "land"))
            break
    return out


def touch(
    g: SimGeometry, modes: Modes, at: Sol, t: float, tilt: float,
) -> tuple[Modes, dict[str, Any]]:
    """A held object's lowest vertex meets the substrate (tilted by `tilt`): it now rests on
    that corner, stuck, at the angle of the touch."""
    ys = [at.y + vertex_offset(g, w, at.th)[1] for w in range(g.n_edges)]
    v = min(range(len(ys)), key=ys.__getitem__)
    px = at.x + vertex_offset(g, v, at.th)[0]
    new = modes._replace(sub=PIVOT, ax=px, ay=g.level, ath=at.th, pivot=v, corner=False)
    return new, {"t": t, "kind": "corner_contact", "finger": None, "vertex": v, "tilt": tilt,
                 "x": px}


def slide_snap(
    g: SimGeometry, modes: Modes, ref: Sol, base: list[float], sigma: float, dtol: float,
) -> tuple[Modes, Sol] | None:
    """Where a stuck corner pushed out of its cone in direction `sigma` goes when its
    sliding equilibrium lies behind it; None when the slide has a quasi-static equilibrium
    ahead (or nothing ends it within `SNAP_SPAN` circumradii).

    The stuck corner is moved forward from `ref` (scan, then bisection) to the first
    abscissa where it holds, lifts off (N_c < -A_c, eq. (14)) or another vertex reaches the
    substrate: returns the stuck corner there (or the lifted object) and its equilibrium.
    The cone is tested without force tolerance (`pivot_violations` with stol = 0), so the
    state returned holds within the mode tests' tolerance; `dtol` is their distance one.
    """
    from microdex.sim.solver import solve

    x0 = pivot_x(g, modes, ref)
    slide = modes._replace(sub=PIVOT_SLIDING, sigma_s=sigma, ax=x0, ath=ref.th)
    ahead = solve(g, slide, base, ref)
    if ahead is not None and sigma * (pivot_x(g, slide, ahead) - x0) >= -1e-5 * dtol:
        return None  # a quasi-static slide

    def at(d: float, warm: Sol) -> tuple[Modes, Sol | None, list[tuple[int, str]]]:
        m = modes._replace(sub=PIVOT, ax=x0 + sigma * d, ath=warm.th)
        s = solve(g, m, base, warm)
        if s is None:
            return m, None, []
        return m, s, pivot_violations(g, m, s, ref, 0.0, dtol)

    lo, warm, d = 0.0, ref, SNAP_FIRST
    while d <= SNAP_SPAN * g.lref:
        m, s, v = at(d, warm)
        if s is None:
            return None
        if v != [(-1, "corner_slide")]:  # it holds, lifts or lands: the first such abscissa
            hi = d
            for _ in range(SNAP_BISECT):
                mid = 0.5 * (lo + hi)
                mm, sm, vm = at(mid, warm)
                if sm is None:
                    break
                if vm == [(-1, "corner_slide")]:
                    lo, warm = mid, sm
                else:
                    hi, m, s, v = mid, mm, sm, vm
            if v and v[0][1] == "corner_lift":
                return modes._replace(sub=LIFTED, pivot=-1, corner=False), s
            return m, s
        lo, warm = d, s
        d = d + SNAP_STEP if d >= SNAP_STEP else 2 * d
    return None


def pivot_transition(
    g: SimGeometry, modes: Modes, kind: str, at: Sol, ref: Sol, t: float,
    snapped: tuple[Modes, Sol] | None = None,
) -> tuple[Modes, list[dict[str, Any]]]:
    """Apply one corner mode change `kind` found in `at` (`ref`: last consistent state);
    `snapped`: where `slide_snap` put a corner that slides on at once."""
    fx, fy = at.force_sum()
    a_c = corner_pull_off(g)
    ev: dict[str, Any] = {"t": t, "finger": None, "vertex": modes.pivot}
    if kind == "corner_lift":
        return (modes._replace(sub=LIFTED, pivot=-1, corner=False),
                [{**ev, "kind": "corner_lift", "normal": -fy, "pull_off": a_c}])
    if kind == "corner_slide":
        start = {**ev, "kind": "slip_start", "contact": "corner", "tangential": fx,
                 "limit": g.mu_s * (-fy + a_c), "held": False}
        if snapped is None:
            return modes._replace(sub=PIVOT_SLIDING, sigma_s=1.0 if fx > 0 else -1.0), [start]
        new, s = snapped
        sy = s.force_sum()[1]
        slid = (s.x + vertex_offset(g, modes.pivot, s.th)[0]) - pivot_x(g, modes, ref)
        evs = [start]
        if not modes.corner and abs(slid) > CORNER_SLIDE_TOL:
            if new.sub != LIFTED:
                new = new._replace(corner=True)  # reported once on this corner
            evs.append({**ev, "kind": "corner_on_substrate", "reason": "slip",
                        "tangential": fx, "normal": -fy, "limit": g.mu_s * (-fy + a_c),
                        "slide": slid})
        if new.sub == LIFTED:
            evs.append({**ev, "kind": "corner_lift", "normal": -sy, "pull_off": a_c})
        else:
            evs.append({**ev, "kind": "slip_end", "contact": "corner", "held": False})
        return new, evs
    if kind == "corner_slid":
        return (modes._replace(corner=True),
                [{**ev, "kind": "corner_on_substrate", "reason": "slip", "tangential": fx,
                  "normal": -fy, "limit": g.mu_s * (-fy + a_c),
                  "slide": pivot_x(g, modes, at) - modes.ax}])
    if kind == "corner_stop":  # a sliding corner stops where it is
        px = pivot_x(g, modes, ref)
        return (modes._replace(sub=PIVOT, ax=px, ath=ref.th),
                [{**ev, "kind": "slip_end", "contact": "corner", "held": False}])
    raise AssertionError(kind)


def probe_options(g: SimGeometry, modes: Modes, cur: Sol) -> list[Modes]:
    """The corner's modes the engine's mode search tries from `cur`: stuck, sliding either
    way, lifted."""
    held = modes._replace(ax=pivot_x(g, modes, cur), ay=g.level, ath=cur.th)
    return [held._replace(sub=PIVOT), held._replace(sub=PIVOT_SLIDING, sigma_s=1.0),
            held._replace(sub=PIVOT_SLIDING, sigma_s=-1.0),
            held._replace(sub=LIFTED, pivot=-1, corner=False)]
