"""The stepping loop: equilibrium at every sample, mode changes located by bisection.

From each accepted state the commanded bases are moved linearly to the next sample and the
equilibrium is solved with the current modes. If the solution is inconsistent (see
`modes.violations`), the step is bisected until the first inconsistent instant is known
to `time_tol` (the paper's adaptive sampling near an unstable state); the modes change
there (active-set loop, at most `MAX_SWITCHES` rounds per instant) and the step resumes.
The last consistent state before each change is recorded as an extra sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import product
from typing import Any, Protocol

import numpy as np

from microdex.errors import InputError
from microdex.sim import corner
from microdex.sim.geometry import SimGeometry
from microdex.sim.modes import (
    EventDict,
    face_ends,
    friction_lift,
    settled,
    touch_mode,
    transition,
    violations,
)
from microdex.sim.record import Record
from microdex.sim.solver import solve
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

MAX_SWITCHES = 8  # active-set rounds at one instant
MAX_EVENTS_PER_STEP = 256
MAX_BISECT = 60
RATE_KINDS = frozenset({"slip", "stick", "slide", "stop", "detach"})  # friction-mode choices
PROBE_AFTER = 3  # mode changes in a row at one instant before the modes are searched


class FreeSteps:
    """Which samples need no solve while the object is stuck on the substrate and every
    finger is free: the solution is then the held pose with no forces, consistent unless a
    base touches the object. A sample is clear when every base is beyond the polygon's edge
    lines by more than R_d (plus a margin against rounding), a lower bound of the distance
    that `modes.violations` tests; the other samples take the general path."""

    def __init__(self, g: SimGeometry, b: np.ndarray) -> None:
        self.g = g
        self.bx, self.by = b[:, 0::2], b[:, 1::2]  # (N, fingers)
        # no force can detach or slide the object: zero pull against a non-negative limit
        self.usable = g.adhesion >= 0 and g.mu_s >= 0
        self._masks: dict[tuple[float, float, float], tuple[int, np.ndarray]] = {}
        self._sols: dict[tuple[float, float, float], Sol] = {}

    def clear(self, modes: Modes, j: int) -> int:
        """How many samples from j on are consistent with `modes` (stuck, all free) without
        solving?"""
        if modes.sub != STUCK or not self.usable:
            return 0
        if any(fm.mode != FREE for fm in modes.fingers):
            return 0
        key = (modes.ax, modes.ay, modes.ath)
        got = self._masks.get(key)
        if got is None or j < got[0]:  # (the samples from the first asked on: j only grows)
            got = self._masks[key] = (j, self._far(*key, j))
        ahead = got[1][j - got[0]:]
        return len(ahead) if ahead.all() else int(np.argmin(ahead))

    def sol(self, modes: Modes, nf: int) -> Sol:
        """The solution at the held pose with every finger free (shared: never changed)."""
        key = (modes.ax, modes.ay, modes.ath)
        sol = self._sols.get(key)
        if sol is None:
            sol = self._sols[key] = Sol(*key, nf)
        return sol

    def _far(self, x: float, y: float, th: float, j: int) -> np.ndarray:
        g = self.g
        c, s = math.cos(th), math.sin(th)
        dx, dy = self.bx[j:] - x, self.by[j:] - y
        qx, qy = c * dx + s * dy, -s * dx + c * dy
        plane = np.full(qx.shape, -np.inf)
        for e in range(g.n_edges):
            plane = np.maximum(plane, (qx - g.vx[e]) * g.ty[e] - (qy - g.vy[e]) * g.tx[e])
        margin = g.radius + 1e-6 * g.lref
        far: np.ndarray = np.all(plane > margin, axis=1)
        return far


def _lerp(a: list[float], b: list[float], lam: float) -> list[float]:
    return [u + lam * (v - u) for u, v in zip(a, b, strict=True)]


def _settle(
    g: SimGeometry, modes: Modes, viol: list[Any], sol: Sol | None, ref: Sol,
    base: list[float], t: float, seat_tol: float, rec: Record,
) -> tuple[Modes, Sol, bool]:
    """Change modes at one instant until the solution is consistent (active-set loop).

    Returns the modes, the solution and whether it is consistent."""
    for _ in range(MAX_SWITCHES):
        modes, evs = transition(g, modes, viol, sol, ref, base, t, seat_tol)
        rec.events.extend(evs)
        sol = solve(g, modes, base, ref)
        viol = violations(g, modes, sol, ref, base)
        if not viol and sol is not None:
            return modes, sol, True
    # no consistent set of modes at this instant
    if modes.sub == LIFTED or sol is None:
        modes, evs = transition(g, modes, [(-1, "nosolve")], None, ref, base, t, seat_tol)
        rec.events.extend(evs)
        sol = solve(g, modes, base, ref)
        assert sol is not None
        return modes, sol, True
    return modes, sol, False


def _probe(
    g: SimGeometry, modes: Modes, cur: Sol, b0: list[float], b1: list[float], lam: float,
    dt: float, t0: float, time_tol: float, rec: Record,
) -> tuple[Modes, Sol, float] | None:
    """Search the stick/slip modes of the contacts (and the substrate's stuck/sliding/lifted
    mode) that stay consistent over a short probe step from `cur`, fewest changes first;
    None when there is none."""
    lam_p = min(1.0, lam + max(1e-3, 50 * time_tol / dt))
    bp = _lerp(b0, b1, lam_p)
    contacts = [i for i, fm in enumerate(modes.fingers) if fm.mode != FREE]
    options = []
    for i in contacts:
        e, v = modes.fingers[i].edge, modes.fingers[i].vertex
        snap = touch_mode(g, cur, bp[2 * i], bp[2 * i + 1])._replace(fresh=False)
        options.append([FingerMode(STICK, e, cur.s[i], cur.th, 0.0, False, v),
                        FingerMode(SLIP, e, cur.s[i], cur.th, 1.0, False, v),
                        FingerMode(SLIP, e, cur.s[i], cur.th, -1.0, False, v)])
        if (snap.edge, snap.vertex) != (e, v):  # the tip snaps onto the nearest other side
            options[-1].append(snap)
    held = modes._replace(ax=cur.x, ay=cur.y, ath=cur.th)
    if modes.sub >= PIVOT:
        subs = corner.probe_options(g, modes, cur)
    elif modes.sub in (STUCK, SLIDING):
        subs = [held._replace(sub=STUCK), held._replace(sub=SLIDING, sigma_s=1.0),
                held._replace(sub=SLIDING, sigma_s=-1.0), held._replace(sub=LIFTED),
                *(face_ends(g, held, cur) if g.peel else [])]  # peeled onto a face's end
    else:
        subs = [modes]

    def changes(c: tuple[Modes, tuple[FingerMode, ...]]) -> int:
        n = 0
        for i, fm in zip(contacts, c[1], strict=True):
            old = modes.fingers[i]
            n += 10 if (fm.edge, fm.vertex) != (old.edge, old.vertex) else fm.mode != old.mode
        return n + (c[0].sub != modes.sub)

    combos = sorted(product(subs, product(*options)), key=changes)
    t = t0 + lam * dt
    later: tuple[Modes, Sol] | None = None
    for sub, combo in combos:
        fingers = list(modes.fingers)
        for i, fm in zip(contacts, combo, strict=True):
            fingers[i] = fm
        m = sub._replace(fingers=tuple(fingers))
        sp = solve(g, m, bp, cur)
        if sp is None:
            continue
        viol = violations(g, m, sp, cur, bp)
        if not viol:
            _probe_events(g, modes, m, cur, t, rec)
            return m, sp, lam_p
        if later is None and not any(kind in RATE_KINDS for _, kind in viol):
            later = m, sp  # consistent friction modes; a geometric change follows
    if later is None:
        return None
    m = later[0]
    _probe_events(g, modes, m, cur, t, rec)
    s0 = solve(g, m, _lerp(b0, b1, lam), cur)
    return (m, s0, lam) if s0 is not None else None


def _probe_events(g: SimGeometry, old: Modes, new: Modes, cur: Sol, t: float, rec: Record) -> None:
    """Events for the mode changes chosen by `_probe`."""
    held = old.sub == LIFTED
    for i, (a, b) in enumerate(zip(old.fingers, new.fingers, strict=True)):
        if (a.edge, a.vertex) != (b.edge, b.vertex):  # snapped past a corner
            left = sum(1 for f in new.fingers if f.mode != FREE) - 1
            rec.events.append({"t": t, "kind": "contact_lost", "finger": i + 1,
                               "normal": cur.N[i], "pull_off": g.pull_off[i],
                               "reason": "snap", "held": held, "contacts_left": left})
            rec.events.append({"t": t, "kind": "contact_made", "finger": i + 1,
                               "edge": None if b.vertex >= 0 else b.edge,
                               **({"vertex": b.vertex} if b.vertex >= 0 else
                                  {"abscissa": b.s0})})
        if a.mode == SLIP and (b.mode != SLIP or b.sigma != a.sigma):
            rec.events.append({"t": t, "kind": "slip_end", "finger": i + 1, "held": held})
        if b.mode == SLIP and (a.mode != SLIP or b.sigma != a.sigma):
            n = cur.N[i]
            rec.events.append({"t": t, "kind": "slip_start", "finger": i + 1, "normal": n,
                               "tangential": cur.T[i], "limit": g.friction_limit(i, n),
                               "held": held, "lift": friction_lift(g, cur, i)})
    if old.sub == new.sub and old.sigma_s == new.sigma_s:
        return
    if old.sub == SLIDING:
        rec.events.append({"t": t, "kind": "slip_end", "finger": None,
                           "contact": "substrate", "held": False})
    if new.sub == SLIDING:
        rec.events.append({"t": t, "kind": "slip_start", "finger": None,
                           "contact": "substrate", "held": False})
    elif new.sub == LIFTED:
        rec.events.append({"t": t, "kind": "substrate_detach", "finger": None,
                           "pull": cur.force_sum()[1],
                           "pull_off": g.sub_pull_off(old.sub_edge)})


def _give_up(
    g: SimGeometry, modes: Modes, cur: Sol, base: list[float], t: float, seat_tol: float,
    rec: Record,
) -> tuple[Modes, Sol]:
    """No consistent continuation of the step: a held object is lost; one on the substrate
    is put at the end of the step with its current modes (or, failing that, lost too)."""
    if modes.sub != LIFTED:
        s = solve(g, modes, base, cur)
        if s is not None:
            return modes, s
    modes, evs = transition(g, modes, [(-1, "nosolve")], None, cur, base, t, seat_tol)
    rec.events.extend(evs)
    s = solve(g, modes, base, cur)
    assert s is not None
    return modes, s


class Stop(Protocol):
    """Says when a run may end early (`simulate.FailureWatch`): called after each sample
    with the events so far; `first` answers for a run of samples that added no event."""

    def __call__(self, events: list[EventDict], t: float) -> bool: ...

    def first(self, events: list[EventDict], ts: Sequence[float]) -> int | None: ...


def _kept(stop: Stop | None, rec: Record, ts: Sequence[float]) -> tuple[int, bool]:
    """How many of the samples at `ts` (with no new events) a run keeps, and whether it
    stops there: as if `stop` were asked after each, the samples added one by one."""
    q = None if stop is None else stop.first(rec.events, ts)
    return (len(ts), False) if q is None else (q + 1, True)


def run(
    g: SimGeometry, t: list[float], barr: np.ndarray, pose0: tuple[float, float, float],
    rest_edge: int, time_tol: float, seat_tol: float,
    stop: Stop | None = None,
) -> Record:
    """Simulate the sampled bases `barr` (N, 2 fingers) from the object at rest at `pose0`;
    return the record.

    `stop(events, t)`, called after each sample, ends the run early when it returns True.
    """
    return Run(g, pose0, rest_edge, time_tol, seat_tol, stop).extend(t, barr)


class Run:
    """`run` for samples that arrive piece by piece (a twin's truth, read between moves):
    `extend(t, barr)` appends samples after the last and simulates them, going on exactly
    where the last call stopped (the loop is causal), so that the record is the one `run`
    makes of all the samples at once (tests/test_sim_growing.py)."""

    def __init__(self, g: SimGeometry, pose0: tuple[float, float, float], rest_edge: int,
                 time_tol: float, seat_tol: float, stop: Stop | None = None) -> None:
        self._start = (g, pose0, rest_edge, time_tol, seat_tol, stop)
        self.t: list[float] = []
        self.barr = np.empty((0, 0))
        self.rec = Record(self.barr)
        self.stopped = False  # `stop` ended the run: later samples are not simulated
        self._at: tuple[Modes, Sol, int] | None = None  # the modes and solution at sample j

    def extend(self, t: Sequence[float], barr: np.ndarray) -> Record:
        """Simulate the samples at times `t` (after the last) of bases `barr` (n, 2 fingers);
        the record of every sample so far."""
        if len(t) != len(barr):
            raise InputError("barr", len(barr), f"must have one row per time ({len(t)})")
        if not len(t):
            return self.rec
        self.t.extend(t)
        self.barr = np.concatenate([self.barr, barr]) if len(self.barr) else np.asarray(barr)
        self.rec.grown(self.barr)
        if not self.stopped:
            self._step()
        return self.rec

    def _first(self) -> tuple[Modes, Sol, int]:
        """The object at rest at sample 0, its modes settled."""
        g, pose0, rest_edge, _, seat_tol, _ = self._start
        rec, t = self.rec, self.t
        first: list[float] = self.barr[0].tolist()
        modes = Modes(tuple(FingerMode() for _ in range(len(first) // 2)), STUCK, 0.0, *pose0,
                      rest_edge)
        sol = solve(g, modes, first, None)
        assert sol is not None
        viol = violations(g, modes, sol, sol, first)
        if viol:
            modes, sol, ok = _settle(g, modes, viol, sol, sol, first, t[0], seat_tol, rec)
            if not ok:
                rec.unresolved.append(t[0])
        modes = settled(modes)
        rec.add(t[0], sol, modes, 0)
        return modes, sol, 0

    def _step(self) -> None:
        """The stepping loop, from the last sample simulated to the last of `self.t` (a plain
        loop: as a generator it made a simulation 7-10 % slower in CPython 3.11)."""
        g, _, _, time_tol, seat_tol, stop = self._start
        t, barr, rec = self.t, self.barr, self.rec
        modes, sol, j = self._at or self._first()
        nf = len(modes.fingers)
        free = FreeSteps(g, barr)
        from microdex.sim import fast  # here, not at import: it loads numba

        block = fast.BlockGeometry(g, barr)
        while j + 1 < len(t):
            j += 1
            n = free.clear(modes, j)
            if n:  # stuck, fingers free and far: the held pose, no forces
                sol = free.sol(modes, nf)
                kept, stopped = _kept(stop, rec, t[j:j + n])
                rec.add_many(t[j:j + kept], sol, modes, j)
                if stopped:
                    break
                j += n - 1
                continue
            if fast.blockable(modes):  # a held grasp: compiled steps
                rows, last = fast.run_block(block, modes, j, sol)
                if last is not None:
                    modes, sol, n = settled(modes), last, len(rows)
                    kept, stopped = _kept(stop, rec, t[j:j + n])
                    rec.add_many(t[j:j + kept], rows[:kept], modes, j)
                    if stopped:
                        break
                    j += n - 1
                    continue
            b0, b1 = barr[j - 1].tolist(), barr[j].tolist()
            t0, dt = t[j - 1], t[j] - t[j - 1]
            lam = 0.0
            cur = sol
            done = False
            chatter = 0  # mode changes in a row at (nearly) the same instant
            idle = 0  # searches in a row that changed nothing
            for _attempt in range(MAX_EVENTS_PER_STEP):
                if modes.sub == DROPPED:
                    new = solve(g, modes, b1, cur)
                    assert new is not None
                    cur, done = new, True
                    break
                new_sol = solve(g, modes, b1, cur)
                viol = violations(g, modes, new_sol, cur, b1)
                if not viol:
                    assert new_sol is not None
                    cur, done = new_sol, True
                    break
                if chatter >= PROBE_AFTER:  # modes chatter at one instant: try them all
                    probed = _probe(g, modes, cur, b0, b1, lam, dt, t0, time_tol, rec)
                    if probed is None:
                        break
                    idle = idle + 1 if probed[0] == modes and probed[2] == lam else 0
                    if idle >= 2:  # the search keeps the modes and the step cannot go on
                        break
                    modes, cur, lam = probed
                    chatter = 0
                    if lam >= 1.0:
                        done = True
                        break
                    continue
                lo, hi = lam, 1.0
                sol_lo, sol_hi, v_hi = cur, new_sol, viol
                halved = 0
                if fast.blockable(modes):  # the same halvings, compiled
                    lo, hi, sol_lo, sol_hi, halved, moved = fast.run_bisect(
                        block, modes, b0, b1, lam, dt, time_tol, cur, new_sol)
                    if moved:
                        v_hi = violations(g, modes, sol_hi, cur, _lerp(b0, b1, hi))
                for _ in range(MAX_BISECT - halved):
                    if (hi - lo) * dt <= time_tol:
                        break
                    mid = 0.5 * (lo + hi)
                    bm = _lerp(b0, b1, mid)
                    sm = solve(g, modes, bm, sol_lo)
                    vm = violations(g, modes, sm, cur, bm)
                    if vm:
                        hi, sol_hi, v_hi = mid, sm, vm
                    else:
                        assert sm is not None
                        lo, sol_lo = mid, sm
                if lo > lam:
                    rec.add(t0 + lo * dt, sol_lo, modes, _lerp(b0, b1, lo))
                bh = _lerp(b0, b1, hi)
                n_events = len(rec.events)
                new_modes, new_cur, ok = _settle(g, modes, v_hi, sol_hi, sol_lo, bh, t0 + hi * dt,
                                                 seat_tol, rec)
                if not ok:  # undo, and search the modes from the last consistent state instead
                    del rec.events[n_events:]
                    cur, lam, chatter = sol_lo, lo, PROBE_AFTER
                    continue
                modes, cur = settled(new_modes), new_cur
                chatter = chatter + 1 if (hi - lam) * dt <= 4 * time_tol else 0
                lam = hi
                if lam >= 1.0:
                    done = True
                    break
            if not done:
                modes, cur = _give_up(g, modes, cur, b1, t0 + lam * dt, seat_tol, rec)
                if modes.sub != DROPPED:
                    rec.unresolved.append(t[j])
            sol = cur
            modes = settled(modes)
            rec.add(t[j], sol, modes, j)
            if stop is not None and stop(rec.events, t[j]):
                break
        else:
            self._at = (modes, sol, j)  # out of samples: `extend` brings more
            return
        self.stopped = True
