"""Trading the worst case of (2) for probability (issue 14): paper_220 plans whose grasp
force is the least the checks allow for a design adhesion below the scene's worst-case
10 kPa, run open loop under the paper's uncertainty (examples/campaign_paper_220.toml, the
same draws for every design), and each plan's verdict on the nominal 10 kPa scene. Not
timed: success rates.

    .venv/bin/python benchmarks/bench_design_adhesion.py [--trials 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DESIGNS_KPA = (10.0, 8.0, 7.0, 6.0, 5.0)


def main() -> None:
    from microdex.campaign.execute import execute
    from microdex.campaign.robust import least_grasp_force
    from microdex.campaign.source import load_campaign
    from microdex.campaign.stats import wilson
    from microdex.campaign.worker import Payload
    from microdex.errors import PlanningError
    from microdex.planning import plan
    from microdex.sim import simulate

    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    src = load_campaign(ROOT / "examples" / "campaign_paper_220.toml")
    spec = replace(src.spec, trials=args.trials)
    scene = src.scene
    print(f"{args.trials} draws of the paper's uncertainty, seed {spec.seed}; "
          "F_r 180 µN, release 60 µN, press (the robust search's choice)")
    for kpa in DESIGNS_KPA:
        design = replace(scene, substrate=replace(scene.substrate, adhesion=kpa * 1e3))
        grasp = least_grasp_force(design)
        task = replace(scene.task, grasp_force=grasp, rotation_force=180e-6,
                       release_force=60e-6, release_strategy="press")
        try:
            p = plan(design, task)
        except PlanningError as e:
            print(f"design {kpa:4.1f} kPa, grasp {grasp * 1e6:5.1f} µN: refused: {e}")
            continue
        rows = execute(Payload(p, spec), workers=args.workers, progress=False).rows
        ok = sum(bool(r["success"]) for r in rows)
        lo, hi = wilson(ok, len(rows))
        causes = Counter(r["cause"] for r in rows if not r["success"]).most_common(4)
        nominal = simulate(replace(p, scene=scene)).outcome
        print(f"design {kpa:4.1f} kPa, grasp {grasp * 1e6:5.1f} µN: {ok}/{len(rows)} "
              f"({lo:.1%}-{hi:.1%}); {', '.join(f'{c} {n}' for c, n in causes)}; "
              f"on the nominal 10 kPa scene: "
              f"{'success' if nominal.success else nominal.cause}")


if __name__ == "__main__":
    main()
