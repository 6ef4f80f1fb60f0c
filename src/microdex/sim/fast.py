"""Samples stepped in compiled code: consecutive samples with the same modes (the substrate
stuck, sliding or lifted; every contact on an edge, sticking or slipping) solved and checked
without returning to Python for each; and the stage noise's recursion (`recursion`).

`block` repeats, sample after sample, what `engine.run` does with such modes: the solve of
`solver.solve` (`_solve`, Newton on the pose with the closed-form 3x3 step for a lifted
object whose contacts all stick; else `fast_solve.newton`: the springs of eq. (1) or the
elastica, the rolling of eq. (6), the equilibrium of eq. (4), with the operations of
`solver.evaluate` in the same order, so the same bits) warm-started from the previous
sample, then the tests of `modes.violations`
(contact lost, off the edge, Coulomb cone with adhesion, slip reversal, the substrate's
pull-off of eq. (14), friction limit and moment (a face that may peel), sliding stopped,
landing). It stops at the first sample that is not plainly consistent, or where a free tip
comes within R_d of an edge line (the exact distance test is Python's), and leaves that
sample to the general path. Either fibre law (`fast_solve.spring`).

Numba is imported by this module and `fast_solve` only, which `engine.run` imports when a run
starts: `import microdex` does not load it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from microdex.kernel_cache import forget_if_callees_changed
from microdex.sim.engine import MAX_BISECT
from microdex.sim.fast_solve import (
    EDGE,
    MODE,
    S0,
    SIGMA,
    TH0,
    Arr,
    arrays,
    finger_rows,
    newton,
    spring,
    stable,
    to_sol,
)
from microdex.sim.fast_solve import IMPORTED as SOLVE_IMPORTED
from microdex.sim.geometry import SimGeometry
from microdex.sim.record import N_QUANTITIES, sol_row
from microdex.sim.solver import MAX_DTH, MAX_ITER
from microdex.sim.state import (
    DROPPED,
    FREE,
    LIFTED,
    PIVOT,
    SLIDING,
    SLIP,
    STICK,
    STUCK,
    Modes,
    Sol,
)

IMPORTED = (*SOLVE_IMPORTED, "microdex.sim.engine", "microdex.sim.fast_solve")
"""The modules this one imports from, and those fast_solve's kernels (compiled into these,
with their constants) import from"""
forget_if_callees_changed(__file__, IMPORTED)


class BlockGeometry:
    """The geometry's arrays (`fast_solve.arrays`) and the commanded bases, (N, 2 fingers);
    the output rows of `block`, allocated once (`rows`)."""

    def __init__(self, g: SimGeometry, bases: Arr) -> None:
        self.g = g
        self.poly, self.pull_off, self.consts = arrays(g)
        self.bases = bases
        nf = bases.shape[1] // 2
        self._blank = np.full(3 + N_QUANTITIES * nf, np.nan)
        self._blank[3 + nf:3 + 3 * nf] = 0.0  # a free finger's force, as in `Sol`
        self._rows = np.empty((len(bases), len(self._blank)))
        self._rows[:] = self._blank
        self._dirty = 0  # the leading rows that may have been written since blanked

    def rows(self, n: int) -> Arr:
        """The first n output rows, blank (NaN, a free finger's zero force)."""
        self._rows[:self._dirty] = self._blank
        self._dirty = n
        return self._rows[:n]

    def written(self, n: int) -> None:
        """`block` wrote (at most) the first n rows of the last `rows`."""
        self._dirty = min(self._dirty, n)


def blockable(modes: Modes) -> bool:
    """Are the modes those `block` and `bisect` step: the substrate stuck, sliding or lifted
    (then with at least two contacts), every contact on an edge, none `fresh`?"""
    if modes.sub == DROPPED or modes.sub >= PIVOT:
        return False
    held = 0
    for fm in modes.fingers:
        if fm.vertex >= 0 or fm.fresh:
            return False
        held += fm.mode != FREE
    return held >= 2 or modes.sub != LIFTED


def solve_stick(g: SimGeometry, modes: Modes, base: list[float], x: float, y: float,
                th: float) -> Sol | None:
    """One solve (`_solve`) from (x, y, th) of a lifted object whose contacts, two or
    more, all stick on edges."""
    poly, _, consts = arrays(g)
    out = np.empty(3 + N_QUANTITIES * len(modes.fingers))
    if not _solve(poly, consts, finger_rows(modes), np.array(base), x, y, th, out):
        return None
    return to_sol(out.tolist(), modes)


def run_block(bg: BlockGeometry, modes: Modes, j0: int, warm: Sol) -> tuple[Arr, Sol | None]:
    """The solutions of samples j0, j0 + 1, ... while they are consistent with `modes`
    (`blockable`, none `fresh`), each solved from the one before (`warm` first): their rows
    (`record.sol_row`) and the last as a `Sol` (None when j0 is not consistent)."""
    out = bg.rows(len(bg.bases) - j0)
    held = np.array([modes.ax, modes.ay, modes.ath, modes.sigma_s,
                     bg.g.sub_pull_off(modes.sub_edge), bg.g.mu_s,
                     float(modes.sub_edge if bg.g.peel else -1)])
    n = block(bg.poly, bg.pull_off, bg.consts, finger_rows(modes), modes.sub, held, bg.bases,
              j0, np.array(sol_row(warm)), out)
    bg.written(n + 1)  # the rows kept and the one that was not consistent
    return out[:n].copy(), (to_sol(out[n - 1].tolist(), modes) if n else None)


def run_bisect(bg: BlockGeometry, modes: Modes, b0: list[float], b1: list[float],
               lam: float, dt: float, time_tol: float, cur: Sol,
               hi_sol: Sol | None) -> tuple[float, float, Sol, Sol | None, int, bool]:
    """`engine.run`'s bisection of the step from b0 (at `lam`) to b1 (`blockable` modes),
    compiled: (lo, hi, the solutions there, the halvings done, whether hi moved). `cur`
    is the solution at lam, `hi_sol` the one at the end of the step."""
    nf = len(modes.fingers)
    held = np.array([modes.ax, modes.ay, modes.ath, modes.sigma_s,
                     bg.g.sub_pull_off(modes.sub_edge), bg.g.mu_s,
                     float(modes.sub_edge if bg.g.peel else -1)])
    span = np.array([lam, 1.0, dt, time_tol])
    start = np.array(sol_row(cur))
    lo_row, hi_row = start.copy(), np.empty(3 + N_QUANTITIES * nf)
    done = bisect(bg.poly, bg.pull_off, bg.consts, finger_rows(modes), modes.sub, held,
                  np.array(b0), np.array(b1), span, start, lo_row, hi_row)
    lo, hi = float(span[0]), float(span[1])
    sol_lo = cur if lo == lam else to_sol(lo_row.tolist(), modes)
    if hi == 1.0:
        return lo, hi, sol_lo, hi_sol, done, False
    sol_hi = None if math.isnan(hi_row[0]) else to_sol(hi_row.tolist(), modes)
    return lo, hi, sol_lo, sol_hi, done, True


@njit(cache=True)
def _residual(poly: Arr, consts: Arr, fingers: Arr, base: Arr, x: float, y: float, th: float,
              out: Arr, jac: bool) -> tuple[float, ...]:
    """`solver.evaluate` for a lifted object whose contacts all stick on edges, written out:
    the residual and the Jacobian's six entries; the pose and the per-finger values into
    `out`."""
    vx, vy, tx, ty = poly[0], poly[1], poly[2], poly[3]
    rd, lref = consts[1], consts[2]
    nf = len(fingers)
    c, s_ = math.cos(th), math.sin(th)
    sfx = sfy = stau = 0.0
    j00 = j01 = j11 = j02 = j12 = j22 = 0.0
    out[0], out[1], out[2] = x, y, th
    for i in range(nf):
        if fingers[i, MODE] != STICK:
            continue
        e = int(fingers[i, EDGE])
        ox, oy = tx[e], ty[e]
        twx, twy = c * ox - s_ * oy, s_ * ox + c * oy
        si = fingers[i, S0] - rd * (th - fingers[i, TH0])  # rolling without sliding, eq. (6)
        ux, uy = vx[e] + si * ox, vy[e] + si * oy
        rx, ry = c * ux - s_ * uy, s_ * ux + c * uy
        tipx, tipy = x + rx + rd * twy, y + ry - rd * twx
        bx, by = base[2 * i] - tipx, base[2 * i + 1] - tipy  # the bending
        fx, fy, ka, kc = spring(consts, bx, by)
        out[3 + i] = si
        out[3 + nf + i], out[3 + 2 * nf + i] = fx, fy
        out[3 + 3 * nf + i], out[3 + 4 * nf + i] = x + rx, y + ry
        out[3 + 5 * nf + i], out[3 + 6 * nf + i] = tipx, tipy
        out[3 + 7 * nf + i] = -(fx * twy - fy * twx)
        out[3 + 8 * nf + i] = fx * twx + fy * twy
        sfx += fx
        sfy += fy
        stau += rx * fy - ry * fx
        if jac:  # df = -K dtip; a sticking tip moves as the material point: dtip/dth = (-ry, rx)
            kxx, kxy, kyy = ka + kc * bx * bx, kc * bx * by, ka + kc * by * by
            ktx, kty = kxy * rx - kxx * ry, kyy * rx - kxy * ry
            j00 -= kxx
            j01 -= kxy
            j11 -= kyy
            j02 -= ktx
            j12 -= kty
            drx, dry = -ry - rd * twx, rx - rd * twy
            j22 += drx * fy - dry * fx - rx * kty + ry * ktx
    return sfx, sfy, stau / lref, j00, j01, j02 / lref, j11, j12 / lref, j22 / (lref * lref)


@njit(cache=True)
def _largest3(r0: float, r1: float, r2: float) -> float:
    """max(abs(r0), abs(r1), abs(r2)) as Python's `max` compares (a NaN first is kept)."""
    m = abs(r0)
    if abs(r1) > m:
        m = abs(r1)
    if abs(r2) > m:
        m = abs(r2)
    return m


@njit(cache=True)
def _solve(poly: Arr, consts: Arr, fingers: Arr, base: Arr, x: float, y: float, th: float,
           out: Arr) -> bool:
    """Newton on the pose of a lifted object whose contacts all stick on edges (the common
    grasp), with the closed-form 3x3 step: True with the stable equilibrium in `out`,
    else False. After a step the residual is usually converged: it is tested without the
    Jacobian, stability judged on the Jacobian of the step."""
    scale, lref, tol, singular = consts[0], consts[2], consts[6], consts[7]
    for it in range(MAX_ITER):
        r0, r1, r2, a, b, c, e, f, i = _residual(poly, consts, fingers, base, x, y, th, out,
                                                 True)
        if _largest3(r0, r1, r2) < tol:
            return stable(a, b, c, b, e, f, c, f, i, scale)
        # Cramer's rule for the step -J^-1 r, J = [[a, b, c], [d, e, f], [gg, h, i]] (symmetric)
        d, gg, h = b, c, f
        c1, c2, c3 = e * i - f * h, f * gg - d * i, d * h - e * gg
        det = a * c1 + b * c2 + c * c3
        if abs(det) < singular:
            return False
        q0, q1, q2 = -r0, -r1, -r2
        dz0 = (q0 * c1 + b * (f * q2 - q1 * i) + c * (q1 * h - e * q2)) / det
        dz1 = (a * (q1 * i - f * q2) + q0 * (f * gg - d * i) + c * (d * q2 - q1 * gg)) / det
        dz2 = (a * (e * q2 - q1 * h) + b * (q1 * gg - d * q2) + q0 * (d * h - e * gg)) / det
        dth = dz2 / lref  # a large rotation damped to MAX_DTH, the direction kept
        if abs(dth) > MAX_DTH:
            fac = MAX_DTH / abs(dth)
            dz0, dz1, dz2 = dz0 * fac, dz1 * fac, dz2 * fac
            dth = dz2 / lref
        x += dz0
        y += dz1
        th += dth
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            return False
        if it < MAX_ITER - 1:
            r0, r1, r2 = _residual(poly, consts, fingers, base, x, y, th, out, False)[:3]
            if _largest3(r0, r1, r2) < tol:
                return stable(a, b, c, b, e, f, c, f, i, scale)
    return False


@njit(cache=True)
def _touch(poly: Arr, consts: Arr, dx: float, dy: float, c: float, s: float) -> int:
    """Does a free tip at (dx, dy) from the object's centre (work frame; c, s: the cosine
    and sine of its angle) overlap the object, as `modes.violations` tests it (its
    `base_distance` below R_d less the distance tolerance): 1 yes, 0 no, -1 too close to
    tell (`geometry.nearest_edge`'s distance, a hypot and a tie rule between edges, may
    differ from this one by a few ulps and ties: left to Python)."""
    vx, vy, tx, ty, length = poly[0], poly[1], poly[2], poly[3], poly[4]
    rd, lref, dtol = consts[1], consts[2], consts[9]
    qx, qy = c * dx + s * dy, -s * dx + c * dy
    best = -math.inf  # `geometry.plane_distance`
    for e in range(len(vx)):
        d = (qx - vx[e]) * ty[e] - (qy - vy[e]) * tx[e]
        if d > best:
            best = d
    if best >= rd:
        return 0
    if best <= 0.0:  # inside: `nearest_edge` returns this plane distance
        return 1 if best < rd - dtol else 0
    near = math.inf
    for e in range(len(vx)):
        sa = min(max((qx - vx[e]) * tx[e] + (qy - vy[e]) * ty[e], 0.0), length[e])
        near = min(near, math.hypot(qx - vx[e] - sa * tx[e], qy - vy[e] - sa * ty[e]))
    slack = 1e-12 * rd + len(vx) * 1e-9 * lref  # rounding, and the ties `nearest_edge` breaks
    if near - slack >= rd - dtol:
        return 0
    if near + slack < rd - dtol:
        return 1
    return -1


@njit(cache=True)
def _consistent(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, held: Arr,
                base: Arr, row: Arr, prev: Arr) -> int:
    """Does `modes.violations` find nothing (1) or something (0) in the solution `row` (the
    modes of `block`; `prev`: the start of the step)? -1: it cannot be told here (a free
    tip's distance to the object within rounding of the touch threshold)."""
    vx, vy, length = poly[0], poly[1], poly[4]
    rd, lref, mu, worst, level = consts[1], consts[2], consts[3], consts[4], consts[5]
    ftol, dtol = consts[8], consts[9]
    rtol = 1e-5 * dtol  # slip reversal
    nf = len(fingers)
    x, y, th = row[0], row[1], row[2]
    c, s = math.cos(th), math.sin(th)
    unsure = False
    for i in range(nf):
        mode = fingers[i, MODE]
        if mode == FREE:
            touch = _touch(poly, consts, base[2 * i] - x, base[2 * i + 1] - y, c, s)
            if touch == 1:
                return 0
            unsure = unsure or touch < 0
            continue
        n, t, a = row[3 + 7 * nf + i], row[3 + 8 * nf + i], pull_off[i]
        if n < -a - ftol:
            return 0
        si = row[3 + i]
        if si < -dtol or si > length[int(fingers[i, EDGE])] + dtol:
            return 0
        if mode == STICK:
            worst_limit = mu * n if n > 0 else 0.0  # `SimGeometry.friction_limit`
            if abs(t) > (worst_limit if worst != 0.0 else mu * (n + a)) + ftol:
                return 0
        elif prev[3 + i] == prev[3 + i] and (worst == 0.0 or n > 0):
            ds = si - prev[3 + i]  # the slip part of the motion (rolling moves it -R_d dth)
            ds += rd * (th - prev[2])
            if fingers[i, SIGMA] * ds < -rtol:
                return 0
    if sub == LIFTED:
        if y - lref < level - dtol:  # `modes.world_vertices_y`
            low = math.inf
            for v in range(len(vx)):
                h = y + s * vx[v] + c * vy[v]
                if h < low:
                    low = h
            if low < level - dtol:
                return 0
        return -1 if unsure else 1
    fx = fy = stol = 0.0  # `Sol.force_sum` and `modes.sum_tol`
    for i in range(nf):
        fx += row[3 + nf + i]
        fy += row[3 + 2 * nf + i]
        stol += abs(row[3 + nf + i]) + abs(row[3 + 2 * nf + i])
    stol = ftol + 1e-6 * stol
    a_so, mu_s = held[4], held[5]
    if fy > a_so + stol:
        return 0
    e = int(held[6])  # the face's edge when it can peel (`modes.face_moment` against
    if e >= 0:  # `modes.face_moment_limit`), else -1
        f = (e + 1) % len(vx)
        ux, uy = 0.5 * (vx[e] + vx[f]), 0.5 * (vy[e] + vy[f])
        mx, my = x + c * ux - s * uy, y + s * ux + c * uy
        moment = 0.0
        for i in range(nf):
            fxi, fyi = row[3 + nf + i], row[3 + 2 * nf + i]
            if fxi != 0.0 or fyi != 0.0:
                moment += (row[3 + 3 * nf + i] - mx) * fyi - (row[3 + 4 * nf + i] - my) * fxi
        if abs(moment) > (a_so - fy + stol) * 0.5 * length[e]:
            return 0
    if sub == STUCK and abs(fx) > mu_s * (a_so - fy) + stol:
        return 0
    if sub == SLIDING and held[3] * (x - prev[0]) < -rtol:
        return 0
    return -1 if unsure else 1


@njit(cache=True)
def _solve_at(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, held: Arr,
              base: Arr, warm: Arr, s_slip: Arr, row: Arr) -> bool:
    """`solver.solve` for the modes of `block` at `base`, from the solution `warm` (a row):
    True with the (stable) equilibrium in `row`."""
    if sub == LIFTED and len(s_slip) == 0:
        return _solve(poly, consts, fingers, base, warm[0], warm[1], warm[2], row)
    q = 0  # the start of `solver.solve`: the held pose, or the previous solution
    for i in range(len(fingers)):
        if fingers[i, MODE] == SLIP:  # a slip goes on from where it was
            sw = warm[3 + i]
            s_slip[q] = sw if sw == sw else fingers[i, S0]
            q += 1
    if sub == STUCK:
        x0, y0, th0 = held[0], held[1], held[2]
    elif sub == SLIDING:
        x0, y0, th0 = warm[0], held[1], held[2]
    else:
        x0, y0, th0 = warm[0], warm[1], warm[2]
    return newton(poly, pull_off, consts, fingers, sub, held[3], held[5], held[4], base, x0,
                  y0, th0, s_slip, row)


@njit(cache=True)
def _n_slip(fingers: Arr) -> int:
    n = 0
    for i in range(len(fingers)):
        if fingers[i, MODE] == SLIP:
            n += 1
    return n


@njit(cache=True)
def block(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, held: Arr,
          bases: Arr, j0: int, warm: Arr, out: Arr) -> int:
    """Solve samples j0, j0 + 1, ... into the rows of `out` while each is consistent, each
    from the one before (`warm`, a row, first); return how many were. `held`: the held pose
    (x, y, theta), sigma_s, the substrate's pull-off and friction, and the face's edge when
    it can peel (else -1)."""
    nf = len(fingers)
    prev = warm.copy()
    s_slip = np.empty(_n_slip(fingers))
    n = 0
    for j in range(j0, len(bases)):
        row = out[j - j0]
        if not _solve_at(poly, pull_off, consts, fingers, sub, held, bases[j], prev, s_slip,
                         row):
            break
        if _consistent(poly, pull_off, consts, fingers, sub, held, bases[j], row, prev) != 1:
            break
        prev[:3] = row[:3]
        prev[3:3 + nf] = row[3:3 + nf]
        n += 1
    return n


@njit(cache=True)
def bisect(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, sub: int, held: Arr,
           b0: Arr, b1: Arr, span: Arr, cur: Arr, lo_row: Arr, hi_row: Arr) -> int:
    """The bisection of `engine.run` within a step from b0 to b1: `span` holds lo, hi, dt,
    time_tol (lo and hi updated), `cur` the step's start, `lo_row` the solution at lo (the
    warm start, updated), `hi_row` receives the solution at hi (NaN pose: none). Returns
    the number of halvings done; it stops early (for Python to go on) at a midpoint it
    cannot judge."""
    lo, hi, dt, time_tol = span[0], span[1], span[2], span[3]
    s_slip = np.empty(_n_slip(fingers))
    base = np.empty(len(b0))
    row = np.empty(len(lo_row))
    done = 0
    for _ in range(MAX_BISECT):
        if (hi - lo) * dt <= time_tol:
            break
        mid = 0.5 * (lo + hi)
        for q in range(len(b0)):  # `engine._lerp`
            base[q] = b0[q] + mid * (b1[q] - b0[q])
        row[3:] = np.nan  # a free finger's values, as in `Sol`
        row[3 + len(fingers):3 + 3 * len(fingers)] = 0.0
        if not _solve_at(poly, pull_off, consts, fingers, sub, held, base, lo_row, s_slip,
                         row):
            hi = mid
            hi_row[:] = np.nan
        else:
            ok = _consistent(poly, pull_off, consts, fingers, sub, held, base, row, cur)
            if ok < 0:
                break
            if ok == 1:
                lo = mid
                lo_row[:] = row
            else:
                hi = mid
                hi_row[:] = row
        done += 1
    span[0], span[1] = lo, hi
    return done


@njit(cache=True)
def recursion(rho: Arr, scale: Arr, kick: Arr) -> Arr:
    """e[0] = kick[0], e[t] = rho[t - 1] e[t - 1] + scale[t - 1] kick[t], per column (the
    Ornstein-Uhlenbeck error of `perturb.travel_correlated_error`)."""
    err = np.empty_like(kick)
    for a in range(kick.shape[1]):
        e = kick[0, a]
        err[0, a] = e
        for t in range(1, kick.shape[0]):
            e = rho[t - 1, a] * e + scale[t - 1, a] * kick[t, a]
            err[t, a] = e
    return err
