"""Trace files: `summary.json` (format `microdex.trace`, version 1: outcome, events,
phases, substrate states) and `samples.parquet` (one row per sample, SI units).

Each file is written to a temporary file in the same folder and moved into place with
`os.replace`, so a file is either complete or absent.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from microdex.atomic import write_file_atomic, write_text_atomic
from microdex.errors import InputError
from microdex.model import FINGER_COUNT
from microdex.sim.trace import Event, Outcome, Trace

FORMAT = "microdex.trace"
VERSION = 1
SUMMARY = "summary.json"
SAMPLES = "samples.parquet"


def trace_summary(trace: Trace) -> dict[str, Any]:
    """The content of `summary.json`."""
    changes: list[list[Any]] = []
    for k, s in enumerate(trace.substrate):
        if k == 0 or s != trace.substrate[k - 1]:
            changes.append([float(trace.t[k]), str(s)])
    return _clean({
        "format": FORMAT,
        "version": VERSION,
        "outcome": trace.outcome.to_dict(),
        "events": [e.to_dict() for e in trace.events],
        "phases": [dict(p) for p in trace.phases],
        "substrate": changes,
        "unresolved": list(trace.unresolved),
        "samples": len(trace.t),
    })


def save_trace(trace: Trace, directory: str | Path) -> Path:
    """Write `summary.json` and `samples.parquet` into `directory` (created if needed)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    table = pa.table({k: pa.array(v) for k, v in trace.columns().items()})
    write_file_atomic(d / SAMPLES, lambda f: pq.write_table(table, f))
    text = json.dumps(trace_summary(trace), indent=2, allow_nan=False)
    write_text_atomic(d / SUMMARY, text)
    return d


def _clean(v: Any) -> Any:
    """JSON-safe copy: NaN/inf become None, NumPy scalars become Python numbers."""
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def load_trace(directory: str | Path) -> Trace:
    """Read a trace written by `save_trace` (or `Trace.save`)."""
    d = Path(directory)
    try:
        summary = json.loads((d / SUMMARY).read_text(encoding="utf-8"))
        table = pq.read_table(d / SAMPLES)
    except FileNotFoundError as e:
        raise InputError("trace", str(d), f"has no {Path(e.filename).name}") from None
    if summary.get("format") != FORMAT or summary.get("version") != VERSION:
        raise InputError("trace.format", summary.get("format"), f"must be {FORMAT} v{VERSION}")
    cols = {name: table.column(name).to_numpy(zero_copy_only=False)
            for name in table.column_names}

    def f(name: str) -> NDArray[np.float64]:
        return np.asarray(cols[name], dtype=float)

    t = f("t")
    pose = np.stack([f("obj_x"), f("obj_y"), f("obj_theta")], axis=1)

    def pair(prefix: str) -> NDArray[np.float64]:
        return np.stack([np.stack([f(f"{prefix}{i}_x"), f(f"{prefix}{i}_y")], axis=1)
                         for i in range(1, FINGER_COUNT + 1)], axis=1)

    mode = np.stack([np.asarray(cols[f"mode{i}"]).astype(str)
                     for i in range(1, FINGER_COUNT + 1)], axis=1)
    sub = np.empty(len(t), dtype="<U14")
    changes: Sequence[Sequence[Any]] = summary.get("substrate", [])
    for k, (ts, state) in enumerate(changes):
        end = changes[k + 1][0] if k + 1 < len(changes) else math.inf
        sub[(t >= ts) & (t < end)] = state
    return Trace(
        t=t, obj_pose=pose, base=pair("base"), tip=pair("tip"), contact=pair("contact"),
        force=pair("force"), mode=mode, substrate=sub,
        events=tuple(Event.from_dict(e) for e in summary["events"]),
        outcome=Outcome.from_dict(summary["outcome"]),
        phases=tuple(summary.get("phases", [])),
        unresolved=tuple(float(x) for x in summary.get("unresolved", [])),
    )
