"""Benchmark: the cost of checking the finished trials a `--resume` reads back.

Writes a campaign folder whose parts hold `--trials` rows (the spec's own draws for each
trial, the metrics of a success: rows a campaign could have written; simulating them would
take hours), then times, alternating `--repeat` times, reading the parts back as the resume
did before its checks (read each part, merge the rows) and `CampaignFolder.open(resume=True)`,
which also checks every row (resumed.py: the spec's draws recomputed per trial), followed by
what `run_campaign` keeps of it: the folder's table checked once more (what `campaign
--resume` did before, passing `folder.previous`) or its checked rows as they are (passing
`folder.resumed`, as it does now). Prints the medians, their ratios and the checks' cost
per trial.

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
from microdex.campaign.resumed import kept_rows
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
        unchecked: list[float] = []
        twice: list[float] = []
        once: list[float] = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            assert _read_only(d, spec) == a.trials
            unchecked.append(time.perf_counter() - t)
            for given, times in (("previous", twice), ("resumed", once)):
                t = time.perf_counter()
                with CampaignFolder.open(d, spec, resume=True, nominal=scene) as f:
                    assert len(kept_rows(getattr(f, given), spec)) == a.trials
                times.append(time.perf_counter() - t)
    mu, m2, m1 = (statistics.median(v) for v in (unchecked, twice, once))
    print(f"{a.trials} trials in {a.parts} parts, {a.repeat} runs each (medians):")
    print(f"  read back, unchecked:                  {mu:.3f} s")
    print(f"  read back, checked twice (before):     {m2:.3f} s  ({m2 / mu:.2f} x, "
          f"{(m2 - mu) / a.trials * 1e6:.0f} µs a trial)")
    print(f"  read back, checked once (after):       {m1:.3f} s  ({m1 / mu:.2f} x, "
          f"{(m1 - mu) / a.trials * 1e6:.0f} µs a trial)")
    print(f"  after / before: {m1 / m2:.2f}")

if __name__ == "__main__":
    main()
