"""Time-optimal 1-D moves under speed and acceleration limits (trapezoid / triangle)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ProfileSegment:
    """Constant-acceleration piece: from time `t0`, position `p0`, velocity `v0`."""

    t0: float
    p0: float
    v0: float
    a: float
    duration: float

    @property
    def t1(self) -> float:
        """End time of the piece."""
        return self.t0 + self.duration

    def at(self, t: float) -> tuple[float, float]:
        """Position and velocity at `t` (clamped to the piece)."""
        dt = min(max(t - self.t0, 0.0), self.duration)
        return self.p0 + self.v0 * dt + 0.5 * self.a * dt * dt, self.v0 + self.a * dt


def plan_profile(t0: float, p0: float, v0: float, target: float, vmax: float,
                 amax: float) -> tuple[ProfileSegment, ...]:
    """Fastest move from (p0, v0) to rest at `target` with |v| <= vmax and |a| <= amax.

    Accelerate (or brake) towards a peak speed, cruise, brake to rest: the closed form
    of the bang-coast-bang profile, also valid when v0 points away from the target.
    """
    d = target - p0
    if abs(d) < 1e-15 and abs(v0) < 1e-15:
        return ()
    s = 1.0 if d - v0 * abs(v0) / (2 * amax) >= 0 else -1.0
    dp, u0 = s * d, s * v0
    vp = math.sqrt(max(0.0, (2 * amax * dp + u0 * u0) / 2))
    pieces: list[tuple[float, float]] = []
    if vp <= vmax:
        pieces += [((vp - u0) / amax, s * amax), (vp / amax, -s * amax)]
    else:
        if u0 > vmax:
            pieces.append(((u0 - vmax) / amax, -s * amax))
            d1 = (u0 * u0 - vmax * vmax) / (2 * amax)
        else:
            pieces.append(((vmax - u0) / amax, s * amax))
            d1 = (vmax * vmax - u0 * u0) / (2 * amax)
        cruise = (dp - d1 - vmax * vmax / (2 * amax)) / vmax
        pieces += [(max(cruise, 0.0), 0.0), (vmax / amax, -s * amax)]
    segments: list[ProfileSegment] = []
    t, p, v = t0, p0, v0
    for duration, a in pieces:
        if duration <= 0:
            continue
        seg = ProfileSegment(t, p, v, a, duration)
        segments.append(seg)
        p, v = seg.at(seg.t1)
        t = seg.t1
    return tuple(segments)


def evaluate(segments: tuple[ProfileSegment, ...], rest: float, t: float) -> tuple[float, float]:
    """Position and velocity of a profile at `t`; at rest at `rest` after the last piece."""
    if not segments or t >= segments[-1].t1:
        return rest, 0.0
    for seg in segments:
        if t < seg.t1:
            return seg.at(t)
    return rest, 0.0  # pragma: no cover
