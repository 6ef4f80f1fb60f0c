"""Median time to refuse each hostile input of issue 17 (the CLI in-process, start-up
excluded), and the cost of checking a plan file completely on load."""

import json
import math
import tempfile
import tomllib
from pathlib import Path

from bench_plan import median_ms
from typer.testing import CliRunner

from microdex.cli import app
from microdex.io import load_plan, load_scene
from microdex.planning import plan

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml"
SCENE_CHANGES = {
    "side = 9**9**9 um": ("object", "side", "9**9**9 um"),
    "rotation = 3600 deg": ("task", "rotation", "3600 deg"),
    "max_rotation_step = 0.001 deg": ("task", "max_rotation_step", "0.001 deg"),
    "rotation_force = 1e3 N": ("task", "rotation_force", "1e3 N"),
    "stages.velocity = 1e-9 mm/s": ("stages", "velocity", "1e-9 mm/s"),
    "friction = 250000": ("contact", "friction", 250000.0),
    "radius = 1e-300 um": ("fingers", "radius", "1e-300 um"),
}


def write_scene(path: Path, section: str, key: str, value: object) -> Path:
    d = tomllib.loads(EXAMPLE.read_text())
    d.setdefault(section, {})[key] = value
    path.write_text("".join(f"[{s}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in t.items())
                            for s, t in d.items()))
    return path


def refusals(folder: Path) -> None:
    runner = CliRunner()
    runner.invoke(app, ["plan", str(EXAMPLE)])  # warm up imports and caches
    cases = {name: write_scene(folder / f"{i}.toml", *change)
             for i, (name, change) in enumerate(SCENE_CHANGES.items())}
    ring = [[f"{100 * math.cos(a):.6f} um", f"{100 * math.sin(a):.6f} um"]
            for a in (2 * math.pi * i / 20_000 for i in range(20_000))]
    polygon = write_scene(folder / "polygon.toml", "object", "vertices", ring)
    polygon.write_text(polygon.read_text().replace('shape = "square"', 'shape = "polygon"')
                       .replace('side = "220 um"\n', ""))
    cases["20,000-vertex polygon"] = polygon
    for name, path in cases.items():
        res = runner.invoke(app, ["plan", str(path)])
        ms = median_ms(lambda p=path: runner.invoke(app, ["plan", str(p)]), 5)
        print(f"refuse {name:32s} exit {res.exit_code}: median {ms:7.1f} ms over 5 runs")


def plan_file_check(folder: Path) -> None:
    p = plan(load_scene(EXAMPLE))
    path = p.save(folder / "plan.json")
    ms = median_ms(lambda: load_plan(path), 20)
    print(f"load_plan, checked completely ({p.samples.t.size} samples): median {ms:.1f} ms "
          "over 20 runs")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        refusals(Path(tmp))
        plan_file_check(Path(tmp))
