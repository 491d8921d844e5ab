"""``selfassess evaluate``: expected against actual for one task, in one command
(:mod:`selfassess.executive.evaluate`), or for every entry of a calibration suite
(:mod:`selfassess.executive.suite`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import click

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    domain_options,
    emit_json,
    engine_option,
    pooling_option,
    runs_type,
    workers_options,
)

if TYPE_CHECKING:
    from selfassess.executive.options import Pooling


@click.command(short_help="Simulate a task, execute it in the arena, compare the two.")
@click.argument("task", required=False)
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False),
              help="Evaluate a plan file instead of a task.")
@click.option("--suite", "suite_name", metavar="NAME|FILE",
              help="Evaluate every task and plan of a calibration suite (a shipped suite's "
              "name, e.g. 'calibration', or a suite file; docs/measured/evaluation.md), each into "
              "OUT/ENTRY/, then the suite's calibration into OUT/report.html. Resumes.")
@click.option("--suite-runs", "suite_runs", type=click.IntRange(min=1),
              help="With --suite: at most this many actual runs of each entry (a smoke run; "
              "not the suite).")
@click.option("--runs", "actual", type=click.IntRange(min=1), default=15, show_default=True,
              help="Episodes executed in the arena (the paper's 15).")
@click.option("--simulations", type=runs_type(2), default=10_000, show_default=True,
              help="Runs simulated from the learned model (10,000, as 'run' ranks with: the "
              "expected side's outcome probabilities are compared down to a few points)."
              + RUNS_HELP)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True)
@click.option("--db", default="arena", show_default=True,
              help="The experience the expected side learns from ('arena': the embedded "
              "training in the arena, not the user's database as other commands default to: "
              "an evaluation holds the training against fresh runs, and a growing database "
              "would move what is held; or a database file).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for expected.jsonl, actual.jsonl, eval.db (resumes), "
              "report.html and its figures fig-locations and fig-durations (.png, .svg).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON.")
@click.option("--posterior", "posterior_draws", type=click.IntRange(min=0), default=100,
              show_default=True,
              help="Posterior draws for the interval the experience allows (0: none).")
@workers_options("Execute the arena episodes in this many processes at once (or Ray actors "
                 "with --ray), each building its stations once (the same runs as one "
                 "process).")
@engine_option
@pooling_option
@domain_options
@click.pass_context
def evaluate(ctx: click.Context, task: str | None, plan_path: str | None,
             suite_name: str | None, suite_runs: int | None, actual: int, simulations: int,
             seed: int, mode: str, db: str, out_dir: str, as_json: bool,
             posterior_draws: int, workers: int, ray_address: str | None, engine: str,
             domain_path: str | None, problem_path: str | None, pooling: str) -> None:
    """Simulate TASK from experience and execute it in the Drake arena; compare the two as
    the paper's Tables III and IV do. With --suite, every task of a calibration suite."""
    from selfassess.executive.evaluate import ExpectedSide
    from selfassess.executive.evaluate import evaluate as evaluate_one
    from selfassess.executive.text import comparison_text

    side = ExpectedSide(simulations, db, posterior_draws, engine, cast("Pooling", pooling))
    if suite_name is not None:
        from selfassess.cli.suite import suite_text
        from selfassess.executive.suite import run_suite

        _suite_alone(ctx)
        summary = run_suite(suite_name, out_dir=out_dir, side=side, cap=suite_runs,
                            domain_path=domain_path, say=None if as_json else _say,
                            workers=workers, ray=ray_address)
        if as_json:
            emit_json(summary)
        else:
            click.echo(suite_text(summary))
        return
    if suite_runs is not None:
        raise click.UsageError("--suite-runs goes with --suite")
    if (task is None) == (plan_path is None):
        raise click.UsageError("give either a TASK or --plan FILE")
    done = evaluate_one(task, plan=plan_path, out_dir=out_dir, runs=actual,
                        simulations=simulations, seed=seed, mode=mode, experience=db,
                        posterior_draws=posterior_draws, engine=engine,
                        pooling=cast("Pooling", pooling), workers=workers, ray=ray_address,
                        domain=domain_path, problem=problem_path,
                        say=None if as_json else _say)
    result = done.result
    if as_json:
        emit_json(result)
    else:
        click.echo(comparison_text(result, result["task"]))
        click.echo(done.sources)
        click.echo(f"Figures and report: {', '.join(result['files'])}")


def _say(line: str) -> None:
    click.echo(line, err=True)


def _suite_alone(ctx: click.Context) -> None:
    """A suite names its own tasks, problems, runs, seeds and modes: refuse those options."""
    from click.core import ParameterSource

    given = [opt for name, opt in (("task", "TASK"), ("plan_path", "--plan"),
                                   ("actual", "--runs"), ("seed", "--seed"),
                                   ("mode", "--mode"), ("problem_path", "--problem"))
             if ctx.get_parameter_source(name) not in (None, ParameterSource.DEFAULT)]
    if given:
        raise click.UsageError(f"--suite takes its tasks, problems, runs, seeds and modes "
                               f"from the suite file: drop {', '.join(given)}")
