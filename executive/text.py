"""Assessments and comparisons as text: the tables a person reads in a terminal (the commands
print them)."""

from __future__ import annotations

from typing import Any

from selfassess.assess.engines.interpreter import location
from selfassess.assess.reports.intervals import Summary, kl_text
from selfassess.assess.reports.report import Assessment, Location
from selfassess.executive.episodes import Finished, trace_lines

STANDIN_WARNING = ("! learned from a stand-in stochastic model of the FetchIt! actions, "
                   "not from a robot or a physical simulation")


def _dur(s: Summary | None) -> str:
    if s is None:
        return "no runs"
    q = s.quantiles
    return (f"mean {s.mean:7.1f}  std {s.std:6.1f}   5% {q[5]:7.1f}  50% {q[50]:7.1f}  "
            f"95% {q[95]:7.1f}")


def _loc_rows(locs: tuple[Location, ...], limit: int) -> list[str]:
    rows = [f"  {'p':>6}  {'95% interval':>13}  location"]
    for loc in locs[:limit]:
        lo, hi = loc.interval
        rows.append(f"  {loc.probability:6.3f}  {lo:5.3f}–{hi:5.3f}  {loc.path}")
        if loc.reason:
            rows.append(f"  {'':6}  {'':13}    {loc.reason}")
    if len(locs) > limit:
        rows.append(f"  ... {len(locs) - limit} more (see --json)")
    return rows


def assessment_text(a: Assessment, *, limit: int = 8) -> str:
    """The assessment as text."""
    lo, hi = a.success_interval
    out = [
        f"Task            {a.task}",
        f"Semantics       {a.mode}      runs {a.runs}      seed {a.seed}",
        f"Experience      {a.experience}",
        *([f"What if         {'; '.join(a.what_if)}"] if a.what_if else []),
    ]
    if a.standin:
        out.append(f"                {STANDIN_WARNING}")
    out += [
        "",
        f"Success probability  {a.success_probability:.3f}   95% interval {lo:.3f}–{hi:.3f} "
        f"({a.successes} of {a.runs} simulated runs)",
        *([f"  from experience    {a.posterior.sentence(a.success_probability)} "
           f"({a.posterior.draws} posterior draws × {a.posterior.runs_per_draw} runs)"]
          if a.posterior is not None else []),
        f"Duration (s), all    {_dur(a.duration)}",
        f"  successful runs    {_dur(a.duration_success)}",
    ]
    mlf = a.most_likely_failure
    if mlf is not None:
        out.append(f"Most likely failure  {mlf.step}  (p = {mlf.probability:.3f}, at "
                   f"{mlf.path})")
    else:
        out.append("Most likely failure  none: every simulated run succeeded")
    if a.exact is not None:
        out.append(f"Exact evaluator      success {a.exact.success_probability:.4f}, "
                   f"expected duration {a.exact.expected_duration:.2f} s")
    if a.failure_locations:
        out += ["", "Failure locations: where execution stopped"]
        out += _loc_rows(a.failure_locations, limit)
        for level, locs in a.by_level.items():
            if level == max(a.by_level) or len(a.by_level) == 1:
                continue
            out += ["", f"Failure locations at level {level}"]
            out += _loc_rows(locs, limit)
        if a.mode == "monitor":
            out += ["", "Root causes: the step whose unmet success literal was needed"]
            out += _loc_rows(a.root_causes, limit)
        out += ["", "Failure states: how the failed runs left the world (vs. the start)"]
        for fs in a.failure_states[:limit]:
            change = " ".join([*(f"+{x}" for x in fs.added), *(f"-{x}" for x in fs.removed)])
            mode = f"[{fs.mode}] " if fs.mode else ""
            out.append(f"  {fs.probability:6.3f}  {mode}{change or '(unchanged)'}")
        if len(a.failure_states) > limit:
            out.append(f"  ... {len(a.failure_states) - limit} more (see --json)")
    out += ["", f"Backed off ({len(a.backed_off)})"]
    out += [f"  {b}" for b in a.backed_off[:limit]] or ["  nothing: every estimate has data "
                                                        "of its own"]
    if len(a.backed_off) > limit:
        out.append(f"  ... {len(a.backed_off) - limit} more (see --json)")
    if a.pooling == "partial":
        most = sorted(a.borrowed, key=lambda b: (-b.weight, str(b)))
        out += ["", f"Borrowed ({len(most)}; partial pooling, --pooling none for none): "
                "the share of each estimate taken from the level above, most first"]
        out += [f"  {b}" for b in most[:limit]] or ["  nothing: no estimate had another to "
                                                    "borrow from"]
        if len(most) > limit:
            out.append(f"  ... {len(most) - limit} more (see --json)")
    return "\n".join(out)


