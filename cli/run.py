"""``selfassess run``: the main job, end to end (:func:`selfassess.executive.job.run_job`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, cast

import click

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    domain_options,
    emit_json,
    engine_option,
    pooling_option,
    progress,
    runs_type,
)
from selfassess.cli.execute import recover_options
from selfassess.executive.job import By, Progress, run_job

if TYPE_CHECKING:
    from selfassess.executive.options import EngineName, Mode, Pooling, Recover


class Printed(Progress):
    """The job's steps printed as ``[N/5] text``, its lines below them, its notes on
    standard error and a bar while the plans are assessed; with ``quiet`` (``--json``) only
    the notes and the bar."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def step(self, number: int, text: str) -> None:
        if not self.quiet:
            click.echo(f"[{number}/5] {text}")

    def line(self, text: str) -> None:
        if not self.quiet:
            click.echo(text)

    def note(self, text: str) -> None:
        click.echo(f"selfassess: {text}", err=True)

    @contextmanager
    def assessing(self, total: int) -> Iterator[Callable[[int], None]]:
        with progress(total, "      assessing", minimum=1) as step:
            yield step


@click.command("run", short_help="The main job: plan, rank, execute, learn, compare.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="selfassess-run",
              show_default=True,
              help="Directory of the runs: each writes ranking.html, plan.plan, replay.html, "
              "events.jsonl, run.html and report.json into OUT/EPISODE/ (EPISODE-2, ... for "
              "a repeat), and OUT/latest points at the last one; OUT is held by the run "
              "while it runs (a second run into it is refused).")
@click.option("--db", type=click.Path(dir_okay=False),
              help="Experience database the run learns from and records into (default: "
              "$SELFASSESS_DB, else the user data directory's); a new one starts from the "
              "embedded training.")
@click.option("-k", "k", type=click.IntRange(min=1), default=5, show_default=True,
              help="How many candidate plans.")
@click.option("--planner", default="pyperplan", show_default=True,
              help="unified-planning engine (see 'selfassess plan --help').")
@click.option("--by", type=click.Choice(["success", "time", "reward"]), default="success",
              show_default=True, help="What the ranking maximises.")
@click.option("--runs", type=runs_type(2), default=10_000, show_default=True,
              help="Monte-Carlo runs per plan (10,000, not the 1,000 of 'rank' and "
              "'assess': the robot acts on the ranking, which has to separate plans a few "
              "points apart; the vectorized engine makes that cheap)." + RUNS_HELP)
@click.option("--seed", type=SEED,
              help="Seed of the simulations and of the arena episode (default: a fresh one "
              "each run, printed; give it to repeat a run exactly, which records nothing "
              "the experience already holds).")
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True)
@click.option("--no-replay", is_flag=True, help="Do not write the Meshcat replay.")
@engine_option
@pooling_option
@click.option("--json", "as_json", is_flag=True,
              help="Print the report as JSON (docs/reference/json.md) instead of text.")
@recover_options
@domain_options
def run(out_dir: str, db: str | None, k: int, planner: str, by: str, runs: int,
        seed: int | None,
        mode: str, no_replay: bool, engine: str, as_json: bool, recover: str,
        replan_below: float | None, max_replans: int, domain_path: str | None,
        problem_path: str | None, pooling: str) -> None:
    """The main job: plan, rank, execute the chosen plan in the Drake arena, learn from it,
    and compare what happened with what was expected."""
    if recover == "none" and replan_below is not None:
        raise click.UsageError("--replan-below needs --recover replan")
    done = run_job(out_dir=out_dir, db=db, k=k, planner=planner, by=cast("By", by), runs=runs,
                   seed=seed, mode=cast("Mode", mode), replay=not no_replay,
                   engine=cast("EngineName", engine), recover=cast("Recover", recover),
                   replan_below=replan_below, max_replans=max_replans, domain=domain_path,
                   problem=problem_path, pooling=cast("Pooling", pooling),
                   progress=Printed(as_json))
    if as_json:
        emit_json(done.to_json())
