"""The paper's Fig. 11: (a) finger base trajectories, (b) finger forces against time.

Figures are built on matplotlib's Agg canvas (no display, no pyplot state) and take a Plan
(the intended motion and forces) or a Trace (what the simulator computed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.gridspec import GridSpec
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from microdex.atomic import write_atomic
from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.planning import Phase, Plan
from microdex.sim import FAILURE_KINDS, Trace
from microdex.viz.series import (
    FINGER_COLOURS,
    PHASE_COLOURS,
    Series,
    key_instants,
    pose_at,
    series_of,
)

UM = 1e6  # metres -> micrometres
UN = 1e6  # newtons -> micronewtons
FONT = 9
FORCE_COLOURS = ("#1f5fa8", "#d1495b")  # x, y
# Event markers on the force rows: kind -> (marker, colour, label).
EVENT_STYLE = {
    "contact_made": ("^", "#2a7f3f", "contact made"),
    "contact_lost": ("v", "#7a3fa0", "contact lost"),
    "slip_start": ("x", "#c0392b", "slip start"),
    "slip_end": ("+", "#c0392b", "slip end"),
    "substrate_detach": ("D", "#444444", "substrate detach"),
    "substrate_attach": ("s", "#444444", "substrate attach"),
}
FAILURE_MARKER, FAILURE_COLOUR = "*", "#d62728"  # dropped, overload, ...
OUTLINE_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _style(ax: Axes) -> None:
    ax.tick_params(labelsize=FONT - 1, direction="in", top=True, right=True)
    ax.grid(True, color="#dddddd", linewidth=0.5)
    ax.set_axisbelow(True)


def shade_phases(ax: Axes, phases: Sequence[Phase], *, label: bool) -> None:
    """Alternating light spans, one per phase (gid `phase:<name>`), names at the top."""
    for k, p in enumerate(phases):
        span = ax.axvspan(p.t_start, p.t_end, color=PHASE_COLOURS[k % 2], zorder=0, lw=0)
        span.set_gid(f"phase:{p.name}")
        if label:
            ax.text((p.t_start + p.t_end) / 2, 1.03, p.name, transform=ax.get_xaxis_transform(),
                    ha="left", va="bottom", rotation=40, rotation_mode="anchor",
                    fontsize=FONT - 1.5, color="#333333")


def fig_trajectories(data: Plan | Trace, *, scene: Scene | None = None) -> Figure:
    """Fig. 11(a): each finger's base in the work plane, with the object at the key
    instants and the substrate, and base x and y against time with the phases shaded.

    A Trace carries no scene: pass `scene` to draw the object (a Plan brings its own).
    """
    s = series_of(data, scene)
    fig = _figure(11.0, 5.0)
    gs = GridSpec(2, 2, figure=fig, width_ratios=(1.0, 1.25))
    ax = fig.add_subplot(gs[:, 0])
    ax_x = fig.add_subplot(gs[0, 1])
    ax_y = fig.add_subplot(gs[1, 1], sharex=ax_x)
    b = s.base * UM
    _plane(ax, s, b)
    for axis, (a, name) in enumerate(((ax_x, "x"), (ax_y, "y"))):
        _style(a)
        shade_phases(a, s.phases, label=axis == 0)
        for i in range(FINGER_COUNT):
            a.plot(s.t, b[:, i, axis], color=FINGER_COLOURS[i], lw=1.4,
                   gid=f"base{i + 1}_{name}")
        a.set_ylabel(f"base {name} (µm)", fontsize=FONT)
        a.set_xlim(float(s.t[0]), float(s.t[-1]))
    ax_x.tick_params(labelbottom=False)
    ax_x.set_title("(b) base coordinates against time", fontsize=FONT, pad=38)
    ax_y.set_xlabel("time (s)", fontsize=FONT)
    handles = [Line2D([], [], color=c, lw=1.4) for c in FINGER_COLOURS]
    labels = [f"finger {i + 1}" for i in range(FINGER_COUNT)]
    outlines, names = ax.get_legend_handles_labels()
    fig.legend(handles + outlines, labels + names, loc="outside lower center",
               ncols=4, fontsize=FONT - 1.5, frameon=False, handlelength=3)
    what = "planned" if s.source == "plan" else "simulated"
    fig.suptitle(f"Finger base trajectories ({what})", fontsize=FONT + 2)
    return fig


def _plane(ax: Axes, s: Series, b: np.ndarray) -> None:
    _style(ax)
    ax.set_aspect("equal", adjustable="box")
    if s.scene is not None:
        face = _resting_face(s.scene)
        instants = key_instants(s)
        for k, (t, name) in enumerate(instants):
            pose = Pose(*map(float, pose_at(s, t)))
            ls = OUTLINE_STYLES[k % len(OUTLINE_STYLES)]
            grey = str(0.7 - 0.6 * k / max(len(instants) - 1, 1))
            ax.add_patch(Polygon(pose.to_world(s.scene.body.points) * UM, closed=True,
                                 fill=False, ec=grey, lw=1.1, ls=ls, zorder=1,
                                 label=f"object, {name} ({t:.2f} s)", gid=f"outline:{name}"))
            # the face that rested on the substrate, thick, shows the orientation
            seg = pose.to_world(face) * UM
            ax.plot(seg[:, 0], seg[:, 1], color=grey, lw=3.5, ls=ls, solid_capstyle="butt",
                    zorder=1)
    for i in range(FINGER_COUNT):
        c = FINGER_COLOURS[i]
        ax.plot(b[:, i, 0], b[:, i, 1], color=c, lw=1.4, gid=f"path{i + 1}")
        ax.plot(b[0, i, 0], b[0, i, 1], "o", color=c, ms=5, mfc="white")
        ax.plot(b[-1, i, 0], b[-1, i, 1], "s", color=c, ms=4)
    level = (s.scene.substrate.level if s.scene is not None else 0.0) * UM
    ax.axhline(level, color="black", lw=1.5, gid="substrate")
    ax.relim()
    (x0, y0), (x1, y1) = ax.dataLim.get_points()
    pad = 0.05 * max(x1 - x0, y1 - y0)
    y0 = min(y0, level) - 2 * pad
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0, y1 + pad)
    ax.axhspan(y0, level, color="#d9d9d9", ec="#999999", hatch="////", lw=0, zorder=0)
    ax.set_xlabel("x (µm)", fontsize=FONT)
    ax.set_ylabel("y (µm)", fontsize=FONT)
    ax.set_title("(a) bases in the work plane (○ start, □ end); object at key instants,\n"
                 "thick side: the face first on the substrate", fontsize=FONT)


def _resting_face(scene: Scene) -> np.ndarray:
    e = scene.body.resting_edge()
    pts = scene.body.points
    return np.asarray([pts[e], pts[(e + 1) % len(pts)]])


def fig_forces(data: Trace | Plan, *, plan: Plan | None = None) -> Figure:
    """Fig. 11(b): force x and y of each finger on the object against time (µN), one row per
    finger, phases shaded and named, the trace's events marked.

    With a Trace and `plan`, the plan's intended forces are overlaid as dashed lines.
    """
    s = series_of(data)
    intended = series_of(plan) if plan is not None and s.source == "trace" else None
    fig = _figure(8.0, 6.6)
    axes = fig.subplots(FINGER_COUNT, 1, sharex=True)
    f = s.force * UN
    for i, ax in enumerate(axes):
        _style(ax)
        shade_phases(ax, s.phases, label=i == 0)
        ax.axhline(0.0, color="#888888", lw=0.6)
        for axis, name in enumerate("xy"):
            ax.plot(s.t, f[:, i, axis], color=FORCE_COLOURS[axis], lw=1.3,
                    label=f"$f_{name}$", gid=f"force{i + 1}_{name}")
            if intended is not None:
                ax.plot(intended.t, intended.force[:, i, axis] * UN, color=FORCE_COLOURS[axis],
                        lw=0.9, ls="--", alpha=0.8, label=f"$f_{name}$ planned",
                        gid=f"plan_force{i + 1}_{name}")
        _mark_events(ax, s, i + 1)
        ax.set_ylabel(f"finger {i + 1}\nforce (µN)", fontsize=FONT)
        ax.set_xlim(float(s.t[0]), float(s.t[-1]))
    axes[-1].set_xlabel("time (s)", fontsize=FONT)
    handles, labels = axes[0].get_legend_handles_labels()
    handles += [Line2D([], [], ls="", marker=m, color=c, ms=5, mfc="none" if m == "o" else c)
                for m, c, _ in _legend_events(s)]
    labels += [lab for _, _, lab in _legend_events(s)]
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5),
               fontsize=FONT - 1.5, frameon=False)
    what = "simulated" if s.source == "trace" else "planned"
    fig.suptitle(f"Force of each finger on the object ({what})", fontsize=FONT + 2)
    return fig


def _event_style(kind: str) -> tuple[str, str, str] | None:
    if kind in FAILURE_KINDS:
        return FAILURE_MARKER, FAILURE_COLOUR, kind.replace("_", " ")
    return EVENT_STYLE.get(kind)


def _legend_events(s: Series) -> list[tuple[str, str, str]]:
    seen: dict[str, tuple[str, str, str]] = {}
    for e in s.events:
        st = _event_style(e.kind)
        if st is not None:
            seen.setdefault(st[2], st)
    if s.failure is not None:
        seen["cause"] = ("o", FAILURE_COLOUR, f"cause of failure ({s.failure.kind})")
    return list(seen.values())


def _mark_events(ax: Axes, s: Series, finger: int) -> None:
    """Markers at the force of the finger at each of its events (object events: all rows)."""
    for e in s.events:
        st = _event_style(e.kind)
        if st is None or (e.finger is not None and e.finger != finger):
            continue
        marker, colour, _ = st
        if e.finger is None:
            ax.axvline(e.t, color=colour, lw=0.6, ls=":")
            y = 0.0
        else:  # on the larger of the finger's two force curves at that instant
            k = int(np.clip(np.searchsorted(s.t, e.t), 0, len(s.t) - 1))
            fk = s.force[k, finger - 1] * UN
            y = float(fk[np.argmax(np.abs(fk))])
        ax.plot(e.t, y, marker, color=colour, ms=5, mew=1.2, zorder=5, gid=f"event:{e.kind}")
        if e == s.failure:
            ax.plot(e.t, y, "o", ms=11, mfc="none", mec=FAILURE_COLOUR, mew=1.4, zorder=6,
                    gid="failure")


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 150) -> Path:
    """Write the figure as PNG atomically (temporary file, then rename)."""
    return write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))
