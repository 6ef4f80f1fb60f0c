"""Campaign results: the Parquet table (one row per trial), the summary and their files."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from microdex.atomic import write_file_atomic, write_text_atomic
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.stats import ranked_causes, wilson
from microdex.model import FINGER_COUNT
from microdex.reprs import html_block, html_table

__all__ = ["FORMAT", "RESULTS", "SUMMARY", "VERSION", "CampaignResult", "rows_to_table",
           "tables_equal", "values_equal"]

FORMAT = "microdex.campaign"
VERSION = 1
RESULTS = "results.parquet"
SUMMARY = "summary.json"

_METRICS: list[tuple[str, pa.DataType]] = [
    ("success", pa.bool_()), ("cause", pa.string()), ("failure_t", pa.float64()),
    ("failure_finger", pa.int64()), ("failure_phase", pa.string()),
    ("pose_error_um", pa.float64()),
    ("angle_error_deg", pa.float64()),
    *[(f"peak_force{i + 1}_uN", pa.float64()) for i in range(FINGER_COUNT)],
    ("min_friction_margin_uN", pa.float64()), ("events", pa.int64()), ("error", pa.string()),
]


def schema(spec: CampaignSpec) -> pa.Schema:
    """Columns: trial, cell, each campaign parameter (SI, unit in the field metadata), then
    the metrics (units in their names), and with the closed loop the supervisor's
    `stopped` reason."""
    from microdex.campaign.params import PARAMETERS
    from microdex.io.units import SI_UNIT

    fields = [pa.field("trial", pa.int64()), pa.field("cell", pa.int64())]
    for n in spec.parameters:
        dim = PARAMETERS[n].dimension
        unit = "1" if dim in ("number", "switch") else SI_UNIT[dim]
        fields.append(pa.field(n, pa.float64(), metadata={"unit": unit}))
    fields += [pa.field(n, t) for n, t in _METRICS]
    if spec.closed_loop or "closed_loop" in spec.parameters:
        fields.append(pa.field("stopped", pa.string()))  # the supervisor's give-up reason
    return pa.schema(fields, metadata={"format": FORMAT, "version": str(VERSION)})


def rows_to_table(rows: Sequence[dict[str, Any]], spec: CampaignSpec) -> pa.Table:
    """The rows, sorted by trial index, as a table of `schema(spec)`."""
    s = schema(spec)
    ordered = sorted(rows, key=lambda r: int(r["trial"]))
    nan_default = {f.name for f in s if pa.types.is_floating(f.type)}
    cols = {f.name: [r.get(f.name, math.nan if f.name in nan_default else None)
                     for r in ordered] for f in s}
    return pa.table(cols, schema=s)


def tables_equal(a: pa.Table, b: pa.Table) -> bool:
    """Same schema and the same values, NaN equal to NaN (Arrow's `equals` says NaN != NaN)."""
    if not a.schema.equals(b.schema, check_metadata=True) or a.num_rows != b.num_rows:
        return False

    return all(values_equal(x, y) for name in a.column_names
               for x, y in zip(a.column(name).to_pylist(), b.column(name).to_pylist(),
                               strict=True))


def values_equal(x: Any, y: Any) -> bool:
    """x == y, NaN equal to NaN."""
    return bool(x == y) or (isinstance(x, float) and isinstance(y, float)
                            and math.isnan(x) and math.isnan(y))


@dataclass(frozen=True)
class CampaignResult:
    """A finished (or interrupted) campaign: the table and how it ran."""

    spec: CampaignSpec
    table: pa.Table
    requested: int
    interrupted: bool
    elapsed_s: float
    executor: str
    workers: int
    chunk_size: int  # trials in the largest chunk (the default chunks shrink towards the end)
    scene_name: str = ""
    nominal: dict[str, Any] = field(default_factory=dict)
    plan_info: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)

    @property
    def completed(self) -> int:
        """Number of finished trials."""
        return self.table.num_rows

    @property
    def successes(self) -> int:
        """Number of successful trials."""
        return sum(bool(x) for x in self.table.column("success").to_pylist())

    @property
    def success_rate(self) -> float:
        """Successes / finished trials (NaN without any)."""
        return self.successes / self.completed if self.completed else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval of the success rate."""
        return wilson(self.successes, self.completed)

    @property
    def causes(self) -> list[tuple[str, int]]:
        """Failure causes, most frequent first."""
        return ranked_causes(self.table.column("cause").to_pylist())

    @property
    def ran(self) -> int:
        """Trials run by this call (the finished ones minus those kept by a resume)."""
        return self.completed - int(self.plan_info.get("resumed_trials", 0))

    @property
    def trials_per_s(self) -> float:
        """Trials run per second of wall time (this call)."""
        return self.ran / self.elapsed_s if self.elapsed_s > 0 else math.nan

    def cell_rates(self) -> list[dict[str, Any]]:
        """Per sweep cell: its parameter values, trials, successes, rate and interval."""
        cells = self.spec.cells
        n = [0] * len(cells)
        ok = [0] * len(cells)
        for c, s in zip(self.table.column("cell").to_pylist(),
                        self.table.column("success").to_pylist(), strict=True):
            n[c] += 1
            ok[c] += bool(s)
        out = []
        for i, vals in enumerate(cells):
            lo, hi = wilson(ok[i], n[i])
            out.append({"cell": i,
                        "values": {s.parameter: v for s, v in zip(self.spec.sweep, vals,
                                                                  strict=True)},
                        "trials": n[i], "successes": ok[i],
                        "rate": ok[i] / n[i] if n[i] else None, "interval": [lo, hi]})
        return out

    def summary(self) -> dict[str, Any]:
        """The content of `summary.json`."""
        lo, hi = self.interval
        failures = self.completed - self.successes
        out: dict[str, Any] = {
            "format": FORMAT, "version": VERSION, "scene": self.scene_name,
            "spec": self.spec.to_dict(),
            "requested": self.requested, "completed": self.completed,
            "interrupted": self.interrupted,
            "successes": self.successes,
            "success_rate": None if math.isnan(self.success_rate) else self.success_rate,
            "interval95": [lo, hi], "interval_method": "wilson",
            "causes": [{"cause": c, "count": k, "fraction_of_failures": k / failures}
                       for c, k in self.causes],
            "ran": self.ran, "elapsed_s": self.elapsed_s,
            "trials_per_s": None if math.isnan(self.trials_per_s) else self.trials_per_s,
            "executor": self.executor, "workers": self.workers, "chunk_size": self.chunk_size,
            "nominal": self.nominal, "plan": self.plan_info, "trial_time": self.timing,
        }
        if self.spec.sweep:
            out["cells"] = self.cell_rates()
        return out

    def describe(self) -> str:
        """A few lines for people."""
        lo, hi = self.interval
        head = (f"{self.successes}/{self.completed} trials succeeded: "
                f"{100 * self.success_rate:.1f} % (95 % Wilson interval "
                f"{100 * lo:.1f}-{100 * hi:.1f} %)" if self.completed else "no trial finished")
        lines = [head]
        if self.interrupted:
            lines.append(f"interrupted: {self.completed} of {self.requested} trials finished")
        for c, k in self.causes:
            lines.append(f"  {c:22s} {k:6d}")
        lines.append(f"{self.ran} trials run in {self.elapsed_s:.1f} s "
                     f"({self.trials_per_s:.1f} trials/s, {self.executor}, "
                     f"{self.workers} workers)")
        return "\n".join(lines)

    def __repr__(self) -> str:
        lo, hi = self.interval
        rate = (f"{self.successes}/{self.completed} succeeded ({100 * self.success_rate:.1f} %, "
                f"95 % CI {100 * lo:.1f}–{100 * hi:.1f} %)" if self.completed
                else "no trial finished")
        causes = ", ".join(f"{c} {k}" for c, k in self.causes[:3])
        return (f"CampaignResult({self.scene_name or 'scene'}: {rate}"
                + (f"; failures: {causes}" if causes else "")
                + ("; interrupted" if self.interrupted else "")
                + f"; {self.ran} run in {self.elapsed_s:.3g} s, {self.executor}, "
                  f"{self.workers} workers)")

    def _repr_html_(self) -> str:
        """The success rate, its interval, the failure causes and the sweep cells."""
        lo, hi = self.interval
        rows = [("scene", self.scene_name), ("trials", f"{self.completed} of {self.requested}"),
                ("successes", f"{self.successes}"),
                ("success rate", f"{100 * self.success_rate:.1f} %" if self.completed else "-"),
                ("95 % Wilson interval", f"{100 * lo:.1f}–{100 * hi:.1f} %"),
                ("run", f"{self.ran} in {self.elapsed_s:.3g} s ({self.executor}, "
                        f"{self.workers} workers)")]
        parts = [html_table(rows, caption="Campaign"),
                 html_table(self.causes, ("cause", "count"), caption="Failure causes")]
        if self.spec.sweep:
            parts.append(html_table(
                [(", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                            for k, v in c["values"].items()), c["trials"],
                  "-" if c["rate"] is None else f"{100 * c['rate']:.1f} %")
                 for c in self.cell_rates()], ("cell", "trials", "success"), caption="Sweep"))
        return html_block(*parts)

    def save(self, directory: str | Path, figures: bool = True) -> Path:
        """Write results.parquet, summary.json and (with `figures`) the figures and
        campaign.html into `directory`, each atomically."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        write_file_atomic(d / RESULTS, lambda f: pq.write_table(self.table, f))
        write_text_atomic(d / SUMMARY, json.dumps(_clean(self.summary()), indent=2,
                                                  allow_nan=False, ensure_ascii=False))
        if figures and self.completed:
            from microdex.campaign.report import write_report

            write_report(self, d)
        return d


def _clean(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
