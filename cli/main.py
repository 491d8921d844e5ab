"""``selfassess``: assess, ask, compare, and manage experience from the command line.

Every mistake of the user's ends in one line on standard error, ``file:line:col: message``
where there is a file, and exit status 2; nothing is half-written.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import click

from selfassess.cli.common import (
    SEED,
    db_option,
    domain_options,
    emit_json,
    load,
    progress,
    sim_options,
    workers_options,
)
from selfassess.domains import bundled_domain_dir, load_domain
from selfassess.domains.errors import SelfAssessError
from selfassess.domains.files import check_writable, write_lines
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Problem
from selfassess.domains.tasks import Task, parse_task
from selfassess.domains.whatif import WhatIf
from selfassess.executive.options import KIT

if TYPE_CHECKING:
    from selfassess.executive.options import Backend, EngineName, Mode, Pooling
    from selfassess.executive.training import ProtocolName

PAPER_TASKS = ("fetch(robot, largegear, caddy)", "assemble(robot, caddy)")


class Group(click.Group):
    """A click group that turns our errors, and click's, into one line and exit status 2.

    The commands named in ``lazy`` (name -> "module:attribute") are imported when they are
    run or listed, not when the group is: most of them import numpy, the planners or Drake,
    which a command that never needs them (an assessment, a mistake in the input) should
    not wait for."""

    def __init__(self, *args: Any, lazy: dict[str, str] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lazy = dict(lazy or {})

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.lazy})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.lazy and cmd_name not in self.commands:
            module, attr = self.lazy[cmd_name].split(":")
            command = getattr(importlib.import_module(module), attr)
            assert isinstance(command, click.Command)
            self.add_command(command, cmd_name)
        return super().get_command(ctx, cmd_name)

    def main(self, *args: Any, **kwargs: Any) -> Any:
        kwargs["standalone_mode"] = False
        try:
            return super().main(*args, **kwargs)
        except SelfAssessError as exc:
            click.echo(f"selfassess: {exc}", err=True)
            # 2: bad input; a planner's NoPlan says 3 (unsolvable), LimitReached 4.
            sys.exit(getattr(exc, "exit_code", 2))
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("selfassess: interrupted", err=True)
            sys.exit(130)
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = f"selfassess {ctx.command_path.split(' ', 1)[1]}" if ctx and \
                " " in ctx.command_path else "selfassess"
            hint = f" (see '{ctx.command_path} --help')" if ctx else ""
            click.echo(f"{where}: {exc.format_message()}{hint}", err=True)
            sys.exit(exc.exit_code)


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]},
             lazy={"plan": "selfassess.cli.planning:plan",
                   "rank": "selfassess.cli.planning:rank",
                   "execute": "selfassess.cli.execute:execute",
                   "evaluate": "selfassess.cli.evaluate:evaluate",
                   "run": "selfassess.cli.run:run",
                   "init": "selfassess.cli.init:init",
                   "explain": "selfassess.cli.explain:explain",
                   "timeline": "selfassess.cli.timeline:timeline"})
@click.version_option(package_name="selfassess")
def cli() -> None:
    """Robot self-assessment of expected task performance.

    Before it acts, the robot answers from its own experience: how likely am I to succeed,
    where will I most likely fail and why, and how long will it take.
    """
    from selfassess.executive.options import on_notice

    on_notice(_notice)


def _notice(message: str) -> None:
    click.echo(f"selfassess: {message}", err=True)




def main() -> None:
    """Entry point of the ``selfassess`` command."""
    cli()


def _assess(problem: Problem | WhatIf, task: Task, db: str | None, runs: int, seed: int,
            mode: str, exact: bool, engine: str, posterior_draws: int, pooling: str,
            label: str | None = None) -> Any:
    """Assess ``task`` (in a what-if, the assessment says what was changed), with a
    progress bar for a long simulation."""
    from selfassess.executive.assessing import assess_in

    with progress(runs, f"simulating {label or task}",
                  minimum=200 if engine == "reference" else 200_000) as step:
        return assess_in(problem, task, label=label, experience=db, runs=runs, seed=seed,
                         mode=cast("Mode", mode), exact=exact, engine=cast("EngineName", engine),
                         posterior_draws=posterior_draws, pooling=cast("Pooling", pooling),
                         progress=step)


def what_if_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--set, --unset, --without: what-if changes of the starting state."""
    f = click.option("--without", multiple=True, metavar="OBJECT",
                     help="As if OBJECT (or every object of a type) were not there, nor any "
                     "atom that mentions it (repeatable).")(f)
    f = click.option("--unset", multiple=True, metavar="ATOM",
                     help="As if ATOM were false at the start, e.g. 'hand-empty(robot)' "
                     "(repeatable).")(f)
    f = click.option("--set", "set_atoms", multiple=True, metavar="ATOM",
                     help="As if ATOM were true at the start, e.g. 'gripper-open(robot)' or "
                     "'(gripper-open robot)' (repeatable).")(f)
    return f


