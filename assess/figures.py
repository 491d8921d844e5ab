"""The paper's figures of expected against actual, and one self-contained HTML report.

- Failure locations of the simulated against the actual runs (the paper's Figs 4 and 6):
  for each location where either side failed, the fraction of runs that stopped there, with
  success as one more outcome.
- Time to completion (Figs 5 and 7): the two duration distributions as histograms, with
  their normal fits and both KL estimates in the title.

Each figure is written as PNG and SVG (matplotlib, headless); the report embeds the SVG
inline and the PNG as a data URI, so it opens in a browser with no network and no files
beside it. All files are written to a temporary name and moved into place: a crash leaves
the last complete report, never half of one.
"""

from __future__ import annotations

import base64
import html
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfassess.assess.compare import RunRecord

MAX_LOCATIONS = 14  # the rest are summed into "other"
EXPECTED_COLOUR, ACTUAL_COLOUR = "#4C72B0", "#DD8452"


@dataclass(frozen=True)
class Figure:
    """One figure: its name, its title, and its PNG and SVG bytes."""

    name: str
    title: str
    png: bytes
    svg: str


def _short(location: str) -> str:
    """The innermost two levels of a location: what a reader needs on an axis."""
    parts = location.split(" / ")
    return " / ".join(parts[-2:]) if len(parts) > 2 else location


def _outcomes(runs: Sequence[RunRecord]) -> dict[str, float]:
    n = len(runs)
    out: dict[str, float] = {}
    for r in runs:
        key = "success" if r.success else r.failure_location
        out[key] = out.get(key, 0.0) + 1.0 / n
    return out


