"""An animated GIF of a simulated run: object, fibre tips, bases, bending, supports, substrate.

Frames are drawn on one matplotlib Agg figure whose artists are updated in place, converted
to palette images with Pillow and written as one GIF (no pyplot, no display).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from PIL import Image

from microdex.atomic import write_atomic
from microdex.mechanics.supports import support_templates
from microdex.model import FINGER_COUNT, Pose, Scene
from microdex.planning import Phase
from microdex.sim import Trace
from microdex.viz.series import FINGER_COLOURS, phase_spans

UM = 1e6


def frame_times(t: np.ndarray, fps: float, max_frames: int) -> np.ndarray:
    """Evenly spaced frame times over the run: real time at `fps`, at most `max_frames`."""
    t0, t1 = float(t[0]), float(t[-1])
    n = int(min(max_frames, max(2, math.ceil((t1 - t0) * fps) + 1)))
    return np.linspace(t0, t1, n)


def view_box(trace: Trace, scene: Scene, margin: float = 0.6) -> tuple[float, float, float, float]:
    """The region the object covers over the run, widened by `margin` circumradii (µm):
    (x0, x1, y0, y1), including some substrate."""
    r = scene.body.circumradius
    x, y = trace.obj_pose[:, 0], trace.obj_pose[:, 1]
    pad = (1.0 + margin) * r
    level = scene.substrate.level
    y0 = min(float(y.min()) - pad, level - 0.25 * r)
    return ((float(x.min()) - pad) * UM, (float(x.max()) + pad) * UM, y0 * UM,
            (float(y.max()) + pad) * UM)


def _phase_at(phases: tuple[Phase, ...], t: float) -> str:
    name = ""
    for p in phases:
        if p.t_start <= t <= p.t_end:
            name = p.name
    return name


def animate(trace: Trace, path: str | Path, *, scene: Scene, fps: float = 20.0,
            max_frames: int = 120, tip_scale: float = 2.0, size_px: int = 420) -> Path:
    """Write an animated GIF of `trace` to `path` (atomically) and return the path.

    Frames are evenly spaced in time (real time at `fps` unless `max_frames` caps them, then
    faster; the clock in the corner is the simulated time). Tips are circles of radius
    `tip_scale` × R_d (the caption says when they are enlarged), bending vectors run from
    each tip to its base, supports are the station triangles at the bases (clipped to the
    object's region), the substrate is the grey band below y = level; the object's face that
    first rested on the substrate is drawn thick to show its orientation.
    """
    if max_frames < 2 or fps <= 0:
        raise ValueError("animate needs max_frames >= 2 and fps > 0")
    fig = Figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.13, 0.11, 0.84, 0.84))
    x0, x1, y0, y1 = view_box(trace, scene)
    side = max(x1 - x0, y1 - y0)
    cx = (x0 + x1) / 2
    ax.set_xlim(cx - side / 2, cx + side / 2)
    ax.set_ylim(y0, y0 + side)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7, direction="in")
    ax.set_xlabel("x (µm)", fontsize=8)
    ax.set_ylabel("y (µm)", fontsize=8)
    level = scene.substrate.level * UM
    ax.axhspan(ax.get_ylim()[0], level, color="#d9d9d9", zorder=0, lw=0)
    ax.axhline(level, color="black", lw=1.2)
    artists = _Artists(ax, scene, tip_scale)
    note = "tips to scale" if tip_scale == 1.0 else f"tips enlarged ×{tip_scale:g}"
    ax.text(0.98, 0.02, note, transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
            color="#555555")
    phases = phase_spans(trace.phases)
    times = frame_times(trace.t, fps, max_frames)
    frames: list[Image.Image] = []
    palette: Image.Image | None = None
    canvas.draw()  # the still parts once; the moving ones are blitted over them per frame
    background = canvas.copy_from_bbox(fig.bbox)
    for tf in times:
        k = int(np.clip(np.searchsorted(trace.t, tf, side="right") - 1, 0, len(trace.t) - 1))
        artists.update(trace, k, f"t = {tf:5.2f} s  {_phase_at(phases, float(tf))}")
        canvas.restore_region(background)
        for a in artists.moving:
            ax.draw_artist(a)
        rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(),
                               "raw", "RGBA", 0, 1).convert("RGB")
        if palette is None:
            palette = rgb.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        frames.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    duration = max(round(1000 / fps), 20)

    def write(tmp: Path) -> None:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=duration, loop=0, disposal=1)

    return write_atomic(path, write)


class _Artists:
    """The moving parts of one frame, updated in place."""

    def __init__(self, ax: Axes, scene: Scene, tip_scale: float) -> None:
        self.scene = scene
        self.templates = [t * UM for t in support_templates(scene.station)]
        self.body = Polygon(scene.body.points * UM, closed=True, fc="#b8c4d6", ec="#2b3a55",
                            lw=1.2, zorder=2)
        ax.add_patch(self.body)
        e = scene.body.resting_edge()
        self.face = np.asarray([scene.body.points[e],
                                scene.body.points[(e + 1) % len(scene.body.points)]])
        (self.face_line,) = ax.plot([], [], color="#2b3a55", lw=3.5, solid_capstyle="butt",
                                    zorder=2)
        self.supports: list[Polygon] = []
        self.tips: list[Circle] = []
        self.bends: list[Line2D] = []
        self.bases: list[Line2D] = []
        for i in range(FINGER_COUNT):
            c = FINGER_COLOURS[i]
            sup = Polygon(self.templates[i], closed=True, fc=c, alpha=0.18, ec=c, lw=0.8,
                          zorder=1)
            ax.add_patch(sup)
            self.supports.append(sup)
            tip = Circle((0.0, 0.0), scene.finger.radius * tip_scale * UM, fc=c, ec="black",
                         lw=0.5, zorder=4)
            ax.add_patch(tip)
            self.tips.append(tip)
            (bend,) = ax.plot([], [], color=c, lw=1.2, zorder=3)
            (base,) = ax.plot([], [], "s", color=c, ms=4, zorder=3, label=f"finger {i + 1}")
            self.bends.append(bend)
            self.bases.append(base)
        ax.legend(fontsize=7, loc="upper right", frameon=False, handletextpad=0.3)
        self.clock = ax.text(0.02, 0.98, "", transform=ax.transAxes, ha="left", va="top",
                             fontsize=8, family="monospace")
        self.moving: list[Artist] = [*self.supports, self.body, self.face_line,
                                     *self.bends, *self.bases,
                                     *self.tips, self.clock]
        for a in self.moving:
            a.set_animated(True)

    def update(self, trace: Trace, k: int, label: str) -> None:
        pose = Pose(*map(float, trace.obj_pose[k]))
        self.body.set_xy(pose.to_world(self.scene.body.points) * UM)
        face = pose.to_world(self.face) * UM
        self.face_line.set_data(face[:, 0], face[:, 1])
        for i in range(FINGER_COUNT):
            b = trace.base[k, i] * UM
            f = trace.tip[k, i] * UM
            self.supports[i].set_xy(self.templates[i] + b)
            self.tips[i].set_center((float(f[0]), float(f[1])))
            self.bends[i].set_data([f[0], b[0]], [f[1], b[1]])
            self.bases[i].set_data([b[0]], [b[1]])
        self.clock.set_text(label)
