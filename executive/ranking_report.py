"""The ranking report as a terminal table, Markdown, and a self-contained HTML page."""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from selfassess.executive.rank import Entry, Ranking

LABELS = {"success": "P(success)", "time": "E[duration] (s)", "deadline": "P(success in time)",
          "reward": "E[reward]"}


def _row(e: Entry) -> tuple[str, ...]:
    a = e.scored.assessment
    lo, hi = a.success_interval
    d = a.duration
    mlf = a.most_likely_failure
    return (str(e.rank), str(e.number), f"{e.score:.3f}",
            f"{e.interval[0]:.3f}–{e.interval[1]:.3f}",
            f"{a.success_probability:.3f} ({lo:.2f}–{hi:.2f})",
            f"{d.mean:.1f} ± {d.std:.1f}" if d else "-",
            f"{mlf.step} ({mlf.probability:.2f})" if mlf else "none")


HEAD = ("rank", "plan", "score", "95% interval", "success (95%)", "duration (s)",
        "most likely failure")


def text(r: Ranking) -> str:
    """A terminal table, the reason, and each plan's steps."""
    rows = [HEAD, *(_row(e) for e in r.entries)]
    widths = [max(len(row[i]) for row in rows) for i in range(len(HEAD))]
    out = [f"Ranking {len(r.entries)} candidate plan(s) for {r.task} by "
           f"{LABELS[r.options.by]}" + (f" (deadline {r.options.deadline:g} s)"
                                        if r.options.by == "deadline" else ""),
           f"planner {r.planner['engine']}, method {r.planner['method']}, "
           f"{r.runs} runs per plan, seed {r.seed}, {r.mode} semantics", ""]
    for row in rows:
        out.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    out += ["", f"Choice: {r.reason}."]
    for e in r.entries:
        out += ["", f"plan {e.number} ({e.candidate.origin}): {len(e.steps)} steps",
                "  " + "; ".join(e.steps)]
    return "\n".join(out)


def markdown(r: Ranking) -> str:
    """A Markdown report."""
    out = [f"# Ranking for {r.task}", "",
           f"By {LABELS[r.options.by]}; planner `{r.planner['engine']}`, method "
           f"`{r.planner['method']}`; {r.runs} runs per plan, seed {r.seed}, {r.mode} "
           "semantics.", "", "| " + " | ".join(HEAD) + " |",
           "|" + "---|" * len(HEAD)]
    out += ["| " + " | ".join(_row(e)) + " |" for e in r.entries]
    out += ["", f"**Choice:** {r.reason}."]
    for e in r.entries:
        out += ["", f"## Plan {e.number} ({e.candidate.origin})", ""]
        out += [f"{i}. `{s}`" for i, s in enumerate(e.steps, start=1)]
    return "\n".join(out) + "\n"


def _bars(items: list[tuple[str, float]], width: int = 520) -> str:
    h = 18
    svg = [f'<svg width="{width + 260}" height="{h * len(items) + 4}" role="img">']
    for i, (label, p) in enumerate(items):
        y = i * h + 2
        svg.append(f'<text x="0" y="{y + 13}" font-size="11">{html.escape(label[:40])}</text>'
                   f'<rect x="260" y="{y}" width="{max(1.0, p * width):.1f}" height="{h - 4}" '
                   f'fill="{"#4c9a2a" if label == "success" else "#c0392b"}"/>'
                   f'<text x="{265 + p * width:.1f}" y="{y + 13}" font-size="11">{p:.3f}</text>')
    svg.append("</svg>")
    return "".join(svg)


def _histogram(durations: tuple[float, ...], lo: float, hi: float, width: int = 520,
               height: int = 120) -> str:
    if not durations:
        return ""
    counts, edges = np.histogram(durations, bins=30, range=(lo, hi if hi > lo else lo + 1))
    top = max(int(counts.max()), 1)
    bw = width / len(counts)
    svg = [f'<svg width="{width + 40}" height="{height + 24}" role="img">']
    for i, c in enumerate(counts):
        bh = c / top * height
        svg.append(f'<rect x="{i * bw:.1f}" y="{height - bh:.1f}" width="{bw - 1:.1f}" '
                   f'height="{bh:.1f}" fill="#2e6da4"/>')
    svg.append(f'<text x="0" y="{height + 16}" font-size="11">{edges[0]:.0f} s</text>'
               f'<text x="{width - 40}" y="{height + 16}" font-size="11">{edges[-1]:.0f} s'
               "</text></svg>")
    return "".join(svg)


def page(r: Ranking) -> str:
    """A self-contained HTML page: the table, and per plan a failure-location chart and its
    duration distribution (inline SVG: no network, no scripts)."""
    everything = [d for e in r.entries for d in e.scored.assessment.durations]
    lo, hi = (min(everything), max(everything)) if everything else (0.0, 1.0)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in _row(e)) + "</tr>"
                   for e in r.entries)
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>Ranking for {html.escape(r.task)}</title><style>",
        "body{font-family:sans-serif;margin:2em;max-width:70em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 8px;font-size:13px}th{background:#eee}"
        "code{font-size:12px}</style></head><body>",
        f"<h1>Ranking for {html.escape(r.task)}</h1>",
        f"<p>By {html.escape(LABELS[r.options.by])}; planner "
        f"<code>{html.escape(r.planner['engine'])}</code>, method "
        f"<code>{html.escape(r.planner['method'])}</code>; {r.runs} runs per plan, seed "
        f"{r.seed}, {r.mode} semantics.</p>",
        "<table><tr>" + "".join(f"<th>{h}</th>" for h in
                                ("rank", "plan", "score", "95% interval", "success (95%)",
                                 "duration (s)", "most likely failure")) + f"</tr>{rows}</table>",
        f"<p><b>Choice:</b> {html.escape(r.reason)}.</p>",
    ]
    for e in r.entries:
        a = e.scored.assessment
        items = [("success", a.success_probability)]
        items += [(loc.step, loc.probability) for loc in a.failure_locations[:8]]
        parts += [f"<h2>Plan {e.number} <small>({html.escape(e.candidate.origin)})</small></h2>",
                  "<p>" + " → ".join(f"<code>{html.escape(s)}</code>" for s in e.steps) + "</p>",
                  "<h3>Where it ends</h3>", _bars(items),
                  "<h3>Time to completion</h3>", _histogram(a.durations, lo, hi)]
    parts.append("</body></html>")
    return "\n".join(parts)


def plans_json(planner: dict[str, Any], plans: list[Any]) -> dict[str, Any]:
    """The JSON of ``selfassess plan``."""
    return {"schema": "selfassess.plans/1", "planner": planner,
            "plans": [{"candidate": i, "origin": c.origin,
                       "actions": [f"{n}({', '.join(a)})" for n, a in c.steps]}
                      for i, c in enumerate(plans, start=1)]}
