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

from selfassess.assess.engines.interpreter import RunRecord
from selfassess.assess.reports.intervals import kl_text
from selfassess.domains.files import make_dir, write_bytes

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
    ax.set_yticks(y, [_plain(_short(k)) for k in keys], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("fraction of runs")
    title = f"Where runs of {task} ended"
    ax.set_title(_plain(title), fontsize=10)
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
        title += (f": D_KL(P_actual ‖ Q_expected) = {kl_text(kl['value'])} (normal fits), "
                  f"{kl_text(kl['knn'])} (1-NN)")
    ax.set_title(_plain(title), fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _render(fig, "durations", title)


def _atomic_write(path: str, data: bytes) -> None:
    write_bytes(path, data, "a figure")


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
    knn, normal = kl_text(kl["knn"]), kl_text(kl["value"])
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
            f"<td>{kl_text(noise['kl_mean'])}; {kl_text(noise['kl_95'])}</td></tr>"
            f"<tr><th>duration D<sub>KL</sub>, 1-nearest-neighbour</th>"
            f"<td>{kl_text(noise['knn_mean'])}; {kl_text(noise['knn_95'])}</td></tr>"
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
    """The figures (PNG and SVG) and ``report.html`` in ``out_dir``; returns their names
    relative to ``out_dir`` (what a result lists, the same on every machine)."""
    # Everything is drawn before the directory is made: a figure that cannot be drawn
    # leaves nothing behind.
    figures = [locations_figure(expected, actual, task),
               durations_figure(expected, actual, task, result["duration_kl"])]
    html = report_html(result, task, figures, provenance).encode("utf-8")
    make_dir(out_dir, "the report")
    paths = write_figures(figures, out_dir)
    page = os.path.join(out_dir, "report.html")
    _atomic_write(page, html)
    return [os.path.relpath(p, out_dir) for p in (*paths, page)]


# The run's timeline (run.html): what the robot thought of the rest of its task, after every
# action, with the deviations it raised. Events are selfassess.event/1 documents.

P_COLOUR, FINISH_COLOUR, DEVIATION_COLOUR = "#4C72B0", "#DD8452", "#C44E52"


def _plain(text: str) -> str:
    """Text for matplotlib drawn as written: a ``$`` would start mathtext. Only ``$`` is
    escaped: outside mathtext matplotlib draws a backslash as it is, and ``\\$`` as ``$``."""
    return text.replace("$", r"\$")


def episodes(events: Sequence[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """The events split into episodes: each starts at its step 0 (an events file of
    ``selfassess execute --episodes N`` holds N of them)."""
    out: list[list[dict[str, Any]]] = []
    for e in events:
        if e["step"] == 0 or not out:
            out.append([])
        out[-1].append(e)
    return out


def _task_of(events: Sequence[dict[str, Any]]) -> str:
    """The task the events are of: the root of the first observed step's path."""
    for e in events:
        obs = e["observation"]
        if obs and obs.get("path"):
            return str(obs["path"]).split(" / ")[0]
    return "the task"


def _series(events: Sequence[dict[str, Any]]) -> dict[str, Any]:
    r = [e["reassessment"] for e in events]
    elapsed = np.array([e["elapsed"] for e in events], dtype=float)
    return {"t": elapsed,
            "p": np.array([x["success_probability"] for x in r]),
            "p_lo": np.array([x["success_interval"][0] for x in r]),
            "p_hi": np.array([x["success_interval"][1] for x in r]),
            "finish": np.array([e["expected_finish"] for e in events], dtype=float),
            "f_lo": elapsed + np.array([x["remaining_interval"][0] for x in r]),
            "f_hi": elapsed + np.array([x["remaining_interval"][1] for x in r])}


def _mark_deviations(axes: Sequence[Any], events: Sequence[dict[str, Any]],
                     s: dict[str, Any]) -> None:
    # A marker on both curves and the kinds beside the upper one; the reasons are in the
    # page's table, where a sentence has room. Neighbours' labels alternate in height.
    flagged = [i for i, e in enumerate(events) if e["deviations"]]
    for n, i in enumerate(flagged):
        e = events[i]
        kinds = ", ".join(sorted({d["kind"] for d in e["deviations"]}))
        for ax, y in zip(axes, (s["p"][i], s["finish"][i]), strict=True):
            ax.plot([s["t"][i]], [y], marker="X", ms=9, color=DEVIATION_COLOUR, ls="none")
        axes[0].annotate(_plain(kinds), (s["t"][i], s["p"][i]), textcoords="offset points",
                         xytext=(4, -12 - 9 * (n % 2)), fontsize=8, color=DEVIATION_COLOUR)


def timeline_figure(events: Sequence[dict[str, Any]], name: str = "timeline") -> Figure:
    """One episode's events drawn over its elapsed seconds: P(success from here) with its
    95% interval, and the expected finish with its 90% interval (elapsed plus the 5th and
    95th percentiles of the remaining time); every deviation marked with its kind. The top
    axis numbers the steps."""
    plt = _pyplot()
    s = _series(events)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.4), sharex=True)
    top.fill_between(s["t"], s["p_lo"], s["p_hi"], step="post", color=P_COLOUR, alpha=0.25,
                     label="95% interval")
    top.step(s["t"], s["p"], where="post", color=P_COLOUR, marker="o", ms=3,
             label="P(success from here)")
    top.set_ylim(-0.03, 1.03)
    top.set_ylabel("P(success from here)")
    bottom.fill_between(s["t"], s["f_lo"], s["f_hi"], step="post", color=FINISH_COLOUR,
                        alpha=0.25, label="90% interval")
    bottom.step(s["t"], s["finish"], where="post", color=FINISH_COLOUR, marker="o", ms=3,
                label="expected finish")
    bottom.plot(s["t"], s["t"], color="#888", lw=0.8, ls=":", label="now")
    bottom.set_ylabel("expected finish (s)")
    bottom.set_xlabel("elapsed (s)")
    _mark_deviations((top, bottom), events, s)
    steps = top.secondary_xaxis("top")
    steps.set_xticks(s["t"], [str(e["step"]) for e in events], fontsize=7)
    steps.set_xlabel("step", fontsize=8)
    for ax in (top, bottom):
        ax.legend(fontsize=8, loc="best")
    episode = events[0].get("episode")
    title = f"The run of {_task_of(events)}" + (f" ({episode})" if episode else "")
    fig.suptitle(_plain(title), fontsize=10)
    fig.tight_layout()
    return _render(fig, name, title)


def _event_row(e: dict[str, Any]) -> str:
    obs, score, r = e["observation"], e["score"], e["reassessment"]
    action = f"{obs['action']}({', '.join(obs['args'])})" if obs else "start"
    outcome = score["outcome"] if score else "–"
    duration = f"{obs['duration']:.1f}" if obs else "–"
    lo, hi = r["success_interval"]
    f_lo, f_hi = (e["elapsed"] + x for x in r["remaining_interval"])
    devs = "; ".join(f"<b>{html.escape(d['kind'])}</b>: {html.escape(d['reason'])}"
                     for d in e["deviations"]) or "–"
    cls = " class='deviation'" if e["deviations"] else ""
    return (f"<tr{cls}><td>{e['step']}</td><td>{html.escape(action)}</td>"
            f"<td>{html.escape(str(outcome))}</td><td>{duration}</td>"
            f"<td>{r['success_probability']:.3f} ({lo:.3f}–{hi:.3f})</td>"
            f"<td>{e['expected_finish']:.1f} ({f_lo:.1f}–{f_hi:.1f})</td><td>{devs}</td></tr>")


def _events_table(events: Sequence[dict[str, Any]], number: int) -> str:
    head = ("<tr><th>step</th><th>action</th><th>outcome</th><th>duration (s)</th>"
            "<th>P(success from here) (95% interval)</th>"
            "<th>expected finish (s) (90% interval)</th><th>deviations</th></tr>")
    episode = events[0].get("episode") or f"episode {number}"
    return (f"<table id='steps-{number}'><caption>The steps of {html.escape(episode)}"
            f"</caption>{head}" + "".join(_event_row(e) for e in events) + "</table>")


def _figure_html(f: Figure) -> str:
    png = base64.b64encode(f.png).decode("ascii")
    return (f"<figure id='fig-{f.name}'>{_strip_prolog(f.svg)}"
            f"<figcaption>{html.escape(f.title)}</figcaption>"
            f"<details><summary>the same figure as PNG</summary>"
            f"<img alt='{html.escape(f.title)}' src='data:image/png;base64,{png}'>"
            f"</details></figure>")


def timeline_figures(events: Sequence[dict[str, Any]]) -> list[Figure]:
    """One timeline figure an episode: ``timeline``, then ``timeline-2``, ..."""
    return [timeline_figure(ep, "timeline" if i == 1 else f"timeline-{i}")
            for i, ep in enumerate(episodes(events), start=1)]


def run_html(events: Sequence[dict[str, Any]], figures: Sequence[Figure],
             provenance: str) -> str:
    """One self-contained page of a run's events: each episode's timeline figure (SVG
    inline, PNG as a data URI) and its table of steps, one row an event."""
    eps = episodes(events)
    task = html.escape(_task_of(events))
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>The run of {task}</title>{_STYLE}"
             "<style>tr.deviation td { background: #fbe9e9; }</style></head>"
             f"<body><h1>The run of {task}</h1>"
             f"<p class='note'>{html.escape(provenance)}</p>"]
    for i, (ep, f) in enumerate(zip(eps, figures, strict=True), start=1):
        parts += [_figure_html(f), _events_table(ep, i)]
    parts.append(_SELF_CHECK + "</body></html>")
    return "\n".join(parts)


def write_run_page(events: Sequence[dict[str, Any]], out_dir: str,
                   provenance: str) -> list[str]:
    """The timeline figures (PNG and SVG) and ``run.html`` in ``out_dir``; returns the
    paths."""
    figures = timeline_figures(events)
    paths = write_figures(figures, out_dir)
    page = os.path.join(out_dir, "run.html")
    _atomic_write(page, run_html(events, figures, provenance).encode("utf-8"))
    return [*paths, page]


# The calibration suite's page (selfassess evaluate --suite): its entries, the pooled
# measures and a reliability diagram. ``result`` is a selfassess.suite-evaluation/1 document.

FIT_COLOUR, ENTRY_COLOUR = "#55A868", "#333333"


def reliability_figure(result: dict[str, Any]) -> Figure:
    """Expected against actual success: the runs binned by their expected probability
    (bars: the bin's mean expected probability and its actual rate), each entry with its
    Wilson 95% interval (vertical) and posterior interval (horizontal), the diagonal, and the
    fitted logistic calibration curve."""
    from selfassess.assess.reports.calibration import ECE_BINS, Group, logit, reliability_bins

    plt = _pyplot()
    rows = result["entries"]
    # The entries' names go in a key beside the plot, numbered at their points: names
    # written at the points overlapped wherever two tasks were expected alike.
    fig, (ax, key) = plt.subplots(1, 2, figsize=(11, 7), width_ratios=(7.5, 3.5))
    w = 0.4 / ECE_BINS
    for b in reliability_bins([Group(r["expected_success"], r["runs"], r["successes"])
                               for r in rows]):
        centre = (b["low"] + b["high"]) / 2
        ax.bar(centre - w / 2, b["expected"], w, color=EXPECTED_COLOUR, alpha=0.8)
        ax.bar(centre + w / 2, b["actual"], w, color=ACTUAL_COLOUR, alpha=0.8)
    # Labelled once, whatever the number of bins.
    ax.bar([0], [0], 0, color=EXPECTED_COLOUR, alpha=0.8, label="bin: mean expected P")
    ax.bar([0], [0], 0, color=ACTUAL_COLOUR, alpha=0.8, label="bin: actual rate")
    ax.plot([0, 1], [0, 1], ls="--", color="#888", lw=1, label="calibrated")
    fit = result["pooled"]["logistic"]
    if fit["slope"] is not None:
        xs = np.linspace(0.01, 0.99, 200)
        ys = 1 / (1 + np.exp(-(fit["intercept"] + fit["slope"] * logit(xs))))
        ax.plot(xs, ys, color=FIT_COLOUR, lw=2,
                label=f"logistic fit, slope {fit['slope']:.2f}")
    for i, r in enumerate(rows, start=1):
        p, a = r["expected_success"], r["actual_success"]
        lo, hi = r["actual_interval"]
        xerr = None
        if r["posterior_interval"]:
            plo, phi = r["posterior_interval"]
            xerr = [[max(p - plo, 0.0)], [max(phi - p, 0.0)]]
        ax.errorbar([p], [a], yerr=[[a - lo], [hi - a]], xerr=xerr, fmt="o", ms=4,
                    color=ENTRY_COLOUR, capsize=2, lw=0.8)
        # Alternate sides, so that two numbers at one point stay apart.
        ax.annotate(str(i), (p, a), textcoords="offset points",
                    xytext=(4, 3) if i % 2 else (-9, -9), fontsize=7, color=ENTRY_COLOUR)
    key.axis("off")
    key.text(0, 1, "\n".join(f"{i:>2}  {_plain(r['name'])}" for i, r in
                             enumerate(rows, start=1)),
             va="top", ha="left", fontsize=7, family="monospace", transform=key.transAxes,
             wrap=True)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("expected P(success)")
    ax.set_ylabel("actual success rate")
    chi2 = result["pooled"]["chi2"]
    title = (f"Reliability of {result['suite']}: {result['pooled']['runs']} actual runs, "
             f"χ² {chi2['value']:.1f} on {chi2['df']} df")
    ax.set_title(_plain(title), fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return _render(fig, "reliability", title)


def _cell(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _span(iv: Sequence[float] | None) -> str:
    return "–" if iv is None else f"{iv[0]:.3f}–{iv[1]:.3f}"


def _suite_row(r: dict[str, Any]) -> str:
    inside = "yes" if r["expected_inside_actual_interval"] else "<b>no</b>"
    within = {None: "–", True: "yes", False: "<b>no</b>"}[r["tv_within_noise"]]
    return (f"<tr><td>{html.escape(r['name'])}</td><td>{html.escape(r['task'])}</td>"
            f"<td>{r['seed']}</td><td>{r['successes']}/{r['runs']}</td>"
            f"<td>{r['expected_success']:.3f} ({_span(r['posterior_interval'])})</td>"
            f"<td>{r['actual_success']:.3f} ({_span(r['actual_interval'])})</td>"
            f"<td>{inside}</td><td>{r['failure_location_tv']:.3f}</td>"
            f"<td>{_cell(r['tv_noise_95'])}</td><td>{within}</td></tr>")


def _suite_entries(result: dict[str, Any]) -> str:
    head = ("<tr><th>entry</th><th>task</th><th>seed</th><th>successes</th>"
            "<th>expected P (posterior 95%)</th><th>actual (Wilson 95%)</th><th>inside</th>"
            "<th>failure-location TV</th><th>noise 95th pct</th><th>within noise</th></tr>")
    return ("<table id='suite-entries'><caption>Expected against actual, by entry</caption>"
            + head + "".join(_suite_row(r) for r in result["entries"]) + "</table>")


def _suite_pooled(result: dict[str, Any]) -> str:
    pooled = result["pooled"]
    fit, chi2 = pooled["logistic"], pooled["chi2"]
    slope = (f"{fit['slope']:.3f} ({_span(fit['slope_interval'])})" if fit["slope"] is not None
             else f"no fit: {html.escape(fit['reason'])}")
    intercept = ("–" if fit["intercept"] is None else
                 f"{fit['intercept']:.3f} ({fit['intercept_interval'][0]:.3f}–"
                 f"{fit['intercept_interval'][1]:.3f})")
    rows = [("runs (successes; expected)", f"{pooled['runs']} ({pooled['successes']}; "
             f"{pooled['expected_successes']:.1f})"),
            ("Brier score", f"{pooled['brier']:.4f}"),
            ("expected calibration error", f"{pooled['ece']['value']:.4f} "
             f"({html.escape(pooled['ece']['binning'])})"),
            ("logistic calibration slope (95%)", slope),
            ("logistic calibration intercept (95%)", intercept),
            ("pooled χ²", f"{chi2['value']:.2f} on {chi2['df']} df, p = "
             f"{_cell(chi2['p_value'], 4)}")]
    rows += [(f"target: {k.replace('_', ' ')}", {None: "–", True: "met", False: "missed"}[v])
             for k, v in result["targets"].items()]
    return ("<table id='suite-pooled'><caption>Pooled calibration</caption>"
            + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</table>")


def suite_html(result: dict[str, Any], figures: Sequence[Figure]) -> str:
    """One self-contained page of a suite's calibration: both tables and the figures."""
    name = html.escape(result["suite"])
    cap = result["runs_cap"]
    note = (f"At most {cap} actual runs an entry (--suite-runs): a smoke run, not the suite. "
            if cap is not None else "")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>Calibration suite {name}</title>{_STYLE}</head>"
             f"<body><h1>Calibration suite {name}</h1>"
             f"<p class='note'>{html.escape(note + result['description'])} Seeds: "
             f"{result['seed_block']['first']}–{result['seed_block']['last']}. "
             f"{html.escape(result['seed_block']['why'])}</p>",
             _suite_entries(result), _suite_pooled(result),
             *(_figure_html(f) for f in figures), _SELF_CHECK + "</body></html>"]
    return "\n".join(parts)


def write_suite_report(result: dict[str, Any], out_dir: str) -> list[str]:
    """The reliability diagram (PNG and SVG) and ``report.html`` in ``out_dir``; returns
    their names relative to ``out_dir``."""
    figures = [reliability_figure(result)]
    paths = write_figures(figures, out_dir)
    page = os.path.join(out_dir, "report.html")
    _atomic_write(page, suite_html(result, figures).encode("utf-8"))
    return [os.path.relpath(p, out_dir) for p in (*paths, page)]
