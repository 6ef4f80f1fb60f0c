"""The equilibrium solve of `solver.solve` in compiled code, for the substrate's stuck,
sliding and lifted modes with sticking or slipping contacts on edges or vertices (either
fibre law; the corner's modes stay with `corner.solve_pivot`).

`newton` is Newton's method on `solver.evaluate` (the residuals and Jacobian of eq. (4)
generalised: the springs of eq. (1) or the elastica (`spring`, `FibreLaw.spring`), the
rolling of eq. (6), the friction limit T = sigma mu (N + A_fo) of a
sliding contact, the substrate's limit when sliding) with `solver._lin_solve` and the
damping of large rotations, `evaluate` operation for operation, so that it gives the
same bits.
Numba is imported here (and by `fast`) only, when a run starts.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from microdex.kernel_cache import forget_if_callees_changed
from microdex.mechanics.fibre import FibreLaw
from microdex.sim.geometry import SimGeometry
from microdex.sim.modes import dist_tol, force_tol
from microdex.sim.record import N_QUANTITIES
from microdex.sim.solver import MAX_DTH, MAX_ITER, RES_TOL
from microdex.sim.state import FREE, LIFTED, SLIDING, SLIP, STICK, FingerMode, Modes, Sol

IMPORTED = ("microdex.mechanics.fibre", "microdex.sim.geometry", "microdex.kernel_cache",
            "microdex.sim.modes", "microdex.sim.record", "microdex.sim.solver",
            "microdex.sim.state")
"""The modules this one imports from: numba compiles their constants into the kernels"""
forget_if_callees_changed(__file__, IMPORTED)

Arr = NDArray[np.float64]
# columns of a finger's row in `fingers`
MODE, EDGE, VERTEX, S0, TH0, SIGMA = range(6)
# the fibre law's entries of `consts` (after the solver's): the number of cubic pieces (0:
# linear), the law's k, 1 / H^2, the table's step, its last q and dq, then the pieces
LAW_PIECES, LAW_K, LAW_INV_H2, LAW_STEP, LAW_Q_LAST, LAW_DQ_LAST, LAW_CUBICS = range(11, 18)
_ARRAYS: dict[int, tuple[SimGeometry, Arr, Arr, Arr]] = {}
_ROWS: dict[int, tuple[tuple[FingerMode, ...], Arr]] = {}  # `finger_rows`, by the tuple's id


def arrays(g: SimGeometry) -> tuple[Arr, Arr, Arr]:
    """The polygon (rows vx, vy, tx, ty, length), the pull-offs and the constants and
    tolerances of the solver and the mode tests, as arrays (kept per geometry)."""
    got = _ARRAYS.get(id(g))
    if got is None or got[0] is not g:
        if len(_ARRAYS) > 16:
            _ARRAYS.clear()
        consts = np.array([
            g.k, g.radius, g.lref, g.mu, 1.0 if g.worst_case else 0.0, g.level,
            RES_TOL * g.k * g.lref,  # the residual tolerance of `solver.solve`
            1e-10 * g.k**3,  # a singular 3x3 step in `fast._solve`
            force_tol(g), dist_tol(g),
            1e-10 * g.k,  # a singular pivot in `solver._lin_solve`
            *_law_entries(g.law),
        ])
        got = _ARRAYS[id(g)] = (g, np.array([g.vx, g.vy, g.tx, g.ty, g.length]),
                                np.array(g.pull_off), consts)
    return got[1], got[2], got[3]


def _law_entries(law: FibreLaw) -> list[float]:
    """The `LAW_*` entries of `consts`: the elastica's cubic pieces of q(z), or none."""
    t = law.table
    if t is None:
        return [0.0, law.k, 0.0, 0.0, 0.0, 0.0]
    return [float(len(law.pieces)), law.k, 1.0 / (law.length * law.length), t.step, t.q[-1],
            t.dq[-1], *(c for piece in law.pieces for c in piece)]


@njit(cache=True)
def spring(consts: Arr, dx: float, dy: float) -> tuple[float, float, float, float]:
    """`FibreLaw.spring`, operation for operation: the force (fx, fy) of the bending
    d = (dx, dy) and its tangent stiffness df/dd = a I + c d d^T as (fx, fy, a, c); eq. (1)
    for the linear law."""
    k, n = consts[LAW_K], int(consts[LAW_PIECES])
    if n == 0:
        return k * dx, k * dy, k, 0.0
    inv_h2, step = consts[LAW_INV_H2], consts[LAW_STEP]
    x = (dx * dx + dy * dy) * inv_h2 / step
    j = int(x)
    if j < n:
        p = LAW_CUBICS + 4 * j
        c0, c1, c2, c3 = consts[p], consts[p + 1], consts[p + 2], consts[p + 3]
        u = x - j
        q = c0 + u * (c1 + u * (c2 + u * c3))
        dq = (c1 + u * (2 * c2 + 3 * u * c3)) / step
    else:  # beyond the table: its last tangent
        dq = consts[LAW_DQ_LAST]
        q = consts[LAW_Q_LAST] + dq * (x - n) * step
    a = k * q
    return a * dx, a * dy, a, 2 * k * dq * inv_h2


