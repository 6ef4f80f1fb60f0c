"""The campaign's figures as PNG files and `campaign.html`: a self-contained page (images
inlined as data URIs, no external resources) with the summary, causes and figures."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import TYPE_CHECKING

from microdex.atomic import write_bytes_atomic, write_text_atomic
from microdex.campaign.dists import Fixed
from microdex.campaign.figures import Margins, close, margins_of, rate_figure, success_map
from microdex.campaign.params import PARAMETERS

if TYPE_CHECKING:
    from microdex.campaign.results import CampaignResult

__all__ = ["HTML", "html_fragment", "write_report"]

HTML = "campaign.html"


def _png(fig: object) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")  # type: ignore[attr-defined]
    close(fig)
    return buf.getvalue()


def figures(result: CampaignResult) -> dict[str, bytes]:
    """PNG bytes by file name: one rate figure per parameter that takes several values,
    and the map of a 2-D sweep."""
    out: dict[str, bytes] = {}
    if len(result.spec.sweep) == 2:
        out["success_map.png"] = _png(success_map(result.table, result.spec))
    fixed = {n for n, d in result.spec.vary if isinstance(d, Fixed)}
    margins: Margins | None = None  # the first rate figure's tight layout serves them all
    for name in result.spec.parameters:
        if name in fixed:  # one value: nothing to plot against
            continue
        fig = rate_figure(result.table, result.spec, name, margins)
        margins = margins or margins_of(fig)
        out[f"success_vs_{name}.png"] = _png(fig)
    return out


def html_fragment(result: CampaignResult, images: dict[str, bytes]) -> str:
    """A `<section>` with the summary, the causes and the figures (inline images)."""
    s = result.summary()
    lo, hi = s["interval95"]
    rate = s["success_rate"]
    e = html.escape
    rows = "".join(f"<tr><td>{e(c['cause'])}</td><td>{c['count']}</td>"
                   f"<td>{100 * c['fraction_of_failures']:.1f} %</td></tr>" for c in s["causes"])
    params = "".join(
        f"<tr><td>{e(n)}</td><td>{e(PARAMETERS[n].help)}</td><td>{e(str(d))}</td></tr>"
        for n, d in list(s["spec"]["vary"].items())
        + [(w["parameter"], {"sweep": w["values"]}) for w in s["spec"]["sweep"]])
    imgs = "".join(
        f'<figure><img alt="{e(k)}" src="data:image/png;base64,'
        f'{base64.b64encode(v).decode("ascii")}"><figcaption>{e(k)}</figcaption></figure>'
        for k, v in images.items())
    state = " (interrupted)" if s["interrupted"] else ""
    head = ("no trial finished" if rate is None else
            f"{s['successes']}/{s['completed']} succeeded: <b>{100 * rate:.1f} %</b> "
            f"(95 % Wilson interval {100 * lo:.1f}-{100 * hi:.1f} %)")
    tps = s["trials_per_s"] or 0.0
    return (
        f'<section class="microdex-campaign"><h2>Robustness campaign{state}</h2>'
        f"<p>scene {e(s['scene'])}, seed {s['spec']['seed']}: {head}</p>"
        f"<p>{s['completed']} of {s['requested']} trials in {s['elapsed_s']:.1f} s "
        f"({tps:.1f} trials/s, {e(s['executor'])}, {s['workers']} workers)</p>"
        f"<h3>Failure causes</h3><table><tr><th>cause</th><th>trials</th>"
        f"<th>of failures</th></tr>{rows}</table>"
        f"<h3>Parameters (SI)</h3><table><tr><th>name</th><th>meaning</th>"
        f"<th>distribution</th></tr>{params}</table>"
        f"<h3>Figures</h3>{imgs}</section>")


def write_report(result: CampaignResult, directory: Path) -> Path:
    """Write the PNG figures and `campaign.html` into `directory` (atomically); remove the
    campaign figures there that this result does not have (an earlier campaign's)."""
    images = figures(result)
    for name, data in images.items():
        write_bytes_atomic(directory / name, data)
    for pattern in ("success_vs_*.png", "success_map.png"):
        for stale in directory.glob(pattern):
            if stale.name not in images:
                stale.unlink()
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>microdex campaign"
            "</title><style>body{font-family:sans-serif;margin:2em;max-width:70em}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;"
            "font-size:90%}figure{display:inline-block;margin:.5em}img{max-width:34em}"
            "</style></head><body>" + html_fragment(result, images) + "</body></html>\n")
    return write_text_atomic(directory / HTML, page)
