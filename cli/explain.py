"""``selfassess explain``: after a run, how what happened sat in what was expected
(:mod:`selfassess.executive.explain`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import click

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    db_option,
    emit_json,
    engine_option,
    pooling_option,
    runs_type,
)

if TYPE_CHECKING:
    from selfassess.executive.options import Pooling


@click.command(short_help="Explain an executed run, step by step.")
@click.argument("runs_file", metavar="RUNS-FILE|REPORT", type=click.Path(dir_okay=False))
@click.option("--domain", "domain_path", type=click.Path(),
              help="Domain directory or .pddl file (default: the bundled FetchIt! domain).")
@click.option("--problem", "problem_path", type=click.Path(dir_okay=False),
              help="Problem the run was of (default: the one the run recorded, else the "
              "domain's default).")
@db_option
@click.option("--surprise", type=click.FloatRange(0, 1), default=0.01, show_default=True,
              help="A step deviates when the model gave its outcome a probability under "
              "this.")
@click.option("--duration-percentile", type=click.FloatRange(0, 100), default=99.0,
              show_default=True,
              help="A step deviates when its duration lies beyond this percentile of its "
              "outcome's durations.")
@click.option("--run", "which", type=click.IntRange(min=1),
              help="Explain only this run of the file (1-based; default: every run).")
@click.option("--runs", type=runs_type(), default=1000, show_default=True,
              help="Simulated runs of the task, for where it was expected to fail."
              + RUNS_HELP)
@click.option("--seed", type=SEED, default=0, show_default=True)
@engine_option
@pooling_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def explain(runs_file: str, domain_path: str | None, problem_path: str | None,
            db: str | None, surprise: float, duration_percentile: float, which: int | None,
            runs: int, seed: int, engine: str, as_json: bool, pooling: str) -> None:
    """Explain an executed run: each step's probability and duration percentile under the
    model, the first deviation, and whether the failure was foreseen.

    RUNS-FILE is written by 'selfassess execute --save-runs'; REPORT is the report.json of
    'selfassess run'.
    """
    from selfassess.executive.explain import NoSuchRun
    from selfassess.executive.explain import explain as explain_runs

    try:
        done = explain_runs(runs_file, run=which, domain=domain_path, problem=problem_path,
                            experience=db, surprise=surprise,
                            duration_percentile=duration_percentile, runs=runs, seed=seed,
                            engine=engine, pooling=cast("Pooling", pooling))
    except NoSuchRun as exc:
        raise click.BadParameter(exc.message, param_hint="'--run'") from None
    if as_json:
        emit_json(done.to_json())
    else:
        click.echo(done.text())
