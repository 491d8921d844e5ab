"""Every task and plan of a calibration suite, then the suite's calibration
(:func:`run_suite`, ``selfassess evaluate --suite NAME|FILE``; docs/measured/evaluation.md).

Each entry is the one-task evaluation (:func:`selfassess.executive.evaluate.evaluate_task`) into
``OUT/ENTRY/``, so each is resumable on its own; an entry that finished with the same
settings is not run again (its evaluation is kept in ``OUT/ENTRY/entry.json``), one cut short
goes on where it stopped. The summary is written to ``OUT/suite.json`` and
``OUT/report.html``.
"""

from __future__ import annotations

import json
import os
from typing import Any

from selfassess.assess.reports.suite import Entry, Suite, load_suite, row, summary
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.errors import Position, SelfAssessError
from selfassess.domains.files import json_text, write_text
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import Task
from selfassess.executive.evaluate import ExpectedSide, Say, evaluate_task
from selfassess.executive.loading import task_of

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
            parsed = task_of(e.task, e.plan, problem)
            Arenas.check(domain, parsed.target, parsed.call.args)
        except SelfAssessError as exc:
            raise type(exc)(f"suite entry '{e.name}': {exc.message}",
                            exc.position or Position(suite.path, 1, 1)) from exc
        out.append((e, problem, parsed))
    return out


def _settings(entry: Entry, runs: int, side: ExpectedSide) -> dict[str, Any]:
    """What an entry's evaluation depends on: a stored one with other settings runs again."""
    return {"task": entry.label, "problem": entry.problem, "runs": runs, "seed": entry.seed,
            "mode": entry.mode, "simulations": side.simulations, "db": side.db,
            "posterior": side.posterior_draws, "engine": side.engine,
            "pooling": side.pooling}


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
                    side: ExpectedSide, say: Say, workers: int = 1,
                    ray: str | None = None) -> dict[str, Any]:
    entry, problem, parsed = prepared
    where = os.path.join(out_dir, entry.name)
    settings = _settings(entry, runs, side)
    kept = os.path.join(where, "entry.json")
    evaluation = _stored(kept, settings)
    if evaluation is None:
        evaluation, _ = evaluate_task(domain, problem, parsed, entry.label, runs=runs,
                                      seed=entry.seed, mode=entry.mode, out_dir=where,
                                      side=side, say=say, workers=workers, ray=ray,
                                      task=entry.task, plan=entry.plan)
        _write_json(kept, {"settings": settings, "evaluation": evaluation})
    elif say is not None:
        say("  finished before with these settings: not run again")
    return evaluation


def run_suite(name_or_path: str, *, out_dir: str, side: ExpectedSide, cap: int | None,
              domain_path: str | None, say: Say = None, workers: int = 1,
              ray: str | None = None) -> dict[str, Any]:
    """Evaluate every entry of the suite into ``out_dir`` (resuming), then summarise and
    write ``suite.json`` and ``report.html``; ``say`` hears each entry begin. Returns the
    summary (``selfassess.suite/1``)."""
    from selfassess.assess.reports.figures import write_suite_report

    suite = load_suite(name_or_path)
    domain = load_domain(domain_path or bundled_domain_dir())
    prepared = _prepare(domain, suite)
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for i, p in enumerate(prepared, start=1):
        runs = min(p[0].runs, cap) if cap else p[0].runs
        if say is not None:
            say(f"suite {suite.name}, entry {i}/{len(prepared)}: {p[0].name} "
                f"({p[0].label}, {runs} runs, seed {p[0].seed})")
        evaluation = _evaluate_entry(domain, p, runs, out_dir, side, say, workers, ray)
        rows.append(row(p[0], evaluation, runs))
    result = summary(suite, rows, cap)
    result["files"] = write_suite_report(result, out_dir)
    _write_json(os.path.join(out_dir, "suite.json"), result)
    return result