def _save_runs(path: str, task: str, scored: Any) -> None:
    write_lines(path, (json.dumps(record.to_json(), allow_nan=False) + "\n"
                       for record in scored.simulation.records(task)), "the runs")


# --- assess, ask, report ----------------------------------------------------------------------

@cli.command(short_help="Assess a task or a plan file from experience.")
@click.argument("task", required=False)
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False),
              help="Assess a plan file (one '(action arg ...)' a line) instead of a task.")
@domain_options
@db_option
@sim_options
@what_if_options
@click.option("--save-runs", type=click.Path(dir_okay=False),
              help="Write every simulated run (JSON Lines) for 'selfassess compare'.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def assess(task: str | None, plan_path: str | None, domain_path: str | None,
           problem_path: str | None, db: str | None, runs: int, seed: int, mode: str,
           exact: bool, engine: str, posterior_draws: int, pooling: str,
           set_atoms: tuple[str, ...], unset: tuple[str, ...], without: tuple[str, ...],
           save_runs: str | None, as_json: bool) -> None:
    """Assess TASK, e.g. "fetch(robot, largegear, caddy)", or a --plan file; with --set,
    --unset or --without, as if the starting state were so changed."""
    from selfassess.executive.assessing import changed, plan_in
    from selfassess.executive.loading import read_plan_file

    if (task is None) == (plan_path is None):
        raise click.UsageError("give either a TASK or --plan FILE")
    if save_runs:
        check_writable(save_runs, "the runs")  # before the simulation, not after it
    _, problem = load(domain_path, problem_path, task=task)
    where = changed(problem, set_atoms, unset, without)
    label = None
    if plan_path is not None:
        parsed, label = plan_in(where, read_plan_file(plan_path, problem))
    else:
        parsed = parse_task(task or "", problem)
    scored = _assess(where, parsed, db, runs, seed, mode, exact, engine, posterior_draws,
                     pooling, label)
    if save_runs:
        _save_runs(save_runs, scored.assessment.task, scored)
    if as_json:
        emit_json(scored.assessment.to_json())
    else:
        from selfassess.executive.text import assessment_text

        click.echo(assessment_text(scored.assessment))


