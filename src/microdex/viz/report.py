"""The run folder and its self-contained HTML report (no CDN, no JavaScript).

`write_report` writes, in `run_dir`: `plan.json`, `design.json`, the trace
(`summary.json`, `samples.parquet`), `trajectories.png`, `forces.png`, `animation.gif` and,
last, `report.html`, which references the others by relative name. Every file goes to a
temporary name and is renamed into place when complete; a stale `report.html` is removed
first, so a folder without `report.html` is an incomplete run.
"""

from __future__ import annotations

import html
import json
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from microdex.atomic import write_atomic
from microdex.design import DesignReport
from microdex.mechanics import stiffness
from microdex.model import Scene
from microdex.planning import GaitSummary, Plan
from microdex.sim import FAILURE_KINDS, Trace
from microdex.viz.animation import animate
from microdex.viz.claims import Measure, fig11_measures
from microdex.viz.figures import fig_forces, fig_trajectories, save_figure

REPORT = "report.html"
FILES = {
    "plan": "plan.json",
    "design": "design.json",
    "summary": "summary.json",
    "samples": "samples.parquet",
    "trajectories": "trajectories.png",
    "forces": "forces.png",
    "animation": "animation.gif",
}
# The paper's Table III: manipulation range per finger (x, y), µm, and execution time, s.
PAPER_RANGES_UM = {1: (277.0, 254.0), 2: (265.0, 355.0), 3: (445.0, 241.0)}
PAPER_TIME_S = 14.0
TIP_SCALE = 2.0  # fibre tips drawn enlarged in the animation


def write_report(run_dir: str | Path, *, scene: Scene, design_report: DesignReport, plan: Plan,
                 trace: Trace, fps: float = 20.0, max_frames: int = 120) -> Path:
    """Write the run folder (plan, design, trace, figures, animation) and `report.html` in
    `run_dir`; return the path of the report. The report is written last."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    (d / REPORT).unlink(missing_ok=True)
    plan.save(d / FILES["plan"])
    write_atomic(d / FILES["design"], lambda p: p.write_text(
        json.dumps(design_report.to_json(), indent=2, ensure_ascii=False), encoding="utf-8"))
    trace.save(d)
    save_figure(fig_trajectories(trace, scene=scene), d / FILES["trajectories"])
    save_figure(fig_forces(trace, plan=plan), d / FILES["forces"])
    animate(trace, d / FILES["animation"], scene=scene, fps=fps, max_frames=max_frames,
            tip_scale=TIP_SCALE)
    page = render_html(scene=scene, design_report=design_report, plan=plan, trace=trace)
    return write_atomic(d / REPORT, lambda p: p.write_text(page, encoding="utf-8"))


def run_summary(report_path: str | Path, *, plan: Plan, trace: Trace) -> str:
    """A few lines for the terminal: outcome, final pose, the Fig. 11 measures, the report."""
    o = trace.outcome
    p = o.final_pose
    lines = ["success" if o.success else f"failure: {o.cause}",
             f"final pose x = {p.x * 1e6:.3f} µm, y = {p.y * 1e6:.3f} µm, "
             f"θ = {math.degrees(p.theta):.3f}°"]
    for m in fig11_measures(trace, plan):
        who = f" (finger {m.finger})" if m.finger else ""
        mark = {True: "ok", False: "NO", None: "n/a"}[m.ok]
        lines.append(f"  {m.name}{who}: {_measure_value(m)} vs {_uN(m.reference)} [{mark}]")
    t0, t1 = plan.manipulation_span()
    lines.append(f"execution {plan.execution_time_s:.2f} s, grasp to place {t1 - t0:.2f} s "
                 f"(paper {PAPER_TIME_S:.0f} s)")
    lines.append(f"report: {report_path}")
    return "\n".join(lines)


def render_html(*, scene: Scene, design_report: DesignReport, plan: Plan, trace: Trace) -> str:
    """The report page; images and data files are referenced by their names in `FILES`."""
    o = trace.outcome
    verdict = "success" if o.success else f"failure: {o.cause}"
    title = f"microdex run: {_object(scene)}, {math.degrees(scene.task.rotation):.4g}° turn"
    body = [
        f"<h1>{_e(title)}</h1>",
        f'<p class="verdict {"ok" if o.success else "bad"}">Simulated outcome: '
        f"<strong>{_e(verdict)}</strong></p>",
        _section("Scene", _table(("", ""), _scene_rows(scene))),
        _section("Outcome", _outcome(trace)),
        _section("Figures", _figures()),
        _section("The paper's Fig. 11, measured on the simulation", _measures(trace, plan)),
        _section("Timing and manipulation range (the paper's Table III)", _timing(plan)),
        _section("Finger design", _design(design_report)),
        _section("Plan", _plan(plan)),
        _section("Events", _events(trace)),
        _section("Files", _files()),
    ]
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body) + "\n</body>\n</html>\n"
    )


CSS = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 1180px; margin: 1.5em auto;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc;
     margin-top: 1.8em; } h3 { font-size: 1.02em; margin-bottom: .3em; }
table { border-collapse: collapse; margin: .4em 0 1em; font-size: .92em; }
th, td { border: 1px solid #d4d4d4; padding: .25em .6em; text-align: left;
         vertical-align: top; }
th { background: #f1f3f6; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.ok { color: #1d7a36; } .bad { color: #b3261e; } .na { color: #777; }
.verdict { font-size: 1.15em; } figure { margin: 1em 0; }
img { max-width: 100%; border: 1px solid #e3e3e3; }
figcaption { font-size: .9em; color: #444; }
"""


