"""The paper's Fig. 11 claims, measured on a simulated trace (paper §IV.D, DESIGN.md §2).

Each measure compares a number computed from the trace's forces with the paper's value:
the grip at pick-up (F_grasping, eq. (3)), the y-force of each pick-up finger at
detachment (half the pull-off, eq. (14)), the grip during the rotations (F_r) and the
peak on the staying finger when the new one lands during a regrasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from microdex.planning import GaitRegrasp, Phase, Plan
from microdex.sim import Trace
from microdex.viz.series import phase_mask, phase_spans

GRIP_TOL = 0.05  # issue 4: peak grip at pick-up within 5 % of 450 µN
DETACH_TOL = 0.10  # y-force peak at detachment within 10 % of half the pull-off
ROTATION_TOL = 0.10  # grip during rotation within 10 % of F_r


@dataclass(frozen=True)
class Measure:
    """One measured figure (SI, `unit`) against the paper's `reference`.

    `low`/`high` give the range when the figure is a range; `ok` is None when the trace
    has nothing to measure (e.g. the object was never lifted).
    """

    name: str
    finger: int | None
    value: float
    reference: float
    unit: str
    criterion: str
    ok: bool | None
    low: float | None = None
    high: float | None = None


def fig11_measures(trace: Trace, plan: Plan) -> list[Measure]:
    """The Fig. 11 figures of `trace`, with the pick-up pair and regrasps of `plan.gait`."""
    scene = plan.scene
    phases = phase_spans(trace.phases) or phase_spans(plan.phases)
    pickup = plan.gait.pickup
    if not pickup:
        pickup = next((p.fingers for p in phases if p.name == "grasp"), ())
    grasp_force = float(plan.gait.grasp_force or scene.task.grasp_force or math.nan)
    f_r = scene.task.rotation_force
    half = scene.substrate_pull_off() / 2
    out: list[Measure] = []
    grip = phase_mask(trace.t, phases, "grasp", "lift")
    normal = normal_forces(trace)
    for f in pickup:
        v = _peak(normal[grip, f - 1])
        out.append(_within("peak grip (normal) force at pick-up", f, v, grasp_force, GRIP_TOL,
                           "F_grasping, eq. (3)"))
    detach = trace.events_of("substrate_detach")
    for f in pickup:
        v = _peak(trace.force[trace.t <= detach[0].t, f - 1, 1]) if detach else math.nan
        out.append(_within("y-force peak at detachment", f, v, half, DETACH_TOL,
                           "half the pull-off, eq. (14)"))
    rot = phase_mask(trace.t, phases, "rotate")
    held = trace.mode[rot] != "free"
    mags = np.linalg.norm(trace.force[rot], axis=2)[held]
    out.append(_range("grip force during the rotations", mags, f_r, ROTATION_TOL))
    out += _regrasp_peaks(trace, phases, pickup, plan.gait.regrasps, f_r,
                          grasp_force)
    return out


def normal_forces(trace: Trace) -> np.ndarray:
    """N = −f·n per sample and finger (N, 3), n = (tip − contact)/R_d the outward normal;
    NaN out of contact."""
    d = trace.tip - trace.contact
    n = d / np.linalg.norm(d, axis=2, keepdims=True)
    return np.asarray(-(trace.force * n).sum(axis=2))


def _regrasp_peaks(trace: Trace, phases: tuple[Phase, ...], pickup: tuple[int, ...],
                   regrasps: tuple[GaitRegrasp, ...], f_r: float, limit: float) -> list[Measure]:
    """Peak |f| of the staying finger in each regrasp window (Fig. 11: the peak on finger 2
    when finger 1 lands); it must exceed F_r yet stay below F_grasping."""
    windows = _windows(phases, "regrasp")
    holding = set(pickup)
    out = []
    for swap, (t0, t1) in zip(regrasps, windows, strict=False):
        staying = sorted(holding - {swap.replaces})
        holding = (holding - {swap.replaces}) | {swap.new}
        sel = (trace.t >= t0) & (trace.t <= t1)
        for f in staying:
            v = _peak(np.linalg.norm(trace.force[sel, f - 1], axis=1))
            ok = None if math.isnan(v) else bool(f_r < v < limit)
            out.append(Measure(f"peak on the staying finger as finger {swap.new} lands",
                               f, v, f_r, "N", f"> F_r and < F_grasping = {limit * 1e6:.4g} µN",
                               ok))
    return out


def _windows(phases: tuple[Phase, ...], prefix: str) -> list[tuple[float, float]]:
    """Consecutive phases whose names start with `prefix`, merged into time windows."""
    out: list[tuple[float, float]] = []
    last = False
    for p in phases:
        hit = p.name.startswith(prefix)
        if hit and last:
            out[-1] = (out[-1][0], p.t_end)
        elif hit:
            out.append((p.t_start, p.t_end))
        last = hit
    return out


def _peak(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def _within(name: str, finger: int | None, v: float, ref: float, tol: float,
            what: str) -> Measure:
    ok = None if math.isnan(v) or math.isnan(ref) else bool(abs(v - ref) <= tol * ref)
    return Measure(name, finger, v, ref, "N", f"within {tol:.0%} of {what}", ok)


def _range(name: str, x: np.ndarray, ref: float, tol: float) -> Measure:
    if x.size == 0:
        return Measure(name, None, math.nan, ref, "N", f"within {tol:.0%} of F_r", None)
    lo, hi = float(x.min()), float(x.max())
    ok = bool(abs(lo - ref) <= tol * ref and abs(hi - ref) <= tol * ref)
    return Measure(name, None, float(np.median(x)), ref, "N", f"within {tol:.0%} of F_r", ok,
                   lo, hi)
