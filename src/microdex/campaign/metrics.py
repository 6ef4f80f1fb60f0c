"""What a campaign records of one simulated trial, computed from its `Trace`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from microdex.model import FINGER_COUNT
from microdex.sim import Trace

__all__ = ["friction_margins", "trace_metrics"]


def friction_margins(
    trace: Trace, friction: float, pull_offs: Sequence[float]
) -> np.ndarray:
    """Friction margin mu (N + A_fo) - |T| (N) of each finger at each sample, NaN unless the
    contact sticks and pushes (N >= 0) while the object is held off the substrate: (N, 3).
    A finger pulled beyond N = 0 is letting go (its cone closes at the pull-off, and the
    simulator does not count that slip as a failure), so it is left out.

    The contact normal is n = (F - C) / |F - C| (the tip centre sits at C + R_d n), so
    N = -f.n and |T| = |f x n| with f the force of the finger on the object.
    """
    d = trace.tip - trace.contact
    dist = _length(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = d / dist[..., None]
    f = trace.force
    normal = -(f[..., 0] * n[..., 0] + f[..., 1] * n[..., 1])
    tang = np.abs(f[..., 0] * n[..., 1] - f[..., 1] * n[..., 0])
    a = np.asarray(pull_offs, dtype=float)[None, :]
    margin = friction * (normal + a) - tang
    held = (trace.substrate == "lifted")[:, None]
    ok = (trace.mode == "stick") & held & np.isfinite(margin) & (dist > 0) & (normal >= 0)
    return np.where(ok, margin, np.nan)


def _length(v: np.ndarray) -> np.ndarray:
    """Lengths of the 2-vectors along the last axis: sqrt(x x + y y), the same bits as
    `np.linalg.norm(v, axis=-1)` without its slow reduction over a short axis."""
    x, y = v[..., 0], v[..., 1]
    out: np.ndarray = np.sqrt(x * x + y * y)
    return out


def _phase_at(trace: Trace, t: float) -> str | None:
    """Name of the (first) plan phase holding time t."""
    for p in trace.phases:
        if float(p["t_start"]) <= t <= float(p["t_end"]):
            return str(p["name"])
    return None


def trace_metrics(trace: Trace, friction: float, pull_offs: Sequence[float]) -> dict[str, Any]:
    """Outcome, cause, failure time, finger and phase, final pose error (µm, deg), peak force of
    each finger (µN), smallest friction margin over stuck, pushing contacts while held (µN)."""
    o = trace.outcome
    row: dict[str, Any] = {
        "success": bool(o.success),
        "cause": o.cause,
        "failure_t": math.nan if o.failure is None else float(o.failure.t),
        "failure_finger": None if o.failure is None else o.failure.finger,
        "failure_phase": None if o.failure is None else _phase_at(trace, o.failure.t),
    }
    if o.pose_error is None:
        row["pose_error_um"] = row["angle_error_deg"] = math.nan
    else:
        dx, dy, dth = o.pose_error
        row["pose_error_um"] = math.hypot(dx, dy) * 1e6
        row["angle_error_deg"] = math.degrees(dth)
    peak = (_length(trace.force).max(axis=0) if len(trace.t)
            else np.zeros(FINGER_COUNT))
    for i in range(FINGER_COUNT):
        row[f"peak_force{i + 1}_uN"] = float(peak[i]) * 1e6
    m = friction_margins(trace, friction, pull_offs)
    row["min_friction_margin_uN"] = (float(np.nanmin(m)) * 1e6 if np.isfinite(m).any()
                                     else math.nan)
    row["events"] = len(trace.events)
    return row
