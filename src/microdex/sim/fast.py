"""The held grasp stepped in compiled code: consecutive samples of a lifted object whose
contacts all stick on edges (the common grasp), solved and checked without returning to
Python for each sample; and the stage noise's recursion (`recursion`).

`stick_block` repeats, sample after sample, what `engine.run` does with such modes: the
Newton solve of `solver._solve_stick3` (the same operations in the same order, so the same
bits: the springs of eq. (1), the rolling of eq. (6), the equilibrium of eq. (4))
warm-started from the previous sample, then the tests of `modes.violations` (contact lost,
off the edge, Coulomb cone with adhesion, landing). It stops at the first sample that is not
plainly consistent, or where a free tip comes within R_d of an edge line (the exact distance
test is Python's), and leaves that sample to the general path. Linear springs only.

Numba is imported by this module only, which `engine.run` imports when a run starts:
`import microdex` does not load it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from microdex.sim.fast_solve import Arr, arrays, stable, to_sol
from microdex.sim.geometry import SimGeometry
from microdex.sim.record import N_QUANTITIES
from microdex.sim.solver import MAX_DTH, MAX_ITER
from microdex.sim.state import FREE, LIFTED, SLIP, STICK, Modes, Sol


class BlockGeometry:
    """The geometry's arrays (`fast_solve.arrays`) and the commanded bases, (N, 2 fingers)."""

    def __init__(self, g: SimGeometry, bases: Arr) -> None:
        self.poly, self.pull_off, self.consts = arrays(g)
        self.bases = bases


def blockable(modes: Modes) -> bool:
    """Are the modes those `stick_block` steps: lifted, at least two contacts, each sticking
    on an edge (the modes of `solver._solve_stick3`)?"""
    if modes.sub != LIFTED:
        return False
    held = 0
    for fm in modes.fingers:
        if fm.mode == SLIP or fm.vertex >= 0:
            return False
        held += fm.mode != FREE
    return held >= 2


def _finger_rows(modes: Modes) -> Arr:
    """The fingers as rows (sticking, edge, s0, th0) for the kernels below."""
    return np.array([[fm.mode == STICK, max(fm.edge, 0), fm.s0, fm.th0]
                     for fm in modes.fingers], dtype=float)


def solve_stick(g: SimGeometry, modes: Modes, base: list[float], x: float, y: float,
                th: float) -> Sol | None:
    """`solver._solve_stick3` compiled: one solve from (x, y, th) (`blockable` modes)."""
    poly, _, consts = arrays(g)
    out = np.empty(3 + N_QUANTITIES * len(modes.fingers))
    if not _solve(poly, consts, _finger_rows(modes), np.array(base), x, y, th, out):
        return None
    return to_sol(out.tolist(), modes)


def run_block(bg: BlockGeometry, modes: Modes, j0: int, warm: Sol) -> tuple[Arr, Sol | None]:
    """The solutions of samples j0, j0 + 1, ... while they are consistent with `modes`
    (`blockable`), each solved from the one before (`warm` first): their rows
    (`record.sol_row`) and the last as a `Sol` (None when j0 is not consistent)."""
    nf = len(modes.fingers)
    fingers = _finger_rows(modes)
    out = np.full((len(bg.bases) - j0, 3 + N_QUANTITIES * nf), np.nan)
    out[:, 3 + nf:3 + 3 * nf] = 0.0  # a free finger's force, as in `Sol`
    n = stick_block(bg.poly, bg.pull_off, bg.consts, fingers, bg.bases, j0,
                    warm.x, warm.y, warm.th, out)
    return out[:n], (to_sol(out[n - 1].tolist(), modes) if n else None)