def _render(fig: Any, name: str, title: str) -> Figure:
    png, svg = io.BytesIO(), io.StringIO()
    # A fixed SVG hash salt and no date: the same runs give the same bytes.
    fig.savefig(png, format="png", dpi=110, metadata={"Software": None})
    fig.savefig(svg, format="svg", metadata={"Date": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Figure(name, title, png.getvalue(), svg.getvalue())


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # headless: no display on a robot or a CI machine
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "selfassess"
    return plt


def locations_figure(expected: Sequence[RunRecord], actual: Sequence[RunRecord],
                     task: str) -> Figure:
    """Where the simulated and the actual runs ended (the paper's Figs 4 and 6)."""
    plt = _pyplot()
    e, a = _outcomes(expected), _outcomes(actual)
    keys = sorted(set(e) | set(a), key=lambda k: (k != "success", -(e.get(k, 0) + a.get(k, 0)),
                                                   k))
    if len(keys) > MAX_LOCATIONS:
        head, rest = keys[:MAX_LOCATIONS - 1], keys[MAX_LOCATIONS - 1:]
        e["other"] = sum(e.get(k, 0.0) for k in rest)
        a["other"] = sum(a.get(k, 0.0) for k in rest)
        keys = [*head, "other"]
    y = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(keys) + 1.6))
    h = 0.4
    ax.barh(y - h / 2, [e.get(k, 0.0) for k in keys], h, color=EXPECTED_COLOUR,
            label=f"simulated ({len(expected)} runs)")
    ax.barh(y + h / 2, [a.get(k, 0.0) for k in keys], h, color=ACTUAL_COLOUR,
            label=f"actual ({len(actual)} runs)")
    ax.set_yticks(y, [_short(k) for k in keys], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("fraction of runs")
    title = f"Where runs of {task} ended"
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return _render(fig, "locations", title)


def durations_figure(expected: Sequence[RunRecord], actual: Sequence[RunRecord], task: str,
                     kl: dict[str, Any]) -> Figure:
    """The two time-to-completion distributions and their KL (the paper's Figs 5 and 7)."""
    plt = _pyplot()
    ed = np.array([r.duration for r in expected])
    ad = np.array([r.duration for r in actual])
    lo = float(min(ed.min(), ad.min()))
    hi = float(max(ed.max(), ad.max()))
    bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 31)
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.hist(ed, bins=bins, density=True, alpha=0.55, color=EXPECTED_COLOUR,
            label=f"simulated ({len(ed)} runs)")
    ax.hist(ad, bins=bins, density=True, alpha=0.55, color=ACTUAL_COLOUR,
            label=f"actual ({len(ad)} runs)")
    xs = np.linspace(bins[0], bins[-1], 400)
    for d, colour in ((ed, EXPECTED_COLOUR), (ad, ACTUAL_COLOUR)):
        if len(d) > 1 and d.std(ddof=1) > 0:
            mu, sd = d.mean(), d.std(ddof=1)
            ax.plot(xs, np.exp(-0.5 * ((xs - mu) / sd) ** 2) / (sd * np.sqrt(2 * np.pi)),
                    color=colour, lw=1.5)
    ax.set_xlabel("time to completion (s)")
    ax.set_ylabel("density")
    title = f"Time to completion of {task}"
    if kl.get("value") is not None:
        title += (f": D_KL(P_actual ‖ Q_expected) = {kl['value']:.3f} (normal fits), "
                  f"{kl['knn']:.3f} (1-NN)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _render(fig, "durations", title)


def _atomic_write(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def write_figures(figures: Sequence[Figure], out_dir: str) -> list[str]:
    """Write each figure as ``fig-NAME.png`` and ``fig-NAME.svg``; returns the paths."""
    paths = []
    for f in figures:
        for ext, data in (("png", f.png), ("svg", f.svg.encode("utf-8"))):
            path = os.path.join(out_dir, f"fig-{f.name}.{ext}")
            _atomic_write(path, data)
            paths.append(path)
    return paths


def _table(result: dict[str, Any]) -> str:
    rows = []
    for name in ("expected", "actual"):
        s = result[name]
        lo, hi = s["success_interval"]
        d = s["duration"]
        dur = f"{d['mean']:.1f} ± {d['std']:.1f}" if d else "–"
        rows.append(
            f"<tr class='{name}'><th>{name.capitalize()}</th><td>{s['runs']}</td>"
            f"<td>{s['success_probability']:.3f} ({lo:.3f}–{hi:.3f})</td><td>{dur}</td>"
            f"<td>{html.escape(s['most_likely_failure'] or 'none')}</td></tr>")
    return ("<table id='table-iii'><caption>Expected and actual performance (Table III)"
            "</caption><tr><th></th><th>runs</th><th>success (95% interval)</th>"
            "<th>duration (s)</th><th>most likely failure</th></tr>" + "".join(rows)
            + "</table>")


def _measures(result: dict[str, Any]) -> str:
    kl = result["duration_kl"]
    knn = "–" if kl["knn"] is None else f"{kl['knn']:.3f}"
    normal = "–" if kl["value"] is None else f"{kl['value']:.3f}"
    inside = "inside" if result["expected_inside_actual_interval"] else "outside"
    return ("<table id='table-iv'><caption>How far apart (Table IV)</caption>"
            f"<tr><th>duration D<sub>KL</sub>(P<sub>actual</sub> ‖ Q<sub>expected</sub>), "
            f"normal fits</th><td>{normal}</td></tr>"
            f"<tr><th>duration D<sub>KL</sub>, 1-nearest-neighbour estimator</th>"
            f"<td>{knn}</td></tr>"
            f"<tr><th>failure-location distance (total variation)</th>"
            f"<td>{result['failure_location_tv']:.3f}</td></tr>"
            f"<tr><th>expected success probability</th><td>{inside} the actual 95% "
            f"interval</td></tr>" + _noise_rows(result.get("noise")) +
            f"</table><p class='note'>{html.escape(result['note'])}</p>")


def _noise_rows(noise: dict[str, Any] | None) -> str:
    if not noise:
        return ""
    head = (f"from sampling noise alone at {noise['runs']} actual runs (mean; 95th "
            "percentile)")
    return (f"<tr><th colspan='2'>{head}</th></tr>"
            f"<tr><th>duration D<sub>KL</sub>, normal fits</th>"
            f"<td>{noise['kl_mean']:.3f}; {noise['kl_95']:.3f}</td></tr>"
            f"<tr><th>duration D<sub>KL</sub>, 1-nearest-neighbour</th>"
            f"<td>{noise['knn_mean']:.3f}; {noise['knn_95']:.3f}</td></tr>"
            f"<tr><th>failure-location total variation</th>"
            f"<td>{noise['tv_mean']:.3f}; {noise['tv_95']:.3f}</td></tr>")


# The page checks itself once loaded: every picture decoded and every inline SVG laid out.
# It writes what it found into the body's data attributes, which a headless browser's
# DOM dump shows (tests/test_figures.py).
_SELF_CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.querySelectorAll('img'));
  var svgs = Array.prototype.slice.call(document.querySelectorAll('figure svg'));
  var decoded = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; });
  var laidOut = svgs.filter(function (s) { var b = s.getBoundingClientRect();
                                           return b.width > 0 && b.height > 0; });
  document.body.dataset.images = imgs.length + '/' + decoded.length;
  document.body.dataset.svgs = svgs.length + '/' + laidOut.length;
  document.body.dataset.tables = String(document.querySelectorAll('table tr').length);
});
</script>"""

_STYLE = """<style>
body { font-family: sans-serif; max-width: 1000px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 4px 8px; text-align: left; font-size: 14px; }
caption { font-weight: bold; text-align: left; padding: 4px 0; }
figure { margin: 1.5em 0; } figure svg { max-width: 100%; height: auto; }
img { max-width: 100%; } .note { color: #555; font-size: 13px; }
</style>"""


def _strip_prolog(svg: str) -> str:
    """An SVG file's markup without its XML prolog and DOCTYPE, to inline in HTML."""
    i = svg.find("<svg")
    return svg[i:] if i >= 0 else svg


def report_html(result: dict[str, Any], task: str, figures: Sequence[Figure],
                provenance: str) -> str:
    """One self-contained HTML page: both tables and every figure (SVG inline, PNG as a
    data URI), with no external resource."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>Expected against actual: {html.escape(task)}</title>{_STYLE}</head>"
             f"<body><h1>Expected against actual: {html.escape(task)}</h1>"
             f"<p class='note'>{html.escape(provenance)}</p>",
             _table(result), _measures(result)]
    for f in figures:
        png = base64.b64encode(f.png).decode("ascii")
        parts.append(f"<figure id='fig-{f.name}'>{_strip_prolog(f.svg)}"
                     f"<figcaption>{html.escape(f.title)}</figcaption>"
                     f"<details><summary>the same figure as PNG</summary>"
                     f"<img alt='{html.escape(f.title)}' "
                     f"src='data:image/png;base64,{png}'></details></figure>")
    parts.append(_SELF_CHECK + "</body></html>")
    return "\n".join(parts)


def write_report(result: dict[str, Any], expected: Sequence[RunRecord],
                 actual: Sequence[RunRecord], task: str, out_dir: str,
                 provenance: str) -> list[str]:
    """The figures (PNG and SVG) and ``report.html`` in ``out_dir``; returns the paths."""
    figures = [locations_figure(expected, actual, task),
               durations_figure(expected, actual, task, result["duration_kl"])]
    paths = write_figures(figures, out_dir)
    page = os.path.join(out_dir, "report.html")
    _atomic_write(page, report_html(result, task, figures, provenance).encode("utf-8"))
    return [*paths, page]
