"""``selfassess evaluate --suite NAME|FILE``: every task and plan of a calibration suite, then
the suite's calibration (docs/measured/evaluation.md).

Each entry is the one-task evaluation (:func:`selfassess.cli.evaluate.evaluate_task`) into
``OUT/ENTRY/``, so each is resumable on its own; an entry that finished with the same
settings is not run again (its evaluation is kept in ``OUT/ENTRY/entry.json``), one cut short
goes on where it stopped. The summary is written to ``OUT/suite.json`` and
``OUT/report.html``.
"""

from __future__ import annotations

import json
import os
from typing import Any

import click

from selfassess.assess.suite import Entry, Suite, load_suite, row, summary
from selfassess.cli.common import emit_json, json_text
from selfassess.cli.evaluate import ExpectedSide, evaluate_task
from selfassess.cli.execute import task_or_plan
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.errors import Position, SelfAssessError
from selfassess.domains.files import write_text
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import Task

Prepared = tuple[Entry, Problem, Task]


def _prepare(domain: Domain, suite: Suite) -> list[Prepared]:
    """Every entry's problem and task, checked (the arena executes it) before anything runs:
    a mistake in the last entry must not wait for the first's hours of runs."""
    from selfassess.drake_arena.world import Arenas

    base = os.path.dirname(domain.domain_path)
    out: list[Prepared] = []
    for e in suite.entries:
        try:
            problem = load_problem(domain, os.path.join(base, e.problem))
            parsed = task_or_plan(e.task, e.plan, problem)
            Arenas.check(domain, parsed.target, parsed.call.args)
        except SelfAssessError as exc:
            raise type(exc)(f"suite entry '{e.name}': {exc.message}",
                            exc.position or Position(suite.path, 1, 1)) from exc
        out.append((e, problem, parsed))
    return out


def _settings(entry: Entry, runs: int, side: ExpectedSide) -> dict[str, Any]:
    """What an entry's evaluation depends on: a stored one with other settings runs again."""
    from selfassess.assess.pooling import default_pooling

    return {"task": entry.label, "problem": entry.problem, "runs": runs, "seed": entry.seed,
            "mode": entry.mode, "simulations": side.simulations, "db": side.db,
            "posterior": side.posterior_draws, "engine": side.engine,
            "pooling": default_pooling()}


def _stored(path: str, settings: dict[str, Any]) -> dict[str, Any] | None:
    """The entry's finished evaluation, when it was made with these settings."""
    try:
        with open(path, encoding="utf-8") as f:
            kept = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(kept, dict) or kept.get("settings") != settings:
        return None
    evaluation = kept.get("evaluation")
    return evaluation if isinstance(evaluation, dict) else None


def _write_json(path: str, data: Any) -> None:
    write_text(path, json_text(data), os.path.basename(path))


def _evaluate_entry(domain: Domain, prepared: Prepared, runs: int, out_dir: str,
                    side: ExpectedSide, quiet: bool, workers: int = 1,
                    ray: str | None = None) -> dict[str, Any]:
    entry, problem, parsed = prepared
    where = os.path.join(out_dir, entry.name)
    settings = _settings(entry, runs, side)
    kept = os.path.join(where, "entry.json")
    evaluation = _stored(kept, settings)
    if evaluation is None:
        evaluation, _ = evaluate_task(domain, problem, parsed, entry.label, runs=runs,
                                      seed=entry.seed, mode=entry.mode, out_dir=where,
                                      side=side, quiet=quiet, workers=workers, ray=ray,
                                      task=entry.task, plan=entry.plan)
        _write_json(kept, {"settings": settings, "evaluation": evaluation})
    elif not quiet:
        click.echo("  finished before with these settings: not run again", err=True)
    return evaluation


def run_suite(name_or_path: str, *, out_dir: str, side: ExpectedSide, cap: int | None,
              domain_path: str | None, as_json: bool, workers: int = 1,
              ray: str | None = None) -> dict[str, Any]:
    """Evaluate every entry of the suite into ``out_dir`` (resuming), then summarise and
    write ``suite.json`` and ``report.html``; prints the summary. Returns it."""
    from selfassess.assess.figures import write_suite_report

    suite = load_suite(name_or_path)
    domain = load_domain(domain_path or bundled_domain_dir())
    prepared = _prepare(domain, suite)
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for i, p in enumerate(prepared, start=1):
        runs = min(p[0].runs, cap) if cap else p[0].runs
        if not as_json:
            click.echo(f"suite {suite.name}, entry {i}/{len(prepared)}: {p[0].name} "
                       f"({p[0].label}, {runs} runs, seed {p[0].seed})", err=True)
        evaluation = _evaluate_entry(domain, p, runs, out_dir, side, as_json, workers,
                                     ray)
        rows.append(row(p[0], evaluation, runs))
    result = summary(suite, rows, cap)
    result["files"] = write_suite_report(result, out_dir)
    _write_json(os.path.join(out_dir, "suite.json"), result)
    if as_json:
        emit_json(result)
    else:
        click.echo(suite_text(result))
    return result


def _interval(iv: list[float] | None) -> str:
    return "–" if iv is None else f"{iv[0]:.3f}–{iv[1]:.3f}"


def _entry_line(r: dict[str, Any]) -> str:
    tv95 = "–" if r["tv_noise_95"] is None else f"{r['tv_noise_95']:.3f}"
    return (f"{r['name']:<22} {r['expected_success']:.3f} ({_interval(r['posterior_interval'])})"
            f"  {r['successes']:>3}/{r['runs']:<3} {r['actual_success']:.3f} "
            f"({_interval(r['actual_interval'])}) "
            f"{'yes' if r['expected_inside_actual_interval'] else 'NO ':<4}"
            f"{r['failure_location_tv']:.3f} / {tv95}")


def _pooled_lines(pooled: dict[str, Any]) -> list[str]:
    fit, chi2 = pooled["logistic"], pooled["chi2"]
    if fit["slope"] is None:
        slope = f"no fit: {fit['reason']}"
    else:
        slope = (f"slope {fit['slope']:.3f} ({_interval(fit['slope_interval'])}), "
                 f"intercept {fit['intercept']:.3f} "
                 f"({fit['intercept_interval'][0]:.3f}–{fit['intercept_interval'][1]:.3f})")
    p_value = "–" if chi2["p_value"] is None else f"{chi2['p_value']:.3g}"
    return [f"Pooled: {pooled['successes']} successes in {pooled['runs']} runs against "
            f"{pooled['expected_successes']:.1f} expected",
            f"Brier score {pooled['brier']:.4f}; expected calibration error "
            f"{pooled['ece']['value']:.4f} ({pooled['ece']['binning']})",
            f"Logistic calibration: {slope}",
            f"Pooled chi-square {chi2['value']:.2f} on {chi2['df']} df, p = {p_value}"]


def suite_text(result: dict[str, Any]) -> str:
    """The summary as a table and the pooled measures, for a terminal."""
    head = (f"{'entry':<22} expected (posterior 95%)    actual (Wilson 95%)          inside "
            "TV / noise 95%")
    lines = [f"Suite {result['suite']}: {len(result['entries'])} entries", head,
             *(_entry_line(r) for r in result["entries"]), *_pooled_lines(result["pooled"])]
    if result["runs_cap"] is not None:
        lines.append(f"At most {result['runs_cap']} runs an entry (--suite-runs): a smoke "
                     "run, not the suite.")
    lines.append(f"Targets: {', '.join(f'{k} {v}' for k, v in result['targets'].items())}")
    lines.append(f"Figures and report: {', '.join(result['files'])}")
    return "\n".join(lines)
