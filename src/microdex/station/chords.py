"""How far the straight moves between a run's setpoints leave the planned path.

The executor sends the plan sampled every control period (or every stream frame), and the
stages move straight from one setpoint to the next. A period coarse against the plan's
curves cuts its corners: at 1 s, paper_220's free moves ran 212 µm off their routes, through
where the object is. So a run whose setpoint interval leaves the path by more than
`CHORD_TOLERANCE` is refused before anything moves.
"""

from __future__ import annotations

import numpy as np

from microdex.station.errors import RequestRefused
from microdex.station.trajectory import ActuatorTrajectory

CHORD_TOLERANCE = 1e-6
"""Farthest (m) a straight move between two setpoints may pass from the plan's samples: the
size of the stages' relative positioning error that the planner's margins already cover,
and below its gaps at the default clearance (a third of 15 µm; a scene's clearance under
3 µm makes them smaller than this)."""


def chord_deviation(traj: ActuatorTrajectory, interval: float) -> tuple[float, float]:
    """The largest distance (m, in the six actuator axes) of a plan sample from the straight
    segment between the setpoints every `interval` s that bracket it, and its time (s)."""
    t, q = traj.t, traj.q
    n = max(_intervals(traj, interval), 1)
    ticks = np.minimum(t[0] + interval * np.arange(n + 1), t[-1])
    at = traj.at(ticks)
    j = np.clip(np.searchsorted(ticks, t, side="right") - 1, 0, n - 1)
    a, chord = at[j], at[j + 1] - at[j]
    length2 = np.einsum("ij,ij->i", chord, chord)
    u = np.einsum("ij,ij->i", q - a, chord) / np.where(length2 > 0, length2, 1.0)
    off = q - a - np.clip(u, 0.0, 1.0)[:, None] * chord
    d = np.sqrt(np.einsum("ij,ij->i", off, off))
    k = int(np.argmax(d))
    return float(d[k]), float(t[k])


def check_interval(traj: ActuatorTrajectory, interval: float, what: str,
                   most: int) -> None:
    """Refuse (one line naming `what`, the deviation and a finer interval that keeps within
    the tolerance, if one of the halvings of `interval` or the finest interval of at most
    `most` setpoints does) setpoints every `interval` s that leave the plan's path by more
    than `CHORD_TOLERANCE`. The caller bounds `interval` to `most` setpoints."""
    off, at = chord_deviation(traj, interval)
    if off <= CHORD_TOLERANCE:
        return
    finest = traj.duration / max(most - 1, 1)  # most setpoints: most - 1 intervals
    finer = interval / 2
    while finer > finest and chord_deviation(traj, finer)[0] > CHORD_TOLERANCE:
        finer /= 2
    finer = max(finer, finest)
    hint = (f"use setpoints every {finer:.6g} s ({1 / finer:.6g} Hz) or more often"
            if finer < interval and chord_deviation(traj, finer)[0] <= CHORD_TOLERANCE else
            f"setpoints every {finest:.6g} s, the finest of the {most} the budget allows, "
            "leave it too")
    raise _refused(what, off, at, hint)


def check_stream_rate(traj: ActuatorTrajectory, rate: int, fastest: int) -> None:
    """Refuse (one line, as `check_interval`) frames streamed at `rate` Hz that leave the
    plan's path by more than `CHORD_TOLERANCE`, naming the first of the doubled rates, up
    to `fastest` Hz (the stream's own bound), that keeps within it, if one does."""
    off, at = chord_deviation(traj, 1 / rate)
    if off <= CHORD_TOLERANCE:
        return
    faster = rate
    while faster < fastest:
        faster = min(2 * faster, fastest)
        if chord_deviation(traj, 1 / faster)[0] <= CHORD_TOLERANCE:
            hint = f"use stream_rate {faster} Hz or more (at most {fastest})"
            break
    else:
        hint = f"no stream rate up to {fastest} Hz keeps within it"
    raise _refused(f"stream_rate {rate} Hz", off, at, hint)


def _refused(what: str, off: float, at: float, hint: str) -> RequestRefused:
    return RequestRefused(f"{what}: the straight moves between its setpoints would leave the "
                          f"plan's path by {off * 1e6:.3g} µm at t = {at:.4f} s (at most "
                          f"{CHORD_TOLERANCE * 1e6:g} µm); {hint}")


def _intervals(traj: ActuatorTrajectory, interval: float) -> int:
    return int(np.ceil(traj.duration / interval - 1e-9))
