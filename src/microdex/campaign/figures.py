"""Campaign figures (matplotlib, Agg): success rate against each parameter, with its 95 %
Wilson interval, and the success map of a 2-D sweep."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np
import pyarrow as pa
from matplotlib.figure import Figure

from microdex.campaign.dists import Choice, Fixed
from microdex.campaign.params import PARAMETERS
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.stats import wilson

matplotlib.use("Agg")
import matplotlib.pyplot as plt

__all__ = ["Binned", "Margins", "binned_rate", "margins_of", "rate_figure", "success_map"]

BINS = 10
MAX_CATEGORIES = 12


@dataclass(frozen=True)
class Binned:
    """Success rate of trials grouped by one parameter (display units)."""

    x: np.ndarray
    width: np.ndarray
    trials: np.ndarray
    rate: np.ndarray
    low: np.ndarray
    high: np.ndarray
    categorical: bool


def binned_rate(table: pa.Table, spec: CampaignSpec, name: str, bins: int = BINS) -> Binned:
    """Rates per value of a swept / discrete parameter, else per equal-width bin."""
    p = PARAMETERS[name]
    v = np.asarray(table.column(name).to_numpy(zero_copy_only=False), float) * p.display_scale
    ok = np.asarray(table.column("success").to_pylist(), bool)
    dist = dict(spec.vary).get(name)
    uniq = np.unique(v)
    categorical = (name in [s.parameter for s in spec.sweep] or isinstance(dist, Choice | Fixed)
                   or (len(uniq) <= min(bins, MAX_CATEGORIES) and len(uniq) < len(v)))
    if categorical:
        idx = np.searchsorted(uniq, v)
        centres, widths = uniq, np.zeros(len(uniq))
    else:
        edges = np.linspace(v.min(), v.max(), bins + 1)
        idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, bins - 1)
        centres, widths = (edges[:-1] + edges[1:]) / 2, np.diff(edges)
    k = len(centres)
    n = np.bincount(idx, minlength=k)
    s = np.bincount(idx, weights=ok.astype(float), minlength=k).astype(int)
    keep = n > 0
    iv = np.array([wilson(int(a), int(b)) for a, b in zip(s, n, strict=True)]).reshape(-1, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n > 0, s / np.maximum(n, 1), np.nan)
    return Binned(centres[keep], widths[keep], n[keep], rate[keep], iv[keep, 0], iv[keep, 1],
                  bool(categorical))


Margins = dict[str, float]  # subplot parameters: left, right, bottom, top


def margins_of(fig: Figure) -> Margins:
    """A figure's subplot parameters (to lay out the next rate figure alike)."""
    p = fig.subplotpars
    return {"left": p.left, "right": p.right, "bottom": p.bottom, "top": p.top}


def rate_figure(table: pa.Table, spec: CampaignSpec, name: str,
                margins: Margins | None = None) -> Figure:
    """Success rate against parameter `name` with 95 % Wilson intervals; laid out tight, or
    with `margins` (those of an earlier rate figure: the same axes labels, the same size,
    without the cost of another tight layout)."""
    b = binned_rate(table, spec, name)
    fig, ax = plt.subplots(figsize=(5.0, 3.4), dpi=110)
    if not b.categorical:
        ax.bar(b.x, b.rate, width=b.width * 0.95, color="#9ecae1", edgecolor="#3182bd",
               label="rate per bin")
    yerr = np.clip([b.rate - b.low, b.high - b.rate], 0.0, None)  # rounding: never < 0
    ax.errorbar(b.x, b.rate, yerr=yerr, fmt="o-" if
                b.categorical else "o", color="#08519c", capsize=3, ms=4,
                label="95 % Wilson interval")
    for x, r, n in zip(b.x, b.rate, b.trials, strict=True):
        ax.annotate(f"{n}", (x, r), textcoords="offset points", xytext=(0, 6), ha="center",
                    fontsize=6, color="#555555")
    ax.set_ylim(-0.02, 1.08)
    ax.set_xlabel(PARAMETERS[name].label())
    ax.set_ylabel("success rate")
    ax.set_title(f"success against {name} ({int(b.trials.sum())} trials)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best", framealpha=0.8)
    if margins is None:
        fig.tight_layout()
    else:
        fig.subplots_adjust(**margins)
    return fig


def success_map(table: pa.Table, spec: CampaignSpec) -> Figure:
    """The 2-D sweep: success rate per cell (first sweep axis along x)."""
    if len(spec.sweep) != 2:
        raise ValueError("a success map needs a 2-D sweep")
    sx, sy = spec.sweep
    px, py = PARAMETERS[sx.parameter], PARAMETERS[sy.parameter]
    n = np.zeros((len(sy.values), len(sx.values)))
    s = np.zeros_like(n)
    cells = table.column("cell").to_pylist()
    ok = table.column("success").to_pylist()
    for c, o in zip(cells, ok, strict=True):
        i, j = divmod(int(c), len(sy.values))  # row-major: the last axis is fastest
        n[j, i] += 1
        s[j, i] += bool(o)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n > 0, s / np.maximum(n, 1), np.nan)
    fig, ax = plt.subplots(figsize=(6.0, 4.2), dpi=110)
    im = ax.imshow(rate, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0, vmax=1,
                   interpolation="nearest")
    for j in range(rate.shape[0]):
        for i in range(rate.shape[1]):
            txt = "-" if np.isnan(rate[j, i]) else f"{rate[j, i]:.2f}"
            ax.text(i, j, txt, ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(sx.values)), [f"{v * px.display_scale:.3g}" for v in sx.values],
                  fontsize=7)
    ax.set_yticks(range(len(sy.values)), [f"{v * py.display_scale:.3g}" for v in sy.values],
                  fontsize=7)
    ax.set_xlabel(px.label())
    ax.set_ylabel(py.label())
    per = int(n.max()) if n.size else 0
    ax.set_title(f"success rate per cell ({per} trials per cell)", fontsize=9)
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    return fig


def close(fig: Any) -> None:
    """Free a figure."""
    plt.close(fig)