def comparison_text(c: dict[str, Any], task: str) -> str:
    """Expected against actual, in the shape of the paper's Tables III and IV."""
    rows = [f"Expected and actual performance for {task}" if task else
            "Expected and actual performance", ""]
    head = f"{'':9} {'runs':>5}  {'success (95% interval)':<24} {'duration (s)':<18} " \
           "most likely failure"
    rows.append(head)
    for name in ("expected", "actual"):
        s = c[name]
        lo, hi = s["success_interval"]
        d = s["duration"]
        dur = f"{d['mean']:.1f} ± {d['std']:.1f}" if d else "-"
        rows.append(f"{name.capitalize():9} {s['runs']:>5}  "
                    f"{s['success_probability']:.3f} ({lo:.3f}–{hi:.3f})    {dur:<18} "
                    f"{s['most_likely_failure'] or 'none'}")
    kl = c["duration_kl"]
    rows.append("")
    if kl["value"] is not None:
        rows.append(f"Duration D_KL(P_actual ‖ Q_expected): {kl_text(kl['value'])} (normal "
                    f"fits); {kl_text(kl['knn'])} (1-nearest-neighbour estimator)")
    rows.append(f"Failure-location distance (total variation): {c['failure_location_tv']:.3f}")
    noise = c.get("noise")
    if noise and "kl_95" in noise:
        rows.append(f"From sampling noise alone at {noise['runs']} actual runs (the model "
                    f"right by construction, {noise['draws']} draws): D_KL "
                    f"{kl_text(noise['kl_mean'])} (95% ≤ {kl_text(noise['kl_95'])}) normal, "
                    f"{kl_text(noise['knn_mean'])} (95% ≤ {kl_text(noise['knn_95'])}) 1-NN; "
                    "total variation "
                    f"{noise['tv_mean']:.3f} (95% ≤ {noise['tv_95']:.3f})")
    post = c["expected"].get("posterior")
    if post:
        plo, phi = post["success_interval"]
        given = f" given {post['basis']['text']}" if post.get("basis") else ""
        overlap = "overlaps" if c.get("actual_overlaps_posterior") else "does NOT overlap"
        rows.append(f"The experience allows an expected success of {plo:.3f}–{phi:.3f}{given}; "
                    f"the actual interval {overlap} it")
    verdict = "inside" if c["expected_inside_actual_interval"] else "OUTSIDE"
    rows.append(f"Expected success probability is {verdict} the actual 95% interval; "
                f"{c['note']}")
    return "\n".join(rows)


def episode_lines(done: Finished, backend: str, episodes: int, tag: str) -> list[str]:
    """An executed episode as ``execute`` shows it: one line of many, or the whole account
    of one (the outcome, the time, the trace, the notes, where it was recorded)."""
    doc, run = done.doc, done.run
    if episodes > 1:
        verdict = "success" if run.success else f"failure at {doc['stop']}"
        return [f"episode {done.index + 1}/{episodes}: {verdict}, {run.duration:.1f} s "
                f"({doc['wall_seconds']:.1f} s wall)"]
    where = "the Drake arena" if backend == "drake" else "the stand-in model"
    verdict = "success" if run.success else f"failure at {location(run.stop)}: {run.reason}"
    wall = doc["wall_seconds"]
    speed = f", {run.duration / wall:.1f}x real time" if wall > 0 else ""
    lines = [f"executed {done.label} in {where} (seed {doc['seed']}, {doc['mode']})",
             f"  {verdict}", f"  {run.duration:.1f} s simulated in {wall:.1f} s{speed}"]
    if run.root and run.root != run.stop:
        lines.append(f"  root cause: {location(run.root)}")
    lines += [f"  {line}" for line in trace_lines(run.trace)]
    lines += [f"  note: at {note['location']}: {note['message']}"
              for note in doc["skill_errors"]]
    if doc["recorded_into"]:
        lines.append(f"  recorded {len(doc['observations'])} observation(s) into "
                     f"{doc['recorded_into']} (episode {doc['episode']}, tag {tag})")
    else:
        lines.append("  not recorded: give --db FILE to keep these observations")
    if doc["replay"]:
        lines.append(f"  replay: {doc['replay']}")
    return lines


def episodes_line(docs: list[dict[str, Any]]) -> str:
    """How many of the episodes succeeded, with the rate's interval, and their durations."""
    import numpy as np

    from selfassess.assess.reports.intervals import wilson

    wins, n = sum(bool(d["success"]) for d in docs), len(docs)
    lo, hi = wilson(wins, n)
    durations = np.array([d["duration"] for d in docs])
    return (f"{wins} of {n} succeeded: {wins / n:.2f} (95% between {lo:.2f} and {hi:.2f}); "
            f"{durations.mean():.1f} ± {durations.std():.1f} s")