@cli.command(short_help="Answer a question in the paper's words.")
@click.argument("question")
@domain_options
@db_option
@sim_options
@what_if_options
@click.option("--json", "as_json", is_flag=True, help="Print the answer and the assessment.")
def ask(question: str, domain_path: str | None, problem_path: str | None, db: str | None,
        runs: int, seed: int, mode: str, exact: bool, engine: str, posterior_draws: int,
        pooling: str, set_atoms: tuple[str, ...], unset: tuple[str, ...],
        without: tuple[str, ...], as_json: bool) -> None:
    """Answer a QUESTION in the paper's words, e.g.
    "What are your expected performance measures for task fetch a large gear?", or a
    what-if: "What if there were no small gear, how likely am I to fetch the large gear?"."""
    from selfassess.executive.assessing import ask as answer_question

    _, problem = load(domain_path, problem_path)
    with progress(runs, "simulating", minimum=200 if engine == "reference" else 200_000
                  ) as step:
        answered = answer_question(
            problem, question, set_atoms=set_atoms, unset=unset, without=without,
            experience=db, runs=runs, seed=seed, mode=cast("Mode", mode), exact=exact,
            engine=cast("EngineName", engine), posterior_draws=posterior_draws,
            pooling=cast("Pooling", pooling), progress=step)
    if as_json:
        emit_json(answered.to_json())
    else:
        click.echo(answered.text)


@cli.command(short_help="The paper's FetchIt! report: fetch and assemble assessed.")
@domain_options
@db_option
@sim_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def report(domain_path: str | None, problem_path: str | None, db: str | None, runs: int,
           seed: int, mode: str, exact: bool, engine: str, posterior_draws: int, pooling: str,
           as_json: bool) -> None:
    """The FetchIt! report: assess fetch(robot, largegear, caddy) and assemble(robot, caddy)."""
    from selfassess.executive.text import assessment_text

    _, problem = load(domain_path, problem_path)
    results = []
    for text in PAPER_TASKS:
        scored = _assess(problem, parse_task(text, problem), db, runs, seed, mode, exact,
                         engine, posterior_draws, pooling)
        results.append(scored.assessment)
    if as_json:
        emit_json({"schema": "selfassess.report/1",
                   "assessments": [a.to_json() for a in results]})
        return
    click.echo(("\n\n" + "=" * 78 + "\n\n").join(assessment_text(a) for a in results))


# --- compare ----------------------------------------------------------------------------------

