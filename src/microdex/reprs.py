"""Short reprs and notebook HTML for microdex objects: units (µm, µN, °), tables, small SVGs.

A leaf module (it imports nothing of microdex) so that every layer can use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from html import escape

import numpy as np
from numpy.typing import ArrayLike

FINGER_COLOURS = ("#1f5fa8", "#d1495b", "#2a9d58")  # fingers 1, 2, 3, as in the figures
OBJECT_COLOUR = "#555555"
MAX_PATH_POINTS = 200  # per path in a figure: a notebook figure stays a few kilobytes


def um(x: float) -> str:
    """A length in metres shown in micrometres."""
    return f"{x * 1e6:.4g} µm"


def uN(x: float) -> str:
    """A force in newtons shown in micronewtons."""
    return f"{x * 1e6:.4g} µN"


def deg(rad: float) -> str:
    """An angle in radians shown in degrees."""
    return f"{math.degrees(rad):.4g}°"


def html_table(rows: Iterable[Sequence[object]], header: Sequence[str] = (),
               caption: str = "") -> str:
    """An HTML table of the rows' text (escaped); `caption` and `header` are optional."""
    out = ["<table>"]
    if caption:
        out.append(f"<caption style='text-align:left'><b>{escape(caption)}</b></caption>")
    if header:
        out.append("<tr>" + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr>")
    for row in rows:
        out.append("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in row) + "</tr>")
    out.append("</table>")
    return "".join(out)


def html_block(*parts: str) -> str:
    """Tables and figures side by side, wrapping on narrow screens."""
    cells = "".join(f"<div style='margin-right:1.5em'>{p}</div>" for p in parts)
    return f"<div style='display:flex;flex-wrap:wrap;align-items:flex-start'>{cells}</div>"


def svg_figure(polygons: Sequence[tuple[ArrayLike, str]] = (),
               paths: Sequence[tuple[ArrayLike, str]] = (), width: int = 260) -> str:
    """A small inline SVG of closed `polygons` and open `paths` (points (N, 2) in metres,
    work frame, y up), each with its colour, fitted in `width` pixels with a scale bar."""
    shapes = [(np.asarray(p, dtype=float).reshape(-1, 2), c, True) for p, c in polygons]
    shapes += [(_thinned(np.asarray(p, dtype=float).reshape(-1, 2)), c, False)
               for p, c in paths]
    pts = np.concatenate([s for s, _, _ in shapes]) if shapes else np.zeros((1, 2))
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        pts = np.zeros((1, 2))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-6))
    pad, scale = 0.08 * span, (width - 20) / (1.16 * span)
    height = int((hi[1] - lo[1] + 2 * pad) * scale) + 36

    def xy(p: np.ndarray) -> str:
        return " ".join(f"{10 + (x - lo[0] + pad) * scale:.1f},"
                        f"{height - 26 - (y - lo[1] + pad) * scale:.1f}"
                        for x, y in p if math.isfinite(x) and math.isfinite(y))

    body = []
    for p, colour, closed in shapes:
        tag = "polygon" if closed else "polyline"
        fill = "#00000010" if closed else "none"
        body.append(f"<{tag} points='{xy(p)}' fill='{fill}' stroke='{escape(colour)}' "
                    "stroke-width='1.3'/>")
    bar = 10 ** math.floor(math.log10(span / 2))  # a round length near a third of the span
    bar_px = bar * scale
    body.append(f"<line x1='10' y1='{height - 8}' x2='{10 + bar_px:.1f}' y2='{height - 8}' "
                "stroke='black' stroke-width='2'/>")
    body.append(f"<text x='{14 + bar_px:.1f}' y='{height - 4}' font-size='10'>"
                f"{escape(um(bar))}</text>")
    return (f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' "
            f"viewBox='0 0 {width} {height}'>{''.join(body)}</svg>")


def _thinned(path: np.ndarray, most: int = MAX_PATH_POINTS) -> np.ndarray:
    """At most about `most` points of a path, evenly chosen, its ends kept."""
    if len(path) <= most:
        return path
    keep = np.unique(np.linspace(0, len(path) - 1, most).round().astype(int))
    return path[keep]
