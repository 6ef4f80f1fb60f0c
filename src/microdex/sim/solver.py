"""Equilibrium of the massless object for given contact modes: Newton on pose and slip unknowns.

Generalises the paper's P = -K^-1 F_ext, eq. (20): the finger springs f_i = k (B_i - F_i)
(eq. (1)) act at the contact points; sticking tips roll without sliding, so the contact
abscissa follows s = s0 - R_d (theta - theta0) (the drift of eq. (6)); sliding tips add
their abscissa as an unknown and the equation T = sigma mu (N + A_fo).

With the elastica (`SimGeometry.law`) the springs are f_i = F(|d_i|) d_i / |d_i| with the
tangent stiffness of the tabulated law in the Jacobian; the linear law keeps f = k d.

Unknowns (at most 3 + 3): the pose (x, y, theta) when lifted, x alone when sliding on the
substrate, nothing when stuck to it, plus s_i per sliding finger. The Jacobian is analytic.
`evaluate` is the residual and Jacobian in pure-Python floats (the corner's modes build on
it); `solve`'s Newton loops run compiled with its operations (`fast`, `fast_solve`).
Angles and torques are scaled by the object's circumradius so every Jacobian entry is ~k.
"""

from __future__ import annotations

import math

from microdex.sim.geometry import SimGeometry
from microdex.sim.state import FREE, LIFTED, PIVOT, SLIDING, SLIP, STICK, Modes, Sol

MAX_ITER = 30
RES_TOL = 1e-11  # residual tolerance, relative to k * lref (about 1e-14 N for paper_220)
MAX_DTH = 0.2  # largest Newton step in angle (rad)