def _e(x: object) -> str:
    return html.escape(str(x), quote=True)


def _section(title: str, content: str) -> str:
    return f"<h2>{_e(title)}</h2>\n{content}"


def _table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A table; cells are already HTML (use `_e` for text)."""
    trs = [f"<tr>{''.join(f'<th>{_e(h)}</th>' for h in head)}</tr>"] if any(head) else []
    for r in rows:
        cells = [f'<td class="num">{c}</td>' if _NUMBER.match(c) else f"<td>{c}</td>"
                 for c in r]
        trs.append("<tr>" + "".join(cells) + "</tr>")
    return "<table>\n" + "\n".join(trs) + "\n</table>"


_NUMBER = re.compile(r"^[-−+≤≥ ]*\d[\d.e+-]*( ?(µm|µN|GPa|N/m|kPa|s|°))?$")


def _verdict(ok: bool | None, yes: str = "ok", no: str = "violated") -> str:
    if ok is None:
        return '<span class="na">n/a</span>'
    return f'<span class="ok">{yes}</span>' if ok else f'<span class="bad">{no}</span>'


def _um(x: float) -> str:
    return f"{x * 1e6:.4g} µm"


def _uN(x: float) -> str:
    return "n/a" if x is None or math.isnan(x) else f"{x * 1e6:.4g} µN"


def _object(scene: Scene) -> str:
    b = scene.body
    sides = "×".join(f"{v * 1e6:.4g}" for v in sorted(set(round(e, 12) for e in b.edge_lengths)))
    return f"{b.material or 'object'} {b.shape} {sides} µm"


def _scene_rows(scene: Scene) -> list[tuple[str, str]]:
    b, f, c, s, t = scene.body, scene.finger, scene.contact, scene.substrate, scene.task
    k = stiffness(f)
    dx, dy = t.translation
    rows = [
        ("object", f"{_object(scene)}, thickness {_um(b.thickness)}, {len(b.points)} edges"),
        ("fingers", f"3 fibres, R_d = {_um(f.radius)}, H_d = {_um(f.length)}, "
                    f"E = {f.young_modulus / 1e9:.4g} GPa, R_e = {f.yield_strength / 1e9:.4g} "
                    f"GPa, k = 3EI/H_d³ = {k:.4g} N/m"),
        ("finger–object contact",
         f"μ = {c.friction:.4g}, pull-off A_fo = {_uN(c.finger_pull_off)}"),
        ("object–substrate contact",
         f"μ_s = {s.friction:.4g}, f_ad = {s.adhesion / 1e3:.4g} kPa, pull-off "
         f"A_so = f_ad·S = {_uN(scene.substrate_pull_off())} (14), substrate y = "
         f"{_um(s.level)}"),
        ("task", f"rotate {math.degrees(t.rotation):.4g}°, translate ({dx * 1e6:.4g}, "
                 f"{dy * 1e6:.4g}) µm, F_grasping = "
                 f"{_uN(t.grasp_force) if t.grasp_force else 'auto, (2)-(3)'}, "
                 f"F_r = {_uN(t.rotation_force)}"),
    ]
    return [(_e(a), _e(v)) for a, v in rows]


def _outcome(trace: Trace) -> str:
    o = trace.outcome
    p = o.final_pose
    rows = [("result", _verdict(o.success, "success", "failure")),
            ("cause", _e(o.cause or "—"))]
    if o.failure is not None:
        e = o.failure
        who = f", finger {e.finger}" if e.finger else ""
        rows.append(("first failure", _e(f"{e.kind} at t = {e.t:.4f} s{who}: "
                                         f"{_values(e.values)}")))
    rows.append(("final pose", _e(f"x = {p.x * 1e6:.3f} µm, y = {p.y * 1e6:.3f} µm, "
                                  f"θ = {math.degrees(p.theta):.3f}°")))
    if o.pose_error is not None:
        dx, dy, dth = o.pose_error
        rows.append(("pose error", _e(f"{math.hypot(dx, dy) * 1e6:.3f} µm (dx = "
                                      f"{dx * 1e6:.3f} µm, dy = {dy * 1e6:.3f} µm), "
                                      f"dθ = {math.degrees(dth):.3f}°")))
    rows.append(("final substrate contact", _e(str(trace.substrate[-1]))))
    return _table(("", ""), rows)


def _figures() -> str:
    return (
        f'<figure><img src="{FILES["trajectories"]}" alt="finger base trajectories">'
        "<figcaption>Fig. 11(a) reproduced: each finger's base in the work plane with the "
        "object at the start, after the lift, after each rotation and at the end, and the "
        "base coordinates against time, phases shaded.</figcaption></figure>\n"
        f'<figure><img src="{FILES["forces"]}" alt="finger forces against time">'
        "<figcaption>Fig. 11(b) reproduced: force x and y of each finger on the object "
        "(simulated, solid; planned, dashed), phases shaded, events marked.</figcaption>"
        "</figure>\n"
        f'<figure><img src="{FILES["animation"]}" alt="animation of the run">'
        "<figcaption>The simulated run: object (thick side: its face first on the "
        f"substrate), fibre tips (enlarged ×{TIP_SCALE:g}), bases and bending vectors, supports, "
        "substrate.</figcaption></figure>"
    )


def _measures(trace: Trace, plan: Plan) -> str:
    rows = []
    for m in fig11_measures(trace, plan):
        rows.append((_e(m.name), _e(m.finger or "—"), _e(_measure_value(m)),
                     _e(_uN(m.reference)), _e(m.criterion), _verdict(m.ok, "ok", "no")))
    return _table(("figure", "finger", "measured", "paper", "criterion", ""), rows)


def _measure_value(m: Measure) -> str:
    if m.low is not None and m.high is not None:
        return f"{_uN(m.low)} – {_uN(m.high)} (median {_uN(m.value)})"
    return _uN(m.value)


def _timing(plan: Plan) -> str:
    t0, t1 = plan.manipulation_span()
    times = _table(("", "this plan", "paper"), [
        ("execution time (whole plan)", f"{plan.execution_time_s:.3g} s", "—"),
        ("lower bound from the stage limits", f"{plan.execution_time_lower_bound_s:.3g} s",
         "—"),
        ("grasp to place", f"{t1 - t0:.3g} s ({t0:.3g} – {t1:.3g} s)",
         f"{PAPER_TIME_S:.3g} s (not optimised)"),
    ])
    rows = []
    for name, r in plan.ranges().items():
        i = int(name.removeprefix("finger"))
        for axis, key in enumerate(("x_um", "y_um")):
            rows.append((str(i), "xy"[axis], f"{r[key]:.0f} µm",
                         f"{PAPER_RANGES_UM[i][axis]:.0f} µm"))
    ranges = _table(("finger", "axis", "this plan", "paper (Table III)"), rows)
    return (times + "\n<h3>Manipulation range, grasp to place</h3>\n" + ranges)


def _design(r: DesignReport) -> str:
    summary = _table(("quantity", "eq.", "value"), [(_e(a), _e(b), _e(c)) for a, b, c in [
        ("objects", "", f"{_um(r.side_min)} – {_um(r.side_max)}"),
        ("pull-off of the widest face", "(14)", _uN(r.pull_off)),
        ("normal force per finger", "(2)", f"≥ {_uN(r.grasp_normal_force_min)}"),
        ("grasping force per finger", "(3)", f"≥ {_uN(r.grasp_force_min)}"),
        ("finger stiffness k", "(1)", f"{r.stiffness:.4g} N/m"),
        ("bending at F_grasping", "(13b)", f"{_um(r.bending_at_grasp)} ({r.fibre_law})"),
        ("linear law's bending error at F_grasping", "(1)",
         f"{r.linear_law_error * 100:+.3g} % (elastica {_um(r.bending_at_grasp_elastica)})"),
        ("root stress at F_grasping", "(13a)", f"{r.root_stress_at_grasp / 1e9:.4g} GPa"),
        ("binding length constraint, as printed", "(16)", r.binding_length_constraint),
        ("rotation without regrasp (smallest)", "(7)",
         f"{math.degrees(r.rotation_max_without_regrasp):.4g}°"),
        ("regrasp feasible", "(8)", "yes" if r.regrasp_feasible else "no"),
        ("design", "", "feasible" if r.feasible else "infeasible"),
    ]])
    rows = []
    for kind, limits in (("limit", r.limits), ("caution", r.cautions)):
        for lim in limits:
            scale, unit = {"m": (1e6, " µm"), "Pa": (1e-9, " GPa")}.get(
                lim.unit, (1.0, f" {lim.unit}"))
            rows.append((_e(kind), _e(lim.rule), _e(lim.equation),
                         _e(f"{lim.value * scale:.4g}{unit}"),
                         _e(f"≤ {lim.limit * scale:.4g}{unit}"),
                         _verdict(lim.ok) if kind == "limit"
                         else _verdict(lim.ok, "ok", "caution"),
                         "" if lim.ok else _e(lim.message)))
    table = _table(("", "rule", "eq.", "value", "limit", "", "note"), rows)
    return summary + "\n<h3>Limits and cautions</h3>\n" + table


def _plan(plan: Plan) -> str:
    phases = _table(("phase", "start (s)", "end (s)", "fingers"), [
        (_e(p.name), f"{p.t_start:.3f}", f"{p.t_end:.3f}",
         _e(", ".join(str(f) for f in p.fingers) or "—")) for p in plan.phases])
    rows = []
    for c in plan.checks:
        scale, unit = c.display()
        rel = "≤" if c.upper else "≥"
        rows.append((_e(c.rule), _e(c.equation or "—"), _e(f"{c.value * scale:.4g}{unit}"),
                     _e(f"{rel} {c.limit * scale:.4g}{unit}"), _verdict(c.ok, "ok", "no")))
    checks = _table(("rule", "eq.", "value", "limit", ""), rows)
    return ("<h3>Phases</h3>\n" + phases + "\n<h3>Gait</h3>\n" + _gait(plan.gait)
            + "\n<h3>Checks</h3>\n" + checks)


def _gait(gait: GaitSummary) -> str:
    items = []
    if gait.pickup:
        items.append(f"pick-up by fingers {gait.pickup[0]} and {gait.pickup[1]}")
    if gait.grasp_force:
        items.append(f"grasp force {_uN(gait.grasp_force)}")
    for r in gait.regrasps:
        theta = math.nan if r.theta_deg is None else r.theta_deg
        items.append(f"regrasp at {theta:.4g}°: finger {r.new} takes over from finger "
                     f"{r.replaces}" + (f" on the {r.edge} edge" if r.edge else ""))
    if gait.rotation_steps_deg:
        items.append("rotation steps " + " + ".join(f"{s:.4g}°" for s in gait.rotation_steps_deg))
    return "<ul>" + "".join(f"<li>{_e(i)}</li>" for i in items) + "</ul>"


_VALUE_UNITS = {"normal": "N", "tangential": "N", "limit": "N", "pull": "N", "pull_off": "N",
                "force": "N", "bending": "m", "depth": "m", "abscissa": "m", "x": "m", "y": "m",
                "excursion": "m", "stress": "Pa", "yield": "Pa", "tilt": "rad", "theta": "rad"}


def _values(values: Any) -> str:
    """Event values in µm, µN, GPa and degrees."""
    out = []
    for k, v in dict(values).items():
        unit = _VALUE_UNITS.get(k)
        if isinstance(v, bool) or not isinstance(v, float) or unit is None:
            out.append(f"{k} = {v}")
        elif unit == "N":
            out.append(f"{k} = {v * 1e6:.4g} µN")
        elif unit == "m":
            out.append(f"{k} = {v * 1e6:.4g} µm")
        elif unit == "Pa":
            out.append(f"{k} = {v / 1e9:.4g} GPa")
        else:
            out.append(f"{k} = {math.degrees(v):.4g}°")
    return ", ".join(out)


def _events(trace: Trace) -> str:
    if not trace.events:
        return "<p>No events.</p>"
    rows = []
    for e in trace.events:
        kind = _e(e.kind)
        if e.kind in FAILURE_KINDS or e == trace.outcome.failure:
            kind = f'<span class="bad">{kind}</span>'
        rows.append((f"{e.t:.4f}", kind, _e(e.finger or "object"), _e(_values(e.values))))
    return _table(("t (s)", "event", "finger", "values"), rows)


def _files() -> str:
    names = [FILES[k] for k in ("plan", "design", "summary", "samples", "trajectories",
                                "forces", "animation")]
    return "<ul>" + "".join(f'<li><a href="{n}">{n}</a></li>' for n in names) + "</ul>"