def finger_rows(modes: Modes) -> Arr:
    """The fingers' modes as rows (mode, edge, vertex, s0, th0, sigma), not to be changed: kept
    for the tuple `modes.fingers` (modes changed with `_replace` share it)."""
    fingers = modes.fingers
    got = _ROWS.get(id(fingers))
    if got is not None and got[0] is fingers:
        return got[1]
    if len(_ROWS) > 256:
        _ROWS.clear()
    rows = np.array([[fm.mode, fm.edge, fm.vertex, fm.s0, fm.th0, fm.sigma]
                     for fm in fingers], dtype=float)
    _ROWS[id(fingers)] = (fingers, rows)
    return rows


def to_sol(row: list[float], modes: Modes) -> Sol:
    """A `Sol` from an output row (pose, then each quantity for every finger)."""
    nf = len(modes.fingers)
    sol = Sol(row[0], row[1], row[2], nf)
    for i, fm in enumerate(modes.fingers):
        if fm.mode != FREE:
            (sol.s[i], sol.fx[i], sol.fy[i], sol.cx[i], sol.cy[i], sol.tipx[i], sol.tipy[i],
             sol.N[i], sol.T[i]) = row[3 + i::nf]
    return sol


def solve_general(g: SimGeometry, modes: Modes, base: list[float], x: float, y: float,
                  th: float, s_slip: list[float]) -> Sol | None:
    """The general Newton loop (`newton`; held on the substrate without unknowns, the
    evaluation) from the pose (x, y, th) and the slip abscissae `s_slip`; None when it finds
    no (stable) one."""
    poly, pull_off, consts = arrays(g)
    nf = len(modes.fingers)
    out = np.empty(3 + N_QUANTITIES * nf)
    sub_pull = g.sub_pull_off(modes.sub_edge) if modes.sub == SLIDING else 0.0
    ok = newton(poly, pull_off, consts, finger_rows(modes), modes.sub, modes.sigma_s,
                g.mu_s, sub_pull, np.array(base), x, y, th, np.array(s_slip, dtype=float),
                out)
    return to_sol(out.tolist(), modes) if ok else None


@njit(cache=True)
def largest(r: Arr, n: int) -> float:
    """max(abs(v) for v in r[:n]) as Python's `max` compares (a NaN first is kept)."""
    m = abs(r[0])
    for j in range(1, n):
        if abs(r[j]) > m:
            m = abs(r[j])
    return m


@njit(cache=True)
def stable(a: float, b: float, c: float, d: float, e: float, f: float, gg: float, h: float,
           i: float, scale: float) -> bool:
    """Is -J (symmetric for sticking contacts) positive definite, J = [[a, b, c], [d, e, f],
    [gg, h, i]]? Its leading minors (Sylvester)."""
    a00, a11, a22 = -a, -e, -i
    a01, a02, a12 = -0.5 * (b + d), -0.5 * (c + gg), -0.5 * (f + h)
    tol = 1e-9 * scale
    m2 = a00 * a11 - a01 * a01
    m3 = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) \
        + a02 * (a01 * a12 - a11 * a02)
    return a00 > tol and m2 > tol * scale and m3 > tol * scale * scale


@njit(cache=True)
def _limit(mu: float, worst: bool, n: float, a: float) -> float:
    """`SimGeometry.friction_limit`."""
    if worst:
        return mu * n if n > 0 else 0.0
    return mu * (n + a)


