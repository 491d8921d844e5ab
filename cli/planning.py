"""``selfassess plan`` and ``selfassess rank``: candidate plans and the ranking report."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import click

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    db_option,
    domain_options,
    emit_json,
    engine_option,
    json_text,
    load,
    pooling_option,
    runs_type,
)
from selfassess.domains.files import check_writable, portable, write_text
from selfassess.domains.model import Problem
from selfassess.executive.candidates import (
    Grounder,
    Method,
    Optimize,
    PlannerChoice,
    plan_candidates,
)

if TYPE_CHECKING:
    from selfassess.executive.options import Mode, Pooling


def planner_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """-k, --planner, --planner-option, --grounder, --method, --optimize, --timeout,
    --without."""
    f = click.option("--grounder", type=click.Choice(["auto", "up_grounder",
                                                      "fast-downward-grounder", "engine"]),
                     default="auto", show_default=True,
                     help="How the problem is grounded: auto tries unified-planning's "
                     "up_grounder, then fast-downward-grounder, then leaves it to the engine "
                     "(docs/guides/planning.md).")(f)
    f = click.option("--planner-option", "planner_options", multiple=True,
                     metavar="KEY=VALUE",
                     help="A parameter for the engine (repeatable), e.g. "
                     "--planner-option heuristic=hadd for pyperplan.")(f)
    f = click.option("--without", "without", multiple=True, metavar="ACTION",
                     help="Plan without this domain action (repeatable), e.g. for a robot "
                     "that cannot do it.")(f)
    f = click.option("--timeout", type=click.FloatRange(min=0.1), default=60.0,
                     show_default=True, help="Seconds for each planner search.")(f)
    f = click.option("--optimize", type=click.Choice(["none", "reliability", "time"]),
                     default="none", show_default=True,
                     help="Plan with costs learned from experience: -log P(success) for the "
                     "most reliable plans, expected duration for the fastest (needs an engine "
                     "that honours costs).")(f)
    f = click.option("--method", type=click.Choice(["eliminate", "topk", "diverse"]),
                     default="eliminate", show_default=True,
                     help="How the k plans are found (docs/guides/planning.md).")(f)
    f = click.option("--planner", default="pyperplan", show_default=True,
                     help="Any installed unified-planning OneshotPlanner engine, e.g. "
                     "pyperplan, fast-downward, fast-downward-opt, symk, symk-opt.")(f)
    f = click.option("-k", "k", type=click.IntRange(min=1), default=5, show_default=True,
                     help="How many candidate plans.")(f)
    return f


def excluded(problem: Problem, without: tuple[str, ...]) -> frozenset[str]:
    """The domain actions named by ``--without``, checked against the domain."""
    from selfassess.domains.errors import choices

    names = frozenset(w.lower() for w in without)
    for name in sorted(names):
        if name not in problem.domain.actions:
            raise click.BadParameter(f"unknown action '{name}'; actions: "
                                     f"{choices(problem.domain.actions)}",
                                     param_hint="'--without'")
    return names


def candidates_for(problem: Problem, db: str | None, k: int, planner: str | PlannerChoice,
                   method: str, optimize: str, timeout: float,
                   without: frozenset[str] = frozenset(), *, experience: Any = None,
                   pooling: str = "partial") -> tuple[Any, dict[str, Any], Any]:
    """The executive's candidates (:func:`selfassess.executive.candidates.plan_candidates`)
    as the commands use them: its notes on standard error, no plan an error."""
    planned = plan_candidates(problem, k=k, planner=planner, method=cast("Method", method),
                              optimize=cast("Optimize", optimize), timeout=timeout,
                              without=without, experience=experience if experience is not None
                              else db, pooling=cast("Pooling", pooling),
                              notes=lambda n: click.echo(f"selfassess: {n}", err=True))
    planned.found(problem)
    return planned.candidates, planned.account, planned.experience or experience


@click.command(short_help="Find k candidate plans that differ in what the robot does.")
@pooling_option
@domain_options
@db_option
@planner_options
@click.option("--out-dir", type=click.Path(file_okay=False),
              help="Write each plan to DIR/plan-N.plan (the common plan format).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def plan(domain_path: str | None, problem_path: str | None, db: str | None, k: int,
         planner: str, planner_options: tuple[str, ...], grounder: str, method: str,
         optimize: str, timeout: float, without: tuple[str, ...], out_dir: str | None,
         as_json: bool, pooling: str) -> None:
    """Find k candidate plans for the problem's goal that differ in what the robot does."""
    from selfassess.executive.candidates import write_plans
    from selfassess.executive.ranking_report import plans_json

    _, problem = load(domain_path, problem_path)
    choice = PlannerChoice(planner, planner_options, cast("Grounder", grounder))
    found, info, _ = candidates_for(problem, db, k, choice, method, optimize, timeout,
                                    excluded(problem, without), pooling=pooling)
    if out_dir:
        write_plans(found, out_dir, planner)
    if as_json:
        emit_json(plans_json(info, list(found.plans)))
        return
    click.echo(f"{len(found.plans)} plan(s) for {portable(problem.path)} by {planner} "
               f"({method}; {found.searches} search(es), {found.seconds:.2f} s, "
               f"{found.duplicates} duplicate(s) dropped)")
    for i, c in enumerate(found.plans, start=1):
        click.echo(f"\nplan {i} ({c.origin}): {len(c.steps)} steps")
        for name, args in c.steps:
            click.echo(f"  ({' '.join((name, *args))})")


@click.command(short_help="Find k candidate plans, assess and rank them.")
@domain_options
@db_option
@planner_options
@click.option("--by", type=click.Choice(["success", "time", "deadline", "reward"]),
              default="success", show_default=True, help="What the ranking maximises.")
