"""The run folder and its HTML report."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

import pytest

from microdex.design import design
from microdex.io import load_plan, load_trace
from microdex.model import Scene
from microdex.planning import Plan
from microdex.sim import Perturbation, Trace, simulate
from microdex.viz import fig11_measures, run_summary, write_report
from microdex.viz import report as report_module


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, paper_220: Scene, paper_220_plan: Plan,
        paper_220_trace: Trace) -> Path:
    d = tmp_path_factory.mktemp("run")
    write_report(d, scene=paper_220, design_report=design(paper_220), plan=paper_220_plan,
                 trace=paper_220_trace, max_frames=25)
    return d


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        self.refs += [v for k, v in attrs if k in ("src", "href") and v]

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _page(path: Path) -> _Page:
    p = _Page()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    return p


def test_the_run_folder_is_complete(run: Path, paper_220_plan: Plan,
                                    paper_220_trace: Trace) -> None:
    names = {p.name for p in run.iterdir()}
    assert names == {"report.html", "plan.json", "design.json", "summary.json",
                     "samples.parquet", "trajectories.png", "forces.png", "animation.gif"}
    assert len(load_plan(run / "plan.json").phases) == len(paper_220_plan.phases)
    assert load_trace(run).outcome.success == paper_220_trace.outcome.success


def test_the_report_parses_and_references_only_files_of_the_folder(run: Path) -> None:
    page = _page(run / "report.html")
    assert "script" not in page.tags
    assert {"trajectories.png", "forces.png", "animation.gif"} <= set(page.refs)
    for ref in page.refs:
        assert "://" not in ref and (run / ref).is_file(), ref


def test_the_report_says_what_happened(run: Path, paper_220_plan: Plan,
                                       paper_220_trace: Trace) -> None:
    text = " ".join(_page(run / "report.html").text)
    assert "success" in text
    for p in paper_220_plan.phases:
        assert p.name in text
    for c in paper_220_plan.checks:
        assert c.rule in text
    for lim in design(paper_220_plan.scene).limits:
        assert lim.rule in text and lim.equation in text
    for ref in ("277 µm", "254 µm", "265 µm", "355 µm", "445 µm", "241 µm", "14 s"):
        assert ref in text
    assert "finger 1 takes over from finger 3" in text
    assert text.count("contact_made") == len(paper_220_trace.events_of("contact_made"))
    assert "450 µN" in text and "110 µN" in text and "225 µN" in text


def test_the_terminal_summary_names_the_outcome_and_the_report(run: Path, paper_220_plan: Plan,
                                                                paper_220_trace: Trace) -> None:
    text = run_summary(run / "report.html", plan=paper_220_plan, trace=paper_220_trace)
    lines = text.splitlines()
    assert lines[0] == "success"
    assert lines[-1] == f"report: {run / 'report.html'}"
    assert "θ = 180.000°" in text and "[NO]" not in text


def test_the_fig11_measures_hold_on_paper_220(paper_220_trace: Trace, paper_220_plan: Plan) -> None:
    measures = fig11_measures(paper_220_trace, paper_220_plan)
    assert [m.ok for m in measures] == [True] * len(measures)
    names = {m.name for m in measures}
    assert {"peak grip (normal) force at pick-up", "y-force peak at detachment",
            "grip force during the rotations"} <= names
    peak = next(m for m in measures if m.name.startswith("peak on the staying finger"))
    assert peak.finger == 2
    assert peak.value == pytest.approx(4 * 225e-6 / 3, rel=0.05)


def test_a_failing_run_shows_its_cause(tmp_path: Path, paper_220: Scene,
                                       paper_220_plan: Plan) -> None:
    bad = simulate(paper_220_plan, perturb=Perturbation(friction=0.05))
    assert not bad.outcome.success
    out = write_report(tmp_path, scene=paper_220, design_report=design(paper_220),
                       plan=paper_220_plan,
                       trace=bad, max_frames=12)
    text = " ".join(_page(out).text)
    assert f"failure: {bad.outcome.cause}" in text
    assert f"{bad.outcome.failure.kind} at t = {bad.outcome.failure.t:.4f} s" in text
    assert any(m.ok is not True for m in fig11_measures(bad, paper_220_plan))


def test_an_interrupted_run_has_no_report(tmp_path: Path, paper_220: Scene, paper_220_plan: Plan,
                                          paper_220_trace: Trace,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "report.html").write_text("an older run", encoding="utf-8")

    def broken(*args: object, **kwargs: object) -> Path:
        raise RuntimeError("disk full")

    monkeypatch.setattr(report_module, "animate", broken)
    with pytest.raises(RuntimeError):
        write_report(tmp_path, scene=paper_220, design_report=design(paper_220),
                     plan=paper_220_plan,
                     trace=paper_220_trace)
    names = {p.name for p in tmp_path.iterdir()}
    assert "report.html" not in names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left