def _lin_solve(a: list[list[float]], b: list[float], scale: float) -> list[float] | None:
    """Gaussian elimination with partial pivoting; None when a pivot is below 1e-10 * scale."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        if abs(m[p][c]) < 1e-10 * scale:
            return None
        if p != c:
            m[c], m[p] = m[p], m[c]
        inv = 1.0 / m[c][c]
        for r in range(c + 1, n):
            f = m[r][c] * inv
            if f != 0.0:
                mr, mc = m[r], m[c]
                for j in range(c, n + 1):
                    mr[j] -= f * mc[j]
    x = [0.0] * n
    for c in range(n - 1, -1, -1):
        acc = m[c][n]
        for j in range(c + 1, n):
            acc -= m[c][j] * x[j]
        x[c] = acc / m[c][c]
    return x


def evaluate(
    g: SimGeometry, modes: Modes, base: list[float], x: float, y: float, th: float,
    s_slip: list[float], jac: bool,
) -> tuple[Sol, list[float], list[list[float]]]:
    """Residuals (and Jacobian) of equilibrium at a trial pose; also the per-finger forces.

    Rows: force x, force y, torque / lref when lifted (eq. (4) generalised); the substrate
    friction limit when sliding; T - sigma mu (N + A_fo) per sliding finger.
    """
    k, rd, lref = g.k, g.radius, g.lref
    linear, spring = g.linear, g.law.spring
    nf = len(modes.fingers)
    sol = Sol(x, y, th, nf)
    c, s_ = math.cos(th), math.sin(th)
    lifted = modes.sub == LIFTED
    sliding = modes.sub == SLIDING
    npose = 3 if lifted else (1 if sliding else 0)
    slip_idx = [i for i, fm in enumerate(modes.fingers) if fm.mode == SLIP]
    nvar = npose + len(slip_idx)
    col_s = {i: npose + j for j, i in enumerate(slip_idx)}
    # accumulators: rows of the wrench (3) and their derivatives by variable
    wf = [0.0, 0.0, 0.0]
    dw = [[0.0] * nvar for _ in range(3)]
    slip_rows: list[float] = []
    slip_jac: list[list[float]] = []
    mu, worst = g.mu, g.worst_case
    for i, fm in enumerate(modes.fingers):
        if fm.mode != STICK and fm.mode != SLIP:
            continue
        e = fm.edge
        on_vertex = fm.vertex >= 0
        if on_vertex:
            # contact on a vertex: the tip sits at R_d along phi (work frame) from it
            v = fm.vertex
            si = fm.s0 if fm.mode == STICK else s_slip[slip_idx.index(i)]
            phi = si / rd
            nwx, nwy = math.cos(phi), math.sin(phi)
            twx, twy = -nwy, nwx
            ux, uy = g.vx[v], g.vy[v]
        else:
            ox, oy = g.tx[e], g.ty[e]
            twx, twy = c * ox - s_ * oy, s_ * ox + c * oy  # tangent in W
            nwx, nwy = twy, -twx  # outward normal in W
            # sticking: rolling without sliding, eq. (6); sliding: an unknown
            si = fm.s0 - rd * (th - fm.th0) if fm.mode == STICK else s_slip[slip_idx.index(i)]
            ux, uy = g.vx[e] + si * ox, g.vy[e] + si * oy
        rx, ry = c * ux - s_ * uy, s_ * ux + c * uy  # contact point relative to the centre
        tipx, tipy = x + rx + rd * nwx, y + ry + rd * nwy
        bx, by = base[2 * i] - tipx, base[2 * i + 1] - tipy  # the bending
        if linear:
            fx, fy, ka, kc = k * bx, k * by, k, 0.0  # eq. (1)
        else:
            fx, fy, ka, kc = spring(bx, by)  # tangent stiffness ka I + kc b b^T
        sol.s[i] = si
        sol.fx[i], sol.fy[i] = fx, fy
        sol.cx[i], sol.cy[i] = x + rx, y + ry
        sol.tipx[i], sol.tipy[i] = tipx, tipy
        sol.N[i] = -(fx * nwx + fy * nwy)
        sol.T[i] = fx * twx + fy * twy
        tau = rx * fy - ry * fx
        wf[0] += fx
        wf[1] += fy
        wf[2] += tau / lref
        if not jac:
            if fm.mode == SLIP:
                slip_rows.append(sol.T[i] - fm.sigma * g.friction_limit(i, sol.N[i]))
            continue
        # derivatives (df_x, df_y, dr_x, dr_y) by each variable; df = -K dtip
        kxx, kxy, kyy = ka + kc * bx * bx, kc * bx * by, ka + kc * by * by
        derivs: list[tuple[int, float, float, float, float]] = []
        if lifted:
            derivs.append((0, -kxx, -kxy, 0.0, 0.0))
            derivs.append((1, -kxy, -kyy, 0.0, 0.0))
            # theta, scaled: d/d(theta*lref)
            if on_vertex:  # the vertex turns with the object, phi does not
                dtx, dty = -ry, rx
                drx, dry = -ry, rx
            elif fm.mode == STICK:
                dtx, dty = -ry, rx
                drx, dry = -ry - rd * twx, rx - rd * twy
            else:
                dtx, dty = -ry + rd * twx, rx + rd * twy
                drx, dry = -ry, rx
            dfx, dfy = -(kxx * dtx + kxy * dty), -(kxy * dtx + kyy * dty)
            derivs.append((2, dfx / lref, dfy / lref, drx / lref, dry / lref))
        elif sliding:
            derivs.append((0, -kxx, -kxy, 0.0, 0.0))
        if fm.mode == SLIP:
            dfx, dfy = -(kxx * twx + kxy * twy), -(kxy * twx + kyy * twy)
            if on_vertex:  # d/d(R_d phi): the tip turns about the vertex
                derivs.append((col_s[i], dfx, dfy, 0.0, 0.0))
            else:
                derivs.append((col_s[i], dfx, dfy, twx, twy))
        for col, dfx, dfy, drx, dry in derivs:
            dw[0][col] += dfx
            dw[1][col] += dfy
            dw[2][col] += (drx * fy - dry * fx + rx * dfy - ry * dfx) / lref
        if fm.mode == SLIP:
            sg = fm.sigma
            # T - sigma mu (N + A): in the worst case A = 0 and no friction while N <= 0
            mu_i = 0.0 if worst and sol.N[i] <= 0 else mu
            a_i = 0.0 if worst else g.pull_off[i]
            wx, wy = twx + sg * mu_i * nwx, twy + sg * mu_i * nwy
            slip_rows.append(fx * wx + fy * wy - sg * mu_i * a_i)
            row = [0.0] * nvar
            for col, dfx, dfy, _drx, _dry in derivs:
                row[col] += dfx * wx + dfy * wy
            dwx, dwy = -nwx + sg * mu_i * twx, -nwy + sg * mu_i * twy  # d w / d angle
            if on_vertex:  # w turns with phi
                row[col_s[i]] += (fx * dwx + fy * dwy) / rd
            elif lifted:  # w turns with theta
                row[2] += (fx * dwx + fy * dwy) / lref
            slip_jac.append(row)
    res: list[float] = []
    jm: list[list[float]] = []
    if lifted:
        res = wf[:]
        jm = dw if jac else []
    elif sliding:
        # sum f_x = sigma mu_s (A_so - sum f_y): sliding at the friction limit
        ms = modes.sigma_s * g.mu_s
        res = [wf[0] + ms * wf[1] - ms * g.sub_pull_off(modes.sub_edge)]
        if jac:
            jm = [[dw[0][j] + ms * dw[1][j] for j in range(nvar)]]
    res.extend(slip_rows)
    if jac:
        jm.extend(slip_jac)
    return sol, res, jm


def solve(g: SimGeometry, modes: Modes, base: list[float], warm: Sol | None) -> Sol | None:
    """Equilibrium for the given modes, by Newton from `warm`; None if none is found or stable.

    Stuck on the substrate the pose is the held one (`modes.ax, ay, ath`); sliding frees x;
    on a corner the object turns about it (`corner.solve_pivot`).
    """
    if modes.sub >= PIVOT:
        from microdex.sim.corner import solve_pivot  # it builds on `evaluate`

        return solve_pivot(g, modes, base, warm)
    if modes.sub == LIFTED:
        if warm is None:
            x, y, th = modes.ax, modes.ay, modes.ath
        else:
            x, y, th = warm.x, warm.y, warm.th
        held, edges_stick = 0, True  # the common grasp first: sticking on edges only
        for fm in modes.fingers:
            held += fm.mode != FREE
            edges_stick = edges_stick and fm.mode != SLIP and fm.vertex < 0
        if edges_stick:
            if held < 2:
                return None  # one spring cannot hold a free object: no stable grasp
            from microdex.sim.fast import solve_stick  # closed-form 3x3 steps, compiled

            return solve_stick(g, modes, base, x, y, th)
    elif modes.sub == SLIDING:
        x = modes.ax if warm is None else warm.x
        y, th = modes.ay, modes.ath
    else:
        x, y, th = modes.ax, modes.ay, modes.ath
    slip = [i for i, fm in enumerate(modes.fingers) if fm.mode == SLIP]
    s_slip = []
    for i in slip:
        fm = modes.fingers[i]
        sw = warm.s[i] if warm is not None and not fm.fresh else math.nan
        s_slip.append(sw if sw == sw else fm.s0)  # a fresh slip starts where it was
    from microdex.sim.fast_solve import solve_general  # the Newton loop, compiled

    if modes.sub == LIFTED and sum(1 for fm in modes.fingers if fm.mode != FREE) < 2:
        return None  # one spring cannot hold a free object: no stable grasp
    return solve_general(g, modes, base, x, y, th, s_slip)