@cli.command(short_help="Compare expected (simulated) with actual (executed) runs.")
@click.argument("expected", type=click.Path(dir_okay=False))
@click.argument("actual", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
@click.option("--report", "report_dir", type=click.Path(file_okay=False),
              help="Also write the figures (PNG, SVG) and a self-contained report.html here.")
def compare(expected: str, actual: str, as_json: bool, report_dir: str | None) -> None:
    """Compare EXPECTED (simulated) with ACTUAL (executed) runs of one task, as runs files
    written by 'assess --save-runs' or by a robot."""
    from selfassess.executive.experience import compare_files
    from selfassess.executive.text import comparison_text

    result, task = compare_files(expected, actual, report_dir=report_dir)
    if as_json:
        emit_json(result)
    else:
        click.echo(comparison_text(result, task))
        if report_dir:
            click.echo(f"Figures and report: {', '.join(result['files'])}")


# --- experience -------------------------------------------------------------------------------

@cli.group(cls=Group, lazy={"diagnose": "selfassess.cli.diagnose:diagnose"})
def experience() -> None:
    """Import, export, summarise and diagnose the robot's experience."""


@experience.command("import", short_help="Import JSON Lines or CSV: all records or none.")
@click.argument("file", type=click.Path(dir_okay=False, allow_dash=True))
@db_option
@click.option("--domain", "domain_path", type=click.Path(),
              help="Check records against this domain (default: the bundled FetchIt!).")
@click.option("--format", "fmt", type=click.Choice(["jsonl", "csv"]),
              help="The records' format (default: csv for a .csv or .csv.gz file, else JSON "
              "Lines).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def experience_import(file: str, db: str | None, domain_path: str | None, fmt: str | None,
                      as_json: bool) -> None:
    """Import FILE (JSON Lines or CSV, docs/guides/experience.md; '-' for standard input): all
    records or none."""
    from selfassess.executive.experience import ReadOnly, import_experience

    try:
        done = import_experience(file, db, domain=domain_path, fmt=fmt)
    except ReadOnly as exc:
        raise click.UsageError(exc.message) from None
    if as_json:
        emit_json(done)
        return
    dup = done["already_present"]
    click.echo(f"imported {done['imported']} observation(s) into {done['database']}"
               + (f" ({dup} already there)" if dup else "") + f"; {done['observations']} in all")


@experience.command("export")
@db_option
@click.option("--out", type=click.Path(dir_okay=False),
              help="Write to this file (.jsonl or .jsonl.gz) instead of standard output.")
@click.option("--tag", help="Only observations with this tag.")
@click.option("--json", "as_json", is_flag=True,
              help="With --out: print what was written as JSON (docs/reference/json.md).")
def experience_export(db: str | None, out: str | None, tag: str | None,
                      as_json: bool) -> None:
    """Export observations as JSON Lines."""
    from selfassess.executive.experience import export_experience

    if as_json and not out:
        raise click.UsageError("--json needs --out FILE: without it the records themselves "
                               "go to standard output")
    done = export_experience(db, out, tag=tag)
    if as_json:
        emit_json(done)
    elif out:
        click.echo(f"exported {done['observations']} observation(s) to {out}")


@experience.command("summary", short_help="What the experience holds, and what is learned.")
@db_option
@domain_options
@click.option("--verify", is_flag=True,
              help="Also recount the store's sufficient statistics from its records and "
              "compare them (exit status 1 when they differ).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def experience_summary(db: str | None, domain_path: str | None, problem_path: str | None,
                       verify: bool, as_json: bool) -> None:
    """What the experience holds, and what the model learns from it, per action."""
    from selfassess.executive.experience import ReadOnly, summarize

    try:
        done = summarize(db, domain=domain_path, problem=problem_path, verify=verify)
    except ReadOnly as exc:
        raise click.UsageError(exc.message) from None
    summary, checked = done.summary, done.verified
    if as_json:
        emit_json(summary)
        if checked is not None and not checked.ok:
            sys.exit(1)
        return
    click.echo(f"Experience  {summary['experience']}")
    click.echo(f"Observations {summary['observations']}   by source: "
               + ", ".join(f"{k} {v}" for k, v in summary["sources"].items()))
    click.echo("")
    click.echo(f"  {'action':<40} {'pre':<8} {'n':>5} {'success':>8} {'duration (s)':>16}")
    for row in summary["actions"]:
        click.echo(f"  {row['call']:<40} {row['pre']:<8} {row['n']:>5} "
                   f"{row['success_rate']:>8.3f} {row['duration_mean']:>8.1f} ± "
                   f"{row['duration_std']:<6.1f}")
    if checked is not None:
        click.echo("")
        for line in checked.differences:
            click.echo(f"differs: {line}")
        click.echo(f"Statistics {'equal to' if checked.ok else 'DIFFER from'} a recount of "
                   f"{checked.records} record(s) ({checked.signatures} signature(s))"
                   + ("" if checked.ok else f": {len(checked.differences)} difference(s)"))
        if not checked.ok:
            sys.exit(1)


# --- training ---------------------------------------------------------------------------------

@cli.command(short_help="Execute a training protocol, recording as it goes.")
@click.option("--backend", type=click.Choice(["drake", "standin"]), default="drake",
              show_default=True,
              help="The world that executes: 'drake', the physical FetchIt! arena; "
              "'standin', the documented stochastic model.")
@click.option("--protocol", type=click.Choice(["paper", "explore"]), default="paper",
              show_default=True,
              help="paper: fetch each part N times, then assemble M times; explore: also N "
              "fetches of each part with each fetch variant (top grasp, long routes, direct "
              "pickup).")
@click.option("--fetches", type=click.IntRange(min=0), default=25, show_default=True)
@click.option("--assembles", type=click.IntRange(min=0), default=25, show_default=True)
@click.option("--parts", default=",".join(KIT), show_default="all six",
              help=f"The parts fetched, comma-separated, of the kit's {', '.join(KIT)}.")
@click.option("--seed", type=SEED, default=2019, show_default=True)
@click.option("--db", type=click.Path(dir_okay=False), required=True,
              help="Experience database to record into (resumes what is there).")
@workers_options("Episodes in this many local processes at once (or Ray actors with --ray), "
                 "each building its own arena once; the observations are the same, uid for "
                 "uid, as in one process, each episode's committed as it ends.")
@domain_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def train(backend: str, protocol: str, fetches: int, assembles: int, parts: str, seed: int,
          db: str, workers: int, ray_address: str | None, domain_path: str | None,
          problem_path: str | None, as_json: bool) -> None:
    """Execute a training protocol and record every observation as it finishes.

    Interrupted, it resumes where it stopped when run again with the same options.
    """
    from selfassess.executive.training import UnknownPart
    from selfassess.executive.training import train as run_training

    chosen = tuple(p.strip() for p in parts.split(",") if p.strip())
    with contextlib.ExitStack() as stack:
        bars: list[Callable[[int], None]] = []

        def tick(done: int, total: int) -> None:
            if not bars:  # the protocol's length is known once it is made
                # Drake episodes take seconds each: show progress from the first.
                bars.append(stack.enter_context(progress(
                    total, "training", enabled=True,
                    minimum=1 if backend == "drake" else 200)))
            bars[0](done)

        try:
            trained = run_training(db, backend=cast("Backend", backend),
                                   protocol=cast("ProtocolName", protocol), fetches=fetches,
                                   assembles=assembles, parts=chosen, seed=seed,
                                   workers=workers, ray=ray_address, domain=domain_path,
                                   problem=problem_path, progress=tick)
        except UnknownPart as exc:
            raise click.BadParameter(exc.message, param_hint="'--parts'") from None
    if as_json:
        emit_json(trained.to_json())
        return
    click.echo(f"ran {trained.ran} episode(s) ({trained.episodes - trained.ran} already "
               f"recorded); {trained.observations} observation(s) in {trained.database}")


# --- domains ----------------------------------------------------------------------------------

@cli.command("check", short_help="Check a domain and a problem; show what was read.")
@domain_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def check(domain_path: str | None, problem_path: str | None, as_json: bool) -> None:
    """Check a domain (and a problem, when given or the domain names one) and show what was
    read: DNF pre-conditions, effects, scripts, the problem's objects, initial state, goal."""
    from selfassess.domains import load_problem
    from selfassess.domains.model import dnf_str

    domain = load_domain(domain_path or bundled_domain_dir())
    path = problem_path or domain.default_problem
    problem = load_problem(domain, path) if path else None
    if as_json:
        from selfassess.cli.domain_json import check_json

        emit_json(check_json(domain, problem))
        return
    click.echo(f"domain {domain.name} (fingerprint {domain_tag(domain).fingerprint}): "
               f"{len(domain.actions)} actions, {len(domain.scripts)} scripts"
               + (f"; problem {problem.name}: {len(problem.objects)} objects"
                  if problem else ""))
    for a in domain.actions.values():
        params = ", ".join(p.name for p in a.params)
        click.echo(f"  action {a.name}({params})")
        for i, c in enumerate(a.pre, start=1):
            click.echo(f"    Π_{i}: {dnf_str((c,))}")
        if a.operating != ((),):
            click.echo(f"    Ω: {dnf_str(a.operating)}")
        for g in a.groups:
            click.echo(f"    Σ[{g.name}]: {', '.join(map(str, g.literals))}")
        for fm in a.failures:
            click.echo(f"    Φ[{fm.name}] ({fm.group}): {', '.join(map(str, fm.literals))}")
    for s in domain.scripts.values():
        params = ", ".join(p.name for p in s.params)
        click.echo(f"  script {s.name}({params}): {len(s.body)} steps, at most "
                   f"{s.max_steps} per run")
    if problem is not None:
        click.echo(f"  problem {problem.name}: {len(problem.init)} initial atoms; goal "
                   f"{dnf_str(problem.goal)}")