@njit(cache=True)
def _evaluate(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, sigma_s: float,
              mu_s: float, sub_pull: float, base: Arr, x: float, y: float, th: float,
              s_slip: Arr, jac: bool, out: Arr, res: Arr, jm: Arr) -> int:
    """`solver.evaluate`: the residuals into `res`, the Jacobian into `jm` (with `jac`),
    the pose and per-finger values into `out`; returns the number of rows."""
    vx, vy, tx, ty = poly[0], poly[1], poly[2], poly[3]
    rd, lref, mu, worst = consts[1], consts[2], consts[3], consts[4] != 0.0
    nf = len(fingers)
    c, s_ = math.cos(th), math.sin(th)
    lifted = sub == LIFTED
    sliding = sub == SLIDING
    npose = 3 if lifted else (1 if sliding else 0)
    nslip = 0
    for i in range(nf):
        if fingers[i, MODE] == SLIP:
            nslip += 1
    nvar = npose + nslip
    wf0 = wf1 = wf2 = 0.0
    dw = np.zeros((3, nvar))
    slip_rows = np.zeros(nslip)
    slip_jac = np.zeros((nslip, nvar))
    dcol = np.zeros(4, dtype=np.int64)
    dd = np.zeros((4, 4))  # derivatives (dfx, dfy, drx, dry) by the variables in dcol
    out[0], out[1], out[2] = x, y, th
    js = 0  # slip rows so far
    for i in range(nf):
        mode = fingers[i, MODE]
        if mode != STICK and mode != SLIP:
            continue
        stick = mode == STICK
        e = int(fingers[i, EDGE])
        on_vertex = fingers[i, VERTEX] >= 0
        if on_vertex:  # the tip sits at R_d along phi (work frame) from the vertex
            v = int(fingers[i, VERTEX])
            si = fingers[i, S0] if stick else s_slip[js]
            phi = si / rd
            nwx, nwy = math.cos(phi), math.sin(phi)
            twx, twy = -nwy, nwx
            ux, uy = vx[v], vy[v]
        else:
            ox, oy = tx[e], ty[e]
            twx, twy = c * ox - s_ * oy, s_ * ox + c * oy
            nwx, nwy = twy, -twx
            # sticking: rolling without sliding, eq. (6); sliding: an unknown
            si = fingers[i, S0] - rd * (th - fingers[i, TH0]) if stick else s_slip[js]
            ux, uy = vx[e] + si * ox, vy[e] + si * oy
        rx, ry = c * ux - s_ * uy, s_ * ux + c * uy
        tipx, tipy = x + rx + rd * nwx, y + ry + rd * nwy
        bx, by = base[2 * i] - tipx, base[2 * i + 1] - tipy
        fx, fy, ka, kc = spring(consts, bx, by)
        n_i = -(fx * nwx + fy * nwy)
        t_i = fx * twx + fy * twy
        out[3 + i] = si
        out[3 + nf + i], out[3 + 2 * nf + i] = fx, fy
        out[3 + 3 * nf + i], out[3 + 4 * nf + i] = x + rx, y + ry
        out[3 + 5 * nf + i], out[3 + 6 * nf + i] = tipx, tipy
        out[3 + 7 * nf + i], out[3 + 8 * nf + i] = n_i, t_i
        tau = rx * fy - ry * fx
        wf0 += fx
        wf1 += fy
        wf2 += tau / lref
        if not jac:
            if not stick:
                slip_rows[js] = t_i - fingers[i, SIGMA] * _limit(mu, worst, n_i, pull_off[i])
                js += 1
            continue
        kxx, kxy, kyy = ka + kc * bx * bx, kc * bx * by, ka + kc * by * by
        nd = 0
        if lifted:
            dcol[0], dd[0, 0], dd[0, 1], dd[0, 2], dd[0, 3] = 0, -kxx, -kxy, 0.0, 0.0
            dcol[1], dd[1, 0], dd[1, 1], dd[1, 2], dd[1, 3] = 1, -kxy, -kyy, 0.0, 0.0
            if on_vertex:  # the vertex turns with the object, phi does not
                dtx, dty = -ry, rx
                drx, dry = -ry, rx
            elif stick:
                dtx, dty = -ry, rx
                drx, dry = -ry - rd * twx, rx - rd * twy
            else:
                dtx, dty = -ry + rd * twx, rx + rd * twy
                drx, dry = -ry, rx
            dfx, dfy = -(kxx * dtx + kxy * dty), -(kxy * dtx + kyy * dty)
            dcol[2] = 2
            dd[2, 0], dd[2, 1], dd[2, 2], dd[2, 3] = dfx / lref, dfy / lref, drx / lref, \
                dry / lref
            nd = 3
        elif sliding:
            dcol[0], dd[0, 0], dd[0, 1], dd[0, 2], dd[0, 3] = 0, -kxx, -kxy, 0.0, 0.0
            nd = 1
        if not stick:
            dfx, dfy = -(kxx * twx + kxy * twy), -(kxy * twx + kyy * twy)
            dcol[nd] = npose + js
            dd[nd, 0], dd[nd, 1] = dfx, dfy
            if on_vertex:  # d/d(R_d phi): the tip turns about the vertex
                dd[nd, 2], dd[nd, 3] = 0.0, 0.0
            else:
                dd[nd, 2], dd[nd, 3] = twx, twy
            nd += 1
        for q in range(nd):
            col = dcol[q]
            dfx, dfy, drx, dry = dd[q, 0], dd[q, 1], dd[q, 2], dd[q, 3]
            dw[0, col] += dfx
            dw[1, col] += dfy
            dw[2, col] += (drx * fy - dry * fx + rx * dfy - ry * dfx) / lref
        if not stick:
            sg = fingers[i, SIGMA]
            # T - sigma mu (N + A): in the worst case A = 0 and no friction while N <= 0
            mu_i = 0.0 if worst and n_i <= 0 else mu
            a_i = 0.0 if worst else pull_off[i]
            wx, wy = twx + sg * mu_i * nwx, twy + sg * mu_i * nwy
            slip_rows[js] = fx * wx + fy * wy - sg * mu_i * a_i
            for q in range(nd):
                slip_jac[js, dcol[q]] += dd[q, 0] * wx + dd[q, 1] * wy
            dwx, dwy = -nwx + sg * mu_i * twx, -nwy + sg * mu_i * twy  # d w / d angle
            if on_vertex:  # w turns with phi
                slip_jac[js, npose + js] += (fx * dwx + fy * dwy) / rd
            elif lifted:  # w turns with theta
                slip_jac[js, 2] += (fx * dwx + fy * dwy) / lref
            js += 1
    r0 = 0
    if lifted:
        res[0], res[1], res[2] = wf0, wf1, wf2
        if jac:
            jm[:3, :nvar] = dw
        r0 = 3
    elif sliding:  # sum f_x = sigma mu_s (A_so - sum f_y): sliding at the friction limit
        ms = sigma_s * mu_s
        res[0] = wf0 + ms * wf1 - ms * sub_pull
        if jac:
            for j in range(nvar):
                jm[0, j] = dw[0, j] + ms * dw[1, j]
        r0 = 1
    for j in range(nslip):
        res[r0 + j] = slip_rows[j]
        if jac:
            jm[r0 + j, :nvar] = slip_jac[j]
    return r0 + nslip


