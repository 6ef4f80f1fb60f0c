"""Rich objects: short reprs with units, notebook HTML (tables, a small SVG), Trace.to_pandas."""

import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from microdex import design
from microdex.campaign import run_campaign
from microdex.model import Scene
from microdex.planning import Plan
from microdex.reprs import FINGER_COLOURS, svg_figure
from microdex.sim import Trace

UM = 1e-6
FLOAT_NOISE = re.compile(r"\d\.\d{8,}|e-0\d|array\(")  # 0.00010999999999999999, arrays


class _Tags(HTMLParser):
    """Counts start tags and checks that every opened tag is closed in order."""

    def __init__(self) -> None:
        super().__init__()
        self.count: dict[str, int] = {}
        self.open: list[str] = []
        self.points: list[tuple[float, float]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.count[tag] = self.count.get(tag, 0) + 1
        self.open.append(tag)
        for k, v in attrs:
            if k == "points" and v:
                self.points += [tuple(map(float, p.split(","))) for p in v.split()]

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.handle_starttag(tag, attrs)
        self.open.pop()

    def handle_endtag(self, tag: str) -> None:
        assert self.open and self.open.pop() == tag, tag


def tags(html: str) -> _Tags:
    t = _Tags()
    t.feed(html)
    t.close()
    assert not t.open, t.open
    return t


def test_scene_repr_is_short_with_units(paper_220: Scene) -> None:
    r = repr(paper_220)
    assert len(r) < 400 and not FLOAT_NOISE.search(r), r
    for part in ("square 220 µm × 100 µm thick silicon", "R_d 3.5 µm", "H_d 250 µm",
                 "E 400 GPa", "R_e 4.5 GPa", "f_ad 10 kPa", "rotate 180°",
                 "grasp force 450 µN"):
        assert part in r, (part, r)
    t = tags(paper_220._repr_html_())
    assert t.count["table"] == 1 and t.count["svg"] == 1 and t.count["polygon"] == 1


def test_design_report_repr_names_the_verdict(paper_design: Scene) -> None:
    r = design(paper_design)
    f = 0.5 * math.sqrt(1 + 1 / 0.25**2) * 10e3 * 500 * UM * 100 * UM  # (15)
    h_beam = math.pi * 4.5e9 * (3.5 * UM) ** 3 / (4 * f)  # σ = 4FH/(πR³) = R_e
    text = repr(r)
    assert text.startswith("DesignReport(infeasible: root stress at F_grasping (13a);"), text
    assert f"H_d ≤ {h_beam * 1e6:.4g} µm (beam theory; (16) as printed: 294 µm)" in text
    assert f"F_grasping ≥ {f * 1e6:.4g} µN" in text and not FLOAT_NOISE.search(text)
    t = tags(r._repr_html_())
    assert t.count["tr"] == 1 + len(r.limits) + sum(not c.ok for c in r.cautions)
    assert "7.653 GPa" in r._repr_html_() and "VIOLATED" in r._repr_html_()


def test_plan_repr_and_html(paper_220_plan: Plan) -> None:
    p = paper_220_plan
    text = repr(p)
    assert len(text) < 300 and not FLOAT_NOISE.search(text), text
    assert f"{len(p.phases)} phases" in text and f"{len(p.samples.t)} samples" in text
    assert "rotate 180°" in text and "warning: grasp force with stage error" in text
    html = p._repr_html_()
    assert len(html) < 20_000
    t = tags(html)
    assert t.count["table"] == 2 and t.count["svg"] == 1
    assert t.count["polygon"] == 2 and t.count["polyline"] == 3  # object twice, 3 bases
    assert t.count["tr"] == 2 + len(p.phases) + len(p.checks)


def test_trace_repr_html_and_pandas(paper_220_trace: Trace, tmp_path: Path) -> None:
    tr = paper_220_trace
    text = repr(tr)
    pose = tr.outcome.final_pose
    assert text.startswith("Trace(success; final pose x "), text
    assert f"θ {math.degrees(pose.theta):.3f}°" in text and "µm" in text
    assert len(text) < 300 and not FLOAT_NOISE.search(text)
    html = tr._repr_html_()
    assert len(html) < 20_000
    assert tags(html).count["polyline"] == 4  # the object's centre and three tips
    df = tr.to_pandas()
    assert df.shape == (len(tr.t), 4 + 3 * 9)
    np.testing.assert_array_equal(df["obj_theta"].to_numpy(), tr.obj_pose[:, 2])
    np.testing.assert_array_equal(df["tip2_y"].to_numpy(), tr.tip[:, 1, 1])
    saved = pq.read_table(tr.save(tmp_path) / "samples.parquet").to_pandas()
    assert saved.equals(df)


def test_campaign_result_repr_and_html(paper_220: Scene, paper_220_plan: Plan) -> None:
    spec = {"trials": 3, "seed": 5, "vary": {"friction": {"dist": "uniform", "low": 0.05,
                                                            "high": 0.4}}}
    res = run_campaign(paper_220, spec, workers=1, plan=paper_220_plan, progress=False)
    ok = sum(bool(x) for x in res.table.column("success").to_pylist())
    text = repr(res)
    assert f": {ok}/3 succeeded ({100 * ok / 3:.1f} %, 95 % CI " in text, text
    assert len(text) < 300 and "pyarrow" not in text
    t = tags(res._repr_html_())
    assert t.count["table"] == 2 and t.count["tr"] == 6 + 1 + len(res.causes)


def test_svg_figure_fits_its_points_and_shows_a_scale_bar() -> None:
    square = np.array([[0, 0], [100, 0], [100, 100], [0, 100]]) * UM
    svg = svg_figure(polygons=[(square, "#000")], width=260)
    t = tags(svg)
    xs, ys = zip(*t.points, strict=True)
    w, h = (float(v) for v in re.search(r"viewBox='0 0 (\d+) (\d+)'", svg).groups())
    assert 0 < min(xs) < max(xs) < w and 0 < min(ys) < max(ys) < h
    assert max(xs) - min(xs) == pytest.approx(max(ys) - min(ys), abs=0.2)  # same scale
    assert ys[0] > ys[2]  # y up: the bottom edge is lower on the page
    px_per_um = (max(xs) - min(xs)) / 100
    bar = re.search(r"<line x1='10' y1='\S+' x2='(\S+)'", svg)
    assert bar and (float(bar.group(1)) - 10) / px_per_um == pytest.approx(10, abs=0.1)
    assert ">10 µm</text>" in svg


def test_long_paths_are_thinned_keeping_their_ends() -> None:
    path = np.stack([np.linspace(0, 1e-4, 5000), np.zeros(5000)], axis=1)
    t = tags(svg_figure(paths=[(path, "#000")]))
    assert 150 < len(t.points) <= 200
    assert t.points[0][0] == min(x for x, _ in t.points)
    assert t.points[-1][0] == max(x for x, _ in t.points)


def test_figure_colours_are_the_reports() -> None:
    from microdex.viz.series import FINGER_COLOURS as REPORT

    assert FINGER_COLOURS == REPORT