@click.option("--deadline", type=click.FloatRange(min=0), help="Seconds, for --by deadline.")
@click.option("--reward", type=float, default=100.0, show_default=True,
              help="Reward of a success, for --by reward.")
@click.option("--time-cost", type=float, default=0.1, show_default=True,
              help="Reward lost per second, for --by reward.")
@click.option("--runs", type=runs_type(2), default=1000, show_default=True,
              help="Monte-Carlo runs per plan (1,000 for a look, about ±0.03 on each "
              "P(success); 'run' simulates 10,000 since the robot acts on its choice; --race "
              "separates close plans with fewer)." + RUNS_HELP)
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Seed of the simulations (a fixed default, so that a ranking repeats; "
              "'run' draws one, as each run is a new episode).")
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True)
@engine_option
@pooling_option
@click.option("--race", "do_race", is_flag=True,
              help="Race the plans instead (vectorized engine, strict): rounds of 2,000 paired "
              "rollouts, dropping a plan once it is behind beyond a Bonferroni bound "
              "(executive/race.py); text or --json.")
@click.option("--format", "fmt", type=click.Choice(["text", "json", "markdown", "html"]),
              default="text", show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Same as --format json.")
@click.option("--out", type=click.Path(dir_okay=False), help="Write the report to a file.")
def rank(domain_path: str | None, problem_path: str | None, db: str | None, k: int,
         planner: str, planner_options: tuple[str, ...], grounder: str, method: str,
         optimize: str, timeout: float,
         without: tuple[str, ...], by: str,
         deadline: float | None, reward: float, time_cost: float, runs: int, seed: int,
         mode: str, engine: str, do_race: bool, fmt: str, as_json: bool,
         out: str | None, pooling: str) -> None:
    """Find k candidate plans, assess each, and rank them: which would the robot choose, and
    why."""
    from selfassess.executive import ranking_report as render
    from selfassess.executive.candidates import experience_of
    from selfassess.executive.rank import Options, to_json
    from selfassess.executive.rank import rank as do_rank

    if by == "deadline" and deadline is None:
        raise click.UsageError("--by deadline needs --deadline SECONDS")
    if out:
        check_writable(out, "the ranking")  # before planning and ranking, not after them
    _, problem = load(domain_path, problem_path)
    experience = experience_of(db, problem)  # a missing database: before planning
    choice = PlannerChoice(planner, planner_options, cast("Grounder", grounder))
    found, info, _ = candidates_for(problem, db, k, choice, method, optimize, timeout,
                                    excluded(problem, without), experience=experience,
                                    pooling=pooling)
    goal = f"the goal of {os.path.basename(problem.path)}"
    if do_race:
        _race(problem, list(found.plans), experience, Options(by, deadline, reward, time_cost),
              seed, mode, goal, as_json or fmt == "json", cast("Pooling", pooling))
        return
    result = do_rank(problem, list(found.plans), experience,
                     opts=Options(by, deadline, reward, time_cost), runs=runs, seed=seed,
                     mode=cast("Mode", mode), task=goal, planner=info, engine=engine,
                     pooling=cast("Pooling", pooling))
    fmt = "json" if as_json else fmt
    if fmt == "json":
        text = json_text(to_json(result))
    elif fmt == "markdown":
        text = render.markdown(result)
    elif fmt == "html":
        text = render.page(result)
    else:
        text = render.text(result)
    if out:
        write_text(out, text, "the ranking")
        click.echo(f"wrote the ranking of {len(result.entries)} plan(s) to {out}")
    else:
        click.echo(text)


def _race(problem: Problem, plans: list[Any], experience: Any, opts: Any, seed: int,
          mode: str, goal: str, as_json: bool, pooling: Pooling) -> None:
    from selfassess.executive.race import race

    if mode != "strict":
        raise click.UsageError("--race pairs rollouts under the strict semantics: drop "
                               "--mode monitor")
    r = race(problem, plans, experience, opts=opts, seed=seed, pooling=pooling)
    rows = sorted(r.lanes, key=lambda lane: (lane.dropped_after is not None,
                                             -(lane.dropped_after or 0), -lane.mean))
    if as_json:
        emit_json({"schema": "selfassess.race/1", "task": goal, "criterion": opts.by,
                   "winner": r.winner, "rounds": r.rounds, "batch": r.batch,
                   "rollouts": r.rollouts, "z": r.z, "plans": [
                       {"candidate": lane.number, "origin": lane.candidate.origin,
                        "actions": [f"{n}({', '.join(a)})" for n, a in lane.candidate.steps],
                        "rollouts": lane.n, "mean": lane.mean,
                        "dropped_after": lane.dropped_after,
                        "behind": list(lane.behind) if lane.behind else None}
                       for lane in rows]})
        return
    click.echo(f"Racing {len(plans)} candidate plan(s) for {goal} by {opts.by}: rounds of "
               f"{r.batch} paired rollouts, z = {r.z:.2f} (α = 0.05 over every comparison "
               "and look)")
    click.echo(f"{'plan':>4}  {'rollouts':>9}  {'mean':>8}  status")
    for lane in rows:
        status = "winner" if lane.number == r.winner else (
            f"dropped after {lane.dropped_after:,}: behind the leader's same rollouts by "
            f"{lane.behind[0]:.4f} ± {lane.behind[1]:.4f}"
            if lane.dropped_after is not None and lane.behind is not None
            else "left: within noise of the leader")
        click.echo(f"{lane.number:>4}  {lane.n:>9,}  {lane.mean:>8.4f}  {status}")
    verdict = f"plan {r.winner}" if r.winner else "no single plan"
    click.echo(f"{verdict} after {r.rounds} round(s), {r.rollouts:,} rollouts in all")
