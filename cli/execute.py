"""``selfassess execute``: run a task or a plan in a world that really executes it (the Drake
arena, or the stand-in model), record every primitive's observation as it finishes, and
optionally write a replay of the episode (the episodes themselves:
:mod:`selfassess.executive.episodes`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import click

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    domain_options,
    emit_json,
    pooling_option,
    runs_type,
    workers_options,
)
from selfassess.domains.model import Problem
from selfassess.domains.tasks import Task
from selfassess.executive.options import BACKENDS, EMBEDDED_NAMES

if TYPE_CHECKING:
    from selfassess.executive.episodes import Finished
    from selfassess.executive.options import Backend, Mode, Pooling, Recover


def task_or_plan(task: str | None, plan_path: str | None, problem: Problem) -> Task:
    """The task the user named, or their plan file as an anonymous script."""
    if (task is None) == (plan_path is None):
        raise click.UsageError("give either a TASK or --plan FILE")
    from selfassess.executive.loading import task_of

    return task_of(task, plan_path, problem)


def monitor_options(f: Any) -> Any:
    """--events, and the thresholds of the alerts a re-assessment raises."""
    for opt in reversed([
        click.option("--events", "events_path", type=click.Path(dir_okay=False,
                                                                allow_dash=True),
                     help="Re-assess the rest of the task after every action and write one "
                     "JSON Lines event per action to FILE ('-': standard output; schema "
                     "selfassess.event/1, docs/reference/json.md); a live line on standard error."),
        click.option("--experience", "experience_db", type=click.Path(dir_okay=False),
                     help="Experience the re-assessments learn from (default: --db, else "
                     "the default experience; 'standin' and 'default' name the embedded "
                     "ones)."),
        click.option("--monitor-runs", type=runs_type(100), default=10_000,
                     show_default=True,
                     help="Monte-Carlo runs of each re-assessment." + RUNS_HELP),
        click.option("--surprise", type=click.FloatRange(0, 1), default=0.01,
                     show_default=True,
                     help="Alert on an outcome the model gave a probability under this."),
        click.option("--duration-percentile", type=click.FloatRange(0, 100), default=99.0,
                     show_default=True,
                     help="Alert on a duration beyond this percentile of its outcome's."),
        click.option("--alert-below", type=click.FloatRange(0, 1),
                     help="Alert when P(success from here) falls below this."),
        click.option("--alert-drop", type=click.FloatRange(0, 1), default=0.2,
                     show_default=True,
                     help="Alert when P(success from here) falls by more than this since "
                     "the start."),
        click.option("--deadline", type=click.FloatRange(min=0),
                     help="Alert when the expected finish passes this many seconds."),
    ]):
        f = opt(f)
    return f


def recover_options(f: Any) -> Any:
    """--recover, --replan-below, --max-replans."""
    for opt in reversed([
        click.option("--recover", type=click.Choice(["none", "replan"]), default="none",
                     show_default=True,
                     help="replan: when a step fails (or, with --replan-below, the rest "
                     "looks too unlikely), plan from the observed state to the problem's "
                     "goal, rank the candidates from there, and go on with the best."),
        click.option("--replan-below", type=click.FloatRange(0, 1),
                     help="With --recover replan: also replan when P(success from here) "
                     "falls below this after an action."),
        click.option("--max-replans", type=click.IntRange(min=0), default=3,
                     show_default=True, help="At most this many replans an episode."),
    ]):
        f = opt(f)
    return f


@click.command(short_help="Execute a task or a plan in the Drake arena (or the stand-in).")
@click.argument("task", required=False)
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False),
              help="Execute a plan file (one '(action arg ...)' a line) instead of a task.")
@click.option("--backend", type=click.Choice(BACKENDS), default="drake", show_default=True,
              help="drake: the physical FetchIt! arena; standin: the documented stochastic "
              "model.")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Seed of the episodes: where the parts lie, the robot's errors (fixed, "
              "so that the same options give the same episodes: with --db, give a new seed "
              "for new episodes; 'run' draws one each time).")
@click.option("--episodes", type=click.IntRange(min=1), default=1, show_default=True,
              help="How many episodes to execute, one after the other (or at once with "
              "--workers or --ray).")
@workers_options("Execute the episodes in this many local processes at once (or Ray actors "
                 "with --ray), each building its world once (a Drake arena's stations); "
                 "the episodes are those of one process, each episode's observations "
                 "committed as it ends. Not with --events or --record.")
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True, help="Semantics of the interpreter (docs/reference/semantics.md).")
@click.option("--db", type=click.Path(dir_okay=False),
              help="Experience database to record every observation into as it finishes "
              "(without it, nothing is recorded).")
@click.option("--tag", default="train", show_default=True,
              help="Tag of the recorded observations ('train' observations feed assessments; "
              "tag evaluation runs e.g. 'eval' to keep them out).")
@click.option("--save-runs", type=click.Path(dir_okay=False),
              help="Append each episode's run (JSON Lines) as it finishes, for "
              "'selfassess compare'.")
@click.option("--record", "replay_path", type=click.Path(dir_okay=False),
              help="Write a self-contained Meshcat replay of the episode (HTML; one episode).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
@monitor_options
@pooling_option
@recover_options
@domain_options
def execute(task: str | None, plan_path: str | None, backend: str, seed: int, episodes: int,
            workers: int, ray_address: str | None, mode: str, db: str | None, tag: str,
            save_runs: str | None, replay_path: str | None, as_json: bool,
            events_path: str | None, experience_db: str | None, monitor_runs: int,
            surprise: float, duration_percentile: float, alert_below: float | None,
            alert_drop: float, deadline: float | None, recover: str,
            replan_below: float | None, max_replans: int, domain_path: str | None,
            problem_path: str | None, pooling: str) -> None:
    """Execute TASK, e.g. "fetch(robot, largegear, caddy)", or a --plan file, and record
    what happened.

    Episode i of a run with --seed S is seeded by (S, i): the same options give the same
    episodes.
    """
    parallel = workers > 1 or ray_address is not None
    if parallel and events_path is not None:
        raise click.UsageError("--events writes one live sequence of events: drop --events "
                               "or --workers/--ray")
    if parallel and replay_path:
        raise click.UsageError("--record writes the replay of one episode in this process: "
                               "drop --workers/--ray")
    if (task is None) == (plan_path is None):
        raise click.UsageError("give either a TASK or --plan FILE")
    if replay_path and episodes > 1:
        raise click.UsageError("--record writes the replay of one episode: drop --episodes")
    if replay_path and backend != "drake":
        raise click.UsageError("--record needs --backend drake (the stand-in model has "
                               "nothing to show)")
    if recover == "none" and replan_below is not None:
        raise click.UsageError("--replan-below needs --recover replan")
    if events_path == "-" and as_json:
        raise click.UsageError("--events - and --json both write to standard output: give "
                               "--events FILE")
    if db in EMBEDDED_NAMES:
        raise click.BadParameter(f"the embedded experience '{db}' is read-only: give a file "
                                 "to record into", param_hint="'--db'")
    from selfassess.executive.execution import execute as run_episodes
    from selfassess.executive.text import episode_lines, episodes_line

    def shown(done: Finished) -> None:
        if not as_json:
            click.echo("\n".join(episode_lines(done, backend, episodes, tag)))

    done = run_episodes(
        task if not plan_path else None, plan=plan_path, backend=cast("Backend", backend),
        seed=seed, episodes=episodes, workers=workers, ray=ray_address,
        mode=cast("Mode", mode), db=db, tag=tag, save_runs=save_runs, replay=replay_path,
        events=events_path, experience=experience_db, monitor_runs=monitor_runs,
        surprise=surprise, duration_percentile=duration_percentile, alert_below=alert_below,
        alert_drop=alert_drop, deadline=deadline, recover=cast("Recover", recover),
        replan_below=replan_below, max_replans=max_replans, domain=domain_path,
        problem=problem_path, pooling=cast("Pooling", pooling),
        live=lambda line: click.echo(line, err=True),
        lines=None if as_json else click.echo, finished=shown)
    if as_json:
        emit_json(done.to_json())
    elif episodes > 1:
        click.echo(episodes_line(done.docs))
