"""Benchmark: the cost of checking the finished trials a `--resume` reads back.

Writes a campaign folder whose parts hold `--trials` rows (the spec's own draws for each
trial, the metrics of a success: rows a campaign could have written; simulating them would
take hours), then times, alternating `--repeat` times, reading the parts back as the resume
did before its checks (read each part, merge the rows) and `CampaignFolder.open(resume=True)`,
which also checks every row (resumed.py: the spec's draws recomputed per trial). Prints the
medians, their ratio and the check's cost per trial.

    .venv/bin/python benchmarks/bench_resume.py [--trials 20000] [--parts 100] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from microdex.campaign import CampaignFolder, spec_from_table
from microdex.campaign.design import trial
from microdex.campaign.folder import PARTS
from microdex.campaign.results import rows_to_table
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.worker import Row
from microdex.io import load_scene

ROOT = Path(__file__).resolve().parents[1]
SPEC = {"seed": 11, "vary": {
    "friction": {"dist": "uniform", "low": 0.25, "high": 0.4},
    "young_modulus": {"dist": "normal", "mean": "400 GPa", "std": "20 GPa"},
    "stage_noise": "0.05 um"}}


def _row(spec: CampaignSpec, k: int) -> Row:
    return {"trial": k, "cell": k // spec.trials, **trial(spec, k).values, "success": True,
            "cause": None, "failure_t": float("nan"), "failure_finger": None,
            "failure_phase": None, "pose_error_um": 1.0, "angle_error_deg": 0.1,
            "peak_force1_uN": 400.0, "peak_force2_uN": 450.0, "peak_force3_uN": 300.0,
            "min_friction_margin_uN": 20.0, "events": 12, "error": None, "_wall_s": 0.2}


def _read_only(d: Path, spec: CampaignSpec) -> int:
    """What the resume did before the checks: read every part, merge its rows by trial."""
    rows: dict[int, Row] = {}
    for f in sorted((d / PARTS).glob("part-*.parquet")):
        t = pq.read_table(f).drop_columns(["_wall_s"])
        rows.update((int(r["trial"]), r) for r in t.to_pylist())
    return rows_to_table(list(rows.values()), spec).num_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20_000)
    ap.add_argument("--parts", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    spec = spec_from_table({**SPEC, "trials": a.trials})
    scene = load_scene(ROOT / "examples" / "paper_220um.toml")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "c"
        with CampaignFolder.open(d, spec, nominal=scene) as f:
            per = -(-a.trials // a.parts)
            for start in range(0, a.trials, per):
                f.append([_row(spec, k) for k in range(start, min(start + per, a.trials))])
        old: list[float] = []
        new: list[float] = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            assert _read_only(d, spec) == a.trials
            old.append(time.perf_counter() - t)
            t = time.perf_counter()
            with CampaignFolder.open(d, spec, resume=True, nominal=scene) as f:
                assert f.previous is not None and f.previous.num_rows == a.trials
            new.append(time.perf_counter() - t)
    mo, mn = statistics.median(old), statistics.median(new)
    print(f"{a.trials} trials in {a.parts} parts, {a.repeat} runs each (medians):")
    print(f"  read back, unchecked (before): {mo:.3f} s")
    print(f"  read back and checked (after): {mn:.3f} s  ({mn / mo:.2f} x, "
          f"{(mn - mo) / a.trials * 1e6:.0f} µs a trial)")


if __name__ == "__main__":
    main()