@njit(cache=True)
def _residual(poly: Arr, consts: Arr, fingers: Arr, base: Arr, x: float, y: float, th: float,
              out: Arr, jac: bool) -> tuple[float, ...]:
    """`solver._eval_stick3` (linear springs): the residual and the Jacobian's six entries;
    the pose and the per-finger values into `out`."""
    vx, vy, tx, ty = poly[0], poly[1], poly[2], poly[3]
    k, rd, lref = consts[0], consts[1], consts[2]
    nf = len(fingers)
    c, s_ = math.cos(th), math.sin(th)
    sfx = sfy = stau = 0.0
    j00 = j01 = j11 = j02 = j12 = j22 = 0.0
    out[0], out[1], out[2] = x, y, th
    for i in range(nf):
        if fingers[i, 0] == 0.0:
            continue
        e = int(fingers[i, 1])
        ox, oy = tx[e], ty[e]
        twx, twy = c * ox - s_ * oy, s_ * ox + c * oy
        si = fingers[i, 2] - rd * (th - fingers[i, 3])  # rolling without sliding, eq. (6)
        ux, uy = vx[e] + si * ox, vy[e] + si * oy
        rx, ry = c * ux - s_ * uy, s_ * ux + c * uy
        tipx, tipy = x + rx + rd * twy, y + ry - rd * twx
        bx, by = base[2 * i] - tipx, base[2 * i + 1] - tipy  # the bending
        fx, fy, ka, kc = k * bx, k * by, k, 0.0  # eq. (1)
        out[3 + i] = si
        out[3 + nf + i], out[3 + 2 * nf + i] = fx, fy
        out[3 + 3 * nf + i], out[3 + 4 * nf + i] = x + rx, y + ry
        out[3 + 5 * nf + i], out[3 + 6 * nf + i] = tipx, tipy
        out[3 + 7 * nf + i] = -(fx * twy - fy * twx)
        out[3 + 8 * nf + i] = fx * twx + fy * twy
        sfx += fx
        sfy += fy
        stau += rx * fy - ry * fx
        if jac:  # as in `solver._eval_stick3`, term for term (the same bits)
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
    """`solver._solve_stick3`: True with the stable equilibrium in `out`, else False."""
    scale, lref, tol, singular = consts[0], consts[2], consts[6], consts[7]
    for it in range(MAX_ITER):
        r0, r1, r2, a, b, c, e, f, i = _residual(poly, consts, fingers, base, x, y, th, out,
                                                 True)
        if _largest3(r0, r1, r2) < tol:
            return stable(a, b, c, b, e, f, c, f, i, scale)
        # `solver._solve3` on [[a, b, c], [d, e, f], [gg, h, i]] (symmetric)
        d, gg, h = b, c, f
        c1, c2, c3 = e * i - f * h, f * gg - d * i, d * h - e * gg
        det = a * c1 + b * c2 + c * c3
        if abs(det) < singular:
            return False
        q0, q1, q2 = -r0, -r1, -r2
        dz0 = (q0 * c1 + b * (f * q2 - q1 * i) + c * (q1 * h - e * q2)) / det
        dz1 = (a * (q1 * i - f * q2) + q0 * (f * gg - d * i) + c * (d * q2 - q1 * gg)) / det
        dz2 = (a * (e * q2 - q1 * h) + b * (q1 * gg - d * q2) + q0 * (d * h - e * gg)) / det
        dth = dz2 / lref  # `solver._damped`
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
def _consistent(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, base: Arr,
                row: Arr) -> bool:
    """`modes.violations` finds nothing in the solution `row` (lifted, sticking on edges),
    and no free tip is within R_d of an edge line (False: for Python to decide)."""
    vx, vy, tx, ty, length = poly[0], poly[1], poly[2], poly[3], poly[4]
    rd, lref, mu, worst, level = consts[1], consts[2], consts[3], consts[4], consts[5]
    ftol, dtol = consts[8], consts[9]
    nf = len(fingers)
    x, y, th = row[0], row[1], row[2]
    c, s = math.cos(th), math.sin(th)
    for i in range(nf):
        if fingers[i, 0] == 0.0:  # free: `modes.base_distance`'s lower bound
            dx, dy = base[2 * i] - x, base[2 * i + 1] - y
            qx, qy = c * dx + s * dy, -s * dx + c * dy
            best = -math.inf
            for e in range(len(vx)):
                d = (qx - vx[e]) * ty[e] - (qy - vy[e]) * tx[e]
                if d > best:
                    best = d
            if not best >= rd:
                return False
            continue
        n, t, a = row[3 + 7 * nf + i], row[3 + 8 * nf + i], pull_off[i]
        if n < -a - ftol:
            return False
        si = row[3 + i]
        if si < -dtol or si > length[int(fingers[i, 1])] + dtol:
            return False
        worst_limit = mu * n if n > 0 else 0.0  # `SimGeometry.friction_limit`
        if abs(t) > (worst_limit if worst != 0.0 else mu * (n + a)) + ftol:
            return False
    if y - lref < level - dtol:  # `modes.world_vertices_y`
        low = math.inf
        for v in range(len(vx)):
            h = y + s * vx[v] + c * vy[v]
            if h < low:
                low = h
        if low < level - dtol:
            return False
    return True


@njit(cache=True)
def stick_block(poly: Arr, pull_off: Arr, consts: Arr, fingers: Arr, bases: Arr, j0: int,
                x: float, y: float, th: float, out: Arr) -> int:
    """Solve samples j0, j0 + 1, ... into the rows of `out` while each is consistent;
    return how many were."""
    n = 0
    for j in range(j0, len(bases)):
        row = out[j - j0]
        if not _solve(poly, consts, fingers, bases[j], x, y, th, row):
            break
        if not _consistent(poly, pull_off, consts, fingers, bases[j], row):
            break
        x, y, th = row[0], row[1], row[2]
        n += 1
    return n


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
