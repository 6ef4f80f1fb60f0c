"""Simulation results: events, outcome and the sampled trace (plain data).

Its files (`summary.json` and `samples.parquet`) are written and read by `microdex.io.traces`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.model import FINGER_COUNT, Pose
from microdex.reprs import FINGER_COLOURS, OBJECT_COLOUR, html_block, html_table, svg_figure


@dataclass(frozen=True)
class Event:
    """Something that happened at time `t` (s): `kind` from the simulator's vocabulary.

    `finger` is 1..3 or None (substrate, whole object); `values` holds the numbers (SI).
    """

    t: float
    kind: str
    finger: int | None = None
    values: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """As `{t, kind, finger, ...values}`."""
        return {"t": self.t, "kind": self.kind, "finger": self.finger, **dict(self.values)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Event:
        """Inverse of `to_dict`."""
        rest = {k: v for k, v in d.items() if k not in ("t", "kind", "finger")}
        return cls(float(d["t"]), str(d["kind"]), d.get("finger"), rest)

    def __getitem__(self, key: str) -> Any:
        """Dict-style access: `event["t"]`, `event["kind"]`, `event["normal"]`."""
        return self.to_dict()[key]


@dataclass(frozen=True)
class Outcome:
    """Success (resting at the target, no failure event) or the first cause of failure.

    `pose_error` is (dx, dy, dtheta) of the final pose from the target (None without target);
    `failure` is the first failure event when there is one.
    """

    success: bool
    cause: str | None
    final_pose: Pose
    pose_error: tuple[float, float, float] | None = None
    failure: Event | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        p = self.final_pose
        err = None
        if self.pose_error is not None:
            dx, dy, dth = self.pose_error
            err = {"x": dx, "y": dy, "theta": dth, "distance": math.hypot(dx, dy)}
        return {
            "success": self.success,
            "cause": self.cause,
            "final_pose": {"x": p.x, "y": p.y, "theta": p.theta},
            "pose_error": err,
            "failure": None if self.failure is None else self.failure.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Outcome:
        """Inverse of `to_dict`."""
        fp = d["final_pose"]
        err = d.get("pose_error")
        fail = d.get("failure")
        return cls(
            bool(d["success"]), d.get("cause"), Pose(fp["x"], fp["y"], fp["theta"]),
            None if err is None else (err["x"], err["y"], err["theta"]),
            None if fail is None else Event.from_dict(fail),
        )


@dataclass(frozen=True, eq=False)
class Trace:
    """What the simulator computed, sample by sample (work frame, SI units).

    `t` (N,) includes the commanded sample times and one extra sample just before each
    located mode change. `base` (N, 3, 2) is the effective base (command + perturbation),
    `tip` the fibre tip F_i, `contact` the contact point (NaN when free), `force` the force
    of finger i on the object, `mode` (N, 3) 'stick' | 'slip' | 'free', `substrate` (N,)
    'stuck' | 'sliding' | 'lifted' | 'dropped'. `unresolved` lists the sample times where no
    consistent set of contact modes was found and the step was accepted as it stood (the
    outcome is then a failure, cause "unresolved", unless an earlier failure occurred).
    """

    t: NDArray[np.float64]
    obj_pose: NDArray[np.float64]
    base: NDArray[np.float64]
    tip: NDArray[np.float64]
    contact: NDArray[np.float64]
    force: NDArray[np.float64]
    mode: NDArray[np.str_]
    substrate: NDArray[np.str_]
    events: tuple[Event, ...]
    outcome: Outcome
    phases: tuple[dict[str, Any], ...] = ()
    unresolved: tuple[float, ...] = ()  # sample times accepted without consistent modes

    def events_of(self, kind: str, finger: int | None = None) -> list[Event]:
        """Events of one kind (optionally of one finger, 1..3)."""
        return [e for e in self.events
                if e.kind == kind and (finger is None or e.finger == finger)]

    def describe(self) -> str:
        """A few lines for people: the outcome, then one line per event (µm, µN, deg)."""
        o = self.outcome
        p = o.final_pose
        head = "success" if o.success else f"failure: {o.cause}"
        if o.failure is not None:
            who = f" finger {o.failure.finger}" if o.failure.finger else ""
            head += f" at t = {o.failure.t:.4f} s{who}"
        lines = [head, f"final pose x = {p.x * 1e6:.3f} µm, y = {p.y * 1e6:.3f} µm, "
                       f"theta = {math.degrees(p.theta):.3f}°"]
        if o.pose_error is not None:
            dx, dy, dth = o.pose_error
            lines.append(f"pose error {math.hypot(dx, dy) * 1e6:.3f} µm, "
                         f"{math.degrees(dth):.3f}°")
        for e in self.events:
            who = f"finger {e.finger}" if e.finger else "object"
            vals = ", ".join(f"{k}={_fmt(k, v)}" for k, v in e.values.items())
            lines.append(f"  {e.t:9.4f} s  {e.kind:20s} {who:9s} {vals}")
        return "\n".join(lines)

    def _outcome_text(self) -> str:
        o = self.outcome
        text = "success" if o.success else f"failure: {o.cause}"
        if o.failure is not None:
            text += f" at {o.failure.t:.4g} s"
        return text

    def _event_counts(self) -> list[tuple[str, int]]:
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e.kind] = counts.get(e.kind, 0) + 1
        return sorted(counts.items(), key=lambda kv: -kv[1])

    def __repr__(self) -> str:
        p = self.outcome.final_pose
        kinds = ", ".join(f"{k} {n}" for k, n in self._event_counts()[:4])
        more = ", ..." if len(self._event_counts()) > 4 else ""
        span = f"{self.t[0]:.3g}–{self.t[-1]:.3g} s" if len(self.t) else "no time"
        return (f"Trace({self._outcome_text()}; final pose {_pose_text(p)}; "
                f"{len(self.t)} samples over {span}; "
                f"{len(self.events)} events ({kinds}{more}))")

    def _repr_html_(self) -> str:
        """The outcome, the events by kind and the tip and object paths (notebooks)."""
        p = self.outcome.final_pose
        rows = [("outcome", self._outcome_text()),
                ("final pose", _pose_text(p)),
                ("samples", f"{len(self.t)}"), ("events", f"{len(self.events)}")]
        if self.outcome.pose_error is not None:
            dx, dy, dth = self.outcome.pose_error
            rows.append(("pose error", f"{math.hypot(dx, dy) * 1e6:.3f} µm, "
                                       f"{math.degrees(dth):.3f}°"))
        paths = [(self.obj_pose[:, :2], OBJECT_COLOUR)]
        paths += [(self.tip[:, i], FINGER_COLOURS[i]) for i in range(FINGER_COUNT)]
        return html_block(html_table(rows, caption="Trace"),
                          html_table(self._event_counts(), ("event", "count"),
                                     caption="Events"),
                          svg_figure(paths=paths))

    def to_pandas(self) -> Any:
        """The samples as a pandas DataFrame, one row per sample, with the columns of
        `samples.parquet` (SI units: s, m, rad, N). Needs pandas."""
        try:
            import pandas as pd
        except ImportError as e:
            raise ImportError("Trace.to_pandas needs pandas: pip install pandas") from e
        return pd.DataFrame(self.columns())

    def columns(self) -> dict[str, NDArray[Any]]:
        """The samples as the named columns of `samples.parquet`."""
        cols: dict[str, NDArray[Any]] = {
            "t": self.t,
            "obj_x": self.obj_pose[:, 0],
            "obj_y": self.obj_pose[:, 1],
            "obj_theta": self.obj_pose[:, 2],
        }
        for i in range(FINGER_COUNT):
            n = i + 1
            cols[f"base{n}_x"], cols[f"base{n}_y"] = self.base[:, i, 0], self.base[:, i, 1]
            cols[f"tip{n}_x"], cols[f"tip{n}_y"] = self.tip[:, i, 0], self.tip[:, i, 1]
            cols[f"contact{n}_x"] = self.contact[:, i, 0]
            cols[f"contact{n}_y"] = self.contact[:, i, 1]
            cols[f"force{n}_x"], cols[f"force{n}_y"] = self.force[:, i, 0], self.force[:, i, 1]
            cols[f"mode{n}"] = self.mode[:, i]
        return cols

    def summary(self) -> dict[str, Any]:
        """The content of `summary.json` (`microdex.io.traces.trace_summary`)."""
        from microdex.io.traces import trace_summary

        return trace_summary(self)

    def save(self, directory: str | Path) -> Path:
        """Write the trace files into `directory` (`microdex.io.traces.save_trace`)."""
        from microdex.io.traces import save_trace

        return save_trace(self, directory)


def _pose_text(p: Pose) -> str:
    return f"x {p.x * 1e6:.3f} µm, y {p.y * 1e6:.3f} µm, θ {math.degrees(p.theta):.3f}°"


_N = (1e6, " µN")
_M = (1e6, " µm")
_UNITS = {"normal": _N, "tangential": _N, "limit": _N, "pull": _N, "pull_off": _N,
          "force": _N, "bending": _M, "depth": _M, "abscissa": _M, "x": _M, "y": _M,
          "excursion": _M, "stress": (1e-9, " GPa"), "yield": (1e-9, " GPa")}


def _fmt(key: str, v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, float):
        return str(v)
    if key in ("tilt", "theta"):
        return f"{math.degrees(v):.4g}°"
    scale, unit = _UNITS.get(key, (1.0, ""))
    return f"{v * scale:.4g}{unit}"