@njit(cache=True)
def _lin_solve(a: Arr, b: Arr, n: int, singular: float, x: Arr) -> bool:
    """`solver._lin_solve`: Gaussian elimination with partial pivoting of a[:n, :n] x = b
    into `x`; False when a pivot is below `singular`."""
    m = np.empty((n, n + 1))
    m[:, :n] = a[:n, :n]
    m[:, n] = b[:n]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if abs(m[p, c]) < singular:
            return False
        if p != c:
            for j in range(n + 1):
                m[c, j], m[p, j] = m[p, j], m[c, j]
        inv = 1.0 / m[c, c]
        for r in range(c + 1, n):
            f = m[r, c] * inv
            if f != 0.0:
                for j in range(c, n + 1):
                    m[r, j] -= f * m[c, j]
    for c in range(n - 1, -1, -1):
        acc = m[c, n]
        for j in range(c + 1, n):
            acc -= m[c, j] * x[j]
        x[c] = acc / m[c, c]
    return True


@njit(cache=True)
def newton(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, sigma_s: float,
           mu_s: float, sub_pull: float, base: Arr, x: float, y: float, th: float,
           s_slip: Arr, out: Arr) -> bool:
    """Newton on the pose and slip unknowns of `_evaluate`'s residuals (a sticking grasp
    must be stable): True with the equilibrium in `out`, else False."""
    scale, lref, tol, singular = consts[0], consts[2], consts[6], consts[10]
    nf = len(fingers)
    npose = 3 if sub == LIFTED else (1 if sub == SLIDING else 0)
    nslip = len(s_slip)
    res = np.empty(3 + nf)
    jm = np.zeros((3 + nf, 3 + nf))
    if npose == 0 and nslip == 0:  # held on the substrate: nothing to solve
        _evaluate(poly, pull_off, consts, fingers, sub, sigma_s, mu_s, sub_pull, base, x, y,
                  th, s_slip, False, out, res, jm)
        return True
    check = sub == LIFTED and nslip == 0  # a sticking grasp must be stable
    dz = np.empty(3 + nf)
    rhs = np.empty(3 + nf)
    for _ in range(MAX_ITER):
        n = _evaluate(poly, pull_off, consts, fingers, sub, sigma_s, mu_s, sub_pull, base,
                      x, y, th, s_slip, True, out, res, jm)
        if largest(res, n) < tol:
            if not check:
                return True
            return stable(jm[0, 0], jm[0, 1], jm[0, 2], jm[1, 0], jm[1, 1], jm[1, 2],
                          jm[2, 0], jm[2, 1], jm[2, 2], scale)
        for j in range(n):
            rhs[j] = -res[j]
        if not _lin_solve(jm, rhs, n, singular, dz):
            return False
        if npose == 3:  # a large rotation damped to MAX_DTH, the direction kept
            dth = dz[2] / lref
            if abs(dth) > MAX_DTH:
                f = MAX_DTH / abs(dth)
                for j in range(n):
                    dz[j] = dz[j] * f
                dth = dz[2] / lref
            x += dz[0]
            y += dz[1]
            th += dth
        elif npose == 1:
            x += dz[0]
        for j in range(nslip):
            s_slip[j] += dz[npose + j]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            return False
    return False
