"""Plan trajectories for a station: conversion to actuator axes and validation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from microdex.model import FINGER_COUNT
from microdex.station.errors import TrajectoryError
from microdex.station.station import Station

ACCELERATION_TOLERANCE = 0.10
"""Relative slack on finite-difference accelerations of a sampled plan."""


@dataclass(frozen=True)
class ActuatorTrajectory:
    """Commanded actuator positions `q` (N, 6) at times `t` (N,), station axis order."""

    t: np.ndarray
    q: np.ndarray
    labels: tuple[str, ...]

    def at(self, times: np.ndarray | float) -> np.ndarray:
        """Linearly interpolated positions (len(times), 6), clamped to the ends."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        return np.stack([np.interp(ts, self.t, self.q[:, j]) for j in range(self.q.shape[1])],
                        axis=1)

    @property
    def duration(self) -> float:
        """Time span (s)."""
        return float(self.t[-1] - self.t[0])


def plan_arrays(plan: Any, base: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """(t, base) from arrays or from an object with `.samples.t` and `.samples.base`."""
    if base is None:
        samples = getattr(plan, "samples", None)
        if samples is None or not hasattr(samples, "t") or not hasattr(samples, "base"):
            raise TrajectoryError("plan: expected arrays (t, base) or an object with "
                                  ".samples.t and .samples.base")
        plan, base = samples.t, samples.base
    try:
        t = np.asarray(plan, dtype=float)
        b = np.asarray(base, dtype=float)
    except (TypeError, ValueError) as e:
        raise TrajectoryError(f"plan: samples are not numeric ({e})") from None
    if t.ndim != 1 or t.size < 2:
        raise TrajectoryError(f"samples.t: shape {t.shape} must be (N,) with N >= 2")
    if b.shape != (t.size, FINGER_COUNT, 2):
        raise TrajectoryError(f"samples.base: shape {b.shape} must be "
                              f"({t.size}, {FINGER_COUNT}, 2)")
    if not np.all(np.isfinite(t)):
        raise TrajectoryError("samples.t: contains a non-finite value")
    bad = np.argwhere(~np.isfinite(b))
    if bad.size:
        k, f, d = bad[0]
        raise TrajectoryError(f"samples.base: finger {f + 1} {'xy'[d]} at t = {t[k]:.4f} s "
                              f"is not finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise TrajectoryError(f"samples.t: not strictly increasing at index {k + 1} "
                              f"(t = {t[k + 1]!r} s after {t[k]!r} s)")
    return t, b


def to_actuator(station: Station, t: np.ndarray, base: np.ndarray) -> ActuatorTrajectory:
    """Work-frame bases (N, 3, 2) → actuator positions (N, 6) through the calibration."""
    q = np.empty((t.size, 6))
    for f in range(FINGER_COUNT):
        q[:, 2 * f: 2 * f + 2] = station.work_to_actuator(f, base[:, f, :])
    if not np.all(np.isfinite(q)):
        raise TrajectoryError("calibration produced non-finite actuator positions")
    return ActuatorTrajectory(t=t.copy(), q=q, labels=tuple(a.label for a in station.axes))


def validate(station: Station, traj: ActuatorTrajectory, *,
             acceleration_tolerance: float = ACCELERATION_TOLERANCE,
             base: np.ndarray | None = None) -> None:
    """Refuse, before any motion, a trajectory beyond soft limits, travel, speed or acceleration.

    The error is one line naming finger, axis, sample time and value; with a calibration,
    also by how much and which frame to check (positions), or the worst axis and the plan's
    stage limit that would fit (speed, acceleration; needs the work-frame bases `base`,
    (N, 3, 2)): the calibration turns and scales each finger's axes against the work frame
    the plan was timed in, so a plan at the limits can be too fast on some axis.
    """
    t, q = traj.t, traj.q
    v_all, a_all = _rates(t, q)
    calibrated = station.calibration is not None and base is not None
    work_base = np.asarray(base, dtype=float).reshape(t.size, FINGER_COUNT, 2) if calibrated \
        else np.empty((0, FINGER_COUNT, 2))
    for j, ax in enumerate(station.axes):
        stage, ch = ax.stage, ax.channel
        where = ax.label
        checks = (("travel", stage.travel_range(ch)), ("soft limit", stage.soft_limits(ch)))
        for rule, (lo, hi) in checks:
            out = (q[:, j] < lo) | (q[:, j] > hi)
            if out.any():
                k = int(np.argmax(out))
                bound = lo if q[k, j] < lo else hi
                hint = _travel_hint(traj, j, k, bound) if calibrated else ""
                raise TrajectoryError(f"{where} at t = {t[k]:.4f} s: position "
                                      f"{_mm(q[k, j])} mm beyond {rule} "
                                      f"{_mm(bound)} mm{hint}")
        v = v_all[:, j]
        vmax = stage.velocity(ch)
        over = np.abs(v) > vmax * (1 + 1e-9)
        if over.any():
            k = int(np.argmax(over))
            hint = (_limit_hint(station, v_all, work_base, "velocity", 1.0, 1e3, "mm/s")
                    if calibrated else "")
            raise TrajectoryError(f"{where} at t = {t[k]:.4f} s: velocity "
                                  f"{abs(v[k]) * 1e3:.6g} mm/s exceeds {vmax * 1e3:.6g} mm/s"
                                  f"{hint}")
        if v.size >= 2:
            a = a_all[:, j]
            amax = stage.acceleration(ch)
            over = np.abs(a) > amax * (1 + acceleration_tolerance)
            if over.any():
                k = int(np.argmax(over))
                hint = (_limit_hint(station, a_all, work_base, "acceleration",
                                    1 + acceleration_tolerance, 1e3, "mm/s^2")
                        if calibrated else "")
                raise TrajectoryError(f"{where} at t = {t[k + 1]:.4f} s: acceleration "
                                      f"{abs(a[k]) * 1e3:.6g} mm/s² exceeds "
                                      f"{amax * 1e3:.6g} mm/s²{hint}")


def _mm(metres: float) -> str:
    """A position in mm to the nanometre, or to 6 significant digits beyond a kilometre
    (1e300 m printed 305 digits)."""
    mm = metres * 1e3
    return f"{mm:.6f}" if abs(mm) < 1e6 else f"{mm:.6g}"


def _travel_hint(traj: ActuatorTrajectory, j: int, k: int, bound: float) -> str:
    """Where the calibration put an axis past its travel, and what to check."""
    return (f" (by {_mm(abs(traj.q[k, j] - bound))} mm; the calibration maps the plan "
            f"there: it must be of this station's actuator frame, positions from the "
            f"reference mark)")


def _rates(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference speeds (N-1, m) and accelerations (N-2, m) of samples q (N, m)."""
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    return v, np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]


def _limit_hint(station: Station, rates: np.ndarray, base: np.ndarray, limit: str,
                slack: float, scale: float, unit: str) -> str:
    """The worst axis against its limit, and the plan's stage limit that would fit it.

    A plan is timed with each work-frame axis within the stage limit L; finger f's stage
    axis k moves at |Σ_j J_kj ṗ_j| ≤ L Σ_j |J_kj|, J = ∂a/∂p of eq. (19)'s map G_f (central
    differences through the calibration), so a plan timed with L_k / max Σ_j |J_kj| over
    its own bases `base` (N, 3, 2) fits, whatever its time law: the fit is min_k of it.
    """
    caps = np.array([getattr(ax.stage, limit)(ax.channel) for ax in station.axes])
    peaks = np.abs(rates).max(axis=0)
    ratio = peaks / (caps * slack)
    w = int(np.argmax(ratio))
    gain = np.array([_axis_gain(station, ax.finger, base[:, ax.finger, :], "xy".index(ax.dim))
                     for ax in station.axes])
    fit = math.floor(float(np.min(caps / gain)) * scale * 1e3 * (1 + 1e-9)) / 1e3
    return (f" (worst {station.axes[w].label}, {(ratio[w] - 1) * 100:.3g} % over: the "
            f"calibration turns and scales the axes the plan was timed in; plan with "
            f"stages.{limit} = \"{fit:g} {unit}\")")


def _axis_gain(station: Station, finger: int, points: np.ndarray, k: int) -> float:
    """max over `points` (N, 2) of Σ_j |∂a_k/∂p_j| for finger's work → actuator map."""
    h = 1e-6
    rows = []
    for e in np.eye(2) * h:
        da = station.work_to_actuator(finger, points + e) - \
            station.work_to_actuator(finger, points - e)
        rows.append(np.abs(da[:, k]) / (2 * h))
    return float(np.max(rows[0] + rows[1]))
