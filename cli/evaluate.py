"""``selfassess evaluate``: expected against actual for one task, in one command.

It writes the paper's figures (failure locations, time to completion) as PNG and SVG and one
self-contained ``report.html`` beside the runs.

The expected side simulates the task from the learned model; the actual side executes it in
the Drake arena. Evaluation runs are stored as they finish, in their own database with the
tag ``eval`` (kept out of what any assessment learns from) and one line a run in
``actual.jsonl``, so a long evaluation runs in parts: run it again with the same options and
it goes on where it stopped.
"""

from __future__ import annotations

import json
import os
from typing import Any

import click
import numpy as np

from selfassess.assess.experience import ExperienceStore, Observation
from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    domain_options,
    emit_json,
    engine_option,
    load,
    runs_type,
)
from selfassess.cli.execute import Episodes, task_or_plan
from selfassess.domains.files import write_lines
from selfassess.domains.identity import domain_tag

EVAL_TAG = "eval"
SCHEMA = "selfassess.evaluation/1"


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in text).strip("-")


def _read_runs(path: str) -> dict[str, dict[str, Any]]:
    """Completed runs by episode id (a line cut short by a crash is not a run)."""
    out: dict[str, dict[str, Any]] = {}
    if not os.path.exists(path):
        return out
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "episode" in rec:
                out[rec["episode"]] = rec
    return out


@click.command()
@click.argument("task", required=False)
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False),
              help="Evaluate a plan file instead of a task.")
@click.option("--runs", "actual", type=click.IntRange(min=1), default=15, show_default=True,
              help="Episodes executed in the arena (the paper's 15).")
@click.option("--simulations", type=runs_type(2), default=10_000, show_default=True,
              help="Runs simulated from the learned model." + RUNS_HELP)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True)
@click.option("--db", default="arena", show_default=True,
              help="The experience the expected side learns from ('arena': the embedded "
              "training in the arena; or a database file).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for expected.jsonl, actual.jsonl and eval.db (resumes).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON.")
@click.option("--posterior", "posterior_draws", type=click.IntRange(min=0), default=100,
              show_default=True,
              help="Posterior draws for the interval the experience allows (0: none).")
@engine_option
@domain_options
def evaluate(task: str | None, plan_path: str | None, actual: int, simulations: int,
             seed: int, mode: str, db: str, out_dir: str, as_json: bool,
             posterior_draws: int, engine: str,
             domain_path: str | None, problem_path: str | None) -> None:
    """Simulate TASK from experience and execute it in the Drake arena; compare the two as
    the paper's Tables III and IV do."""
    from selfassess.assess import assess, load_experience
    from selfassess.assess.compare import RunRecord, compare
    from selfassess.assess.figures import write_report
    from selfassess.cli.render import comparison_text
    from selfassess.drake_arena.world import Arenas

    domain, problem = load(domain_path, problem_path)
    parsed = task_or_plan(task, plan_path, problem)
    Arenas.check(domain, parsed.target, parsed.call.args)
    label = f"plan {plan_path}" if plan_path else str(parsed)
    experience = load_experience(db, domain)
    os.makedirs(out_dir, exist_ok=True)
    scored = assess(problem, parsed.target, parsed.call.args, experience, runs=simulations,
                    seed=seed, mode=mode, engine=engine,  # type: ignore[arg-type]
                    posterior_draws=posterior_draws)
    expected = scored.simulation.records(label)
    write_lines(os.path.join(out_dir, "expected.jsonl"),
                (json.dumps(one.to_json(), allow_nan=False) + "\n" for one in expected),
                "the expected runs")

    runs_path = os.path.join(out_dir, "actual.jsonl")
    done = _read_runs(runs_path)
    runner = Episodes(domain, problem, parsed, backend="drake", mode=mode,  # type: ignore[arg-type]
                      tag=EVAL_TAG)
    prefix = f"eval-{_slug(label)}-{mode}-{seed}"
    with ExperienceStore(os.path.join(out_dir, "eval.db"), domain=domain_tag(domain)) as store:
        for i in range(actual):
            episode = f"{prefix}-{i:04d}"
            if episode in done:
                continue

            def record(obs: Observation) -> None:
                store.add(obs)  # a re-run repeats what a cut-short episode stored: no twins

            run, wall, _ = runner.run(np.random.default_rng([seed, i]), record=record,
                                      episode=episode)
            rec = {**RunRecord.of(label, run).to_json(), "episode": episode,
                   "wall_seconds": wall}
            with open(runs_path, "a", encoding="utf-8") as f:
                f.write(json.dumps(rec, allow_nan=False) + "\n")
                f.flush()
                os.fsync(f.fileno())
            done[episode] = rec
            if not as_json:
                verdict = "success" if run.success else f"failure at {rec['failure_location']}"
                click.echo(f"actual run {i + 1}/{actual}: {verdict}, {run.duration:.1f} s",
                           err=True)
    mine = [done[f"{prefix}-{i:04d}"] for i in range(actual)]
    actual_runs = [RunRecord(label, r["success"], float(r["duration"]), r["failure_location"],
                             r["root_cause"]) for r in mine]
    result = compare(expected, actual_runs)
    result["schema"] = SCHEMA
    result["task"] = label
    result["experience"] = experience.description
    post = scored.assessment.posterior
    if post is not None:
        # The Monte-Carlo interval says how well the runs know the model; this one, how well
        # the experience knows the robot. An actual rate outside the first but inside the
        # second is what a model learned from this much experience can be expected to miss.
        lo, hi = post.success_interval
        alo, ahi = result["actual"]["success_interval"]
        result["expected"]["posterior"] = post.to_json()
        result["actual_overlaps_posterior"] = alo <= hi and lo <= ahi
    where = f"Expected from {experience.description}; actual runs in {runs_path}"
    written = write_report(result, expected, actual_runs, label, out_dir, where)
    result["files"] = written
    if as_json:
        emit_json(result)
    else:
        click.echo(comparison_text(result, label))
        click.echo(where)
        click.echo(f"Figures and report: {', '.join(written)}")
