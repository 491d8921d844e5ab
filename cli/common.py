"""Options and helpers shared by the ``selfassess`` commands."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from selfassess.domains import limits, load_problem
from selfassess.domains.files import json_text as json_text
from selfassess.domains.model import Domain, Problem
from selfassess.executive.loading import load_domain_checked


def domain_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--domain and --problem."""
    f = click.option("--problem", "problem_path", type=click.Path(dir_okay=False),
                     help="PDDL problem whose initial state the task starts from "
                     "(default: the domain's default problem).")(f)
    f = click.option("--domain", "domain_path", type=click.Path(),
                     help="Domain directory (domain.pddl and domain.assess) or domain .pddl "
                     "file (default: the bundled FetchIt! domain). Read within documented "
                     f"limits (docs/reference/semantics.md): a formula's DNF at most "
                     f"{limits.DISJUNCTS.default:,} disjuncts (${limits.DISJUNCTS.env}), "
                     f":max-steps at most {limits.SCRIPT_STEPS.default:,} "
                     f"(${limits.SCRIPT_STEPS.env}), :max-depth at most "
                     f"{limits.SCRIPT_DEPTH.default}, lists nested at most "
                     f"{limits.NESTING.default} deep.")(f)
    return f


def db_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """--db."""
    return click.option("--db", type=click.Path(dir_okay=False),
                        help="Experience database (default: $SELFASSESS_DB, else the user data "
                        "directory's, else the embedded default experience, the Drake arena's "
                        "training; 'default' or 'arena' force it, 'standin' names the "
                        "stand-in model's training).")(f)


class Runs(click.IntRange):
    """A number of Monte-Carlo runs: at least ``min``, and at most the documented limit
    (:data:`limits.RUNS`; every run's outcome, duration and location are kept), checked
    here, before any run is made."""

    name = "runs"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        n = super().convert(value, param, ctx)
        flag = param.opts[0] if param is not None and param.opts else "runs"
        limits.check(limits.RUNS, n, flag)
        return n


def runs_type(at_least: int = 1) -> Runs:
    """The type of a --runs option (see :class:`Runs`)."""
    return Runs(min=at_least)


RUNS_HELP = (f" At most {limits.RUNS.default:,} (${limits.RUNS.env} raises it).")

# numpy's generators take non-negative seeds only.
SEED = click.IntRange(min=0)


def sim_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--runs, --seed, --mode, --exact, --engine, --posterior."""
    f = click.option("--posterior", "posterior_draws", type=click.IntRange(min=0),
                     default=100, show_default=True,
                     help="Draws of the model's parameters from their posteriors given the "
                     "experience, for the interval the experience allows (0: none).")(f)
    f = engine_option(f)
    f = pooling_option(f)
    f = click.option("--exact", is_flag=True,
                     help="Also run the exact evaluator (forward propagation).")(f)
    f = click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
                     show_default=True,
                     help="strict: Algorithm 1; monitor: section III-D, go on while the next "
                     "step can start.")(f)
    f = click.option("--seed", type=SEED, default=0, show_default=True,
                     help="Random seed: same seed, same numbers (a fixed default, so that an "
                     "assessment repeats; 'run' draws one, as each run is a new episode).")(f)
    f = click.option("--runs", type=runs_type(), default=1000, show_default=True,
                     help="Monte-Carlo runs (1,000 give one task's P(success) to about ±0.03; "
                     "'run' simulates 10,000 to separate plans a few points apart)." + RUNS_HELP)(f)
    return f


def pooling_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """--pooling: how the learned model pools estimates, for this command (every model it
    builds: the assessments, the rankings, the re-assessments during execution), given to
    each call as its ``pooling``."""
    return click.option("--pooling", type=click.Choice(["partial", "none"]),
                        default="partial", show_default=True,
                        help="partial: an estimate with few observations borrows from the "
                        "same action on arguments of its types, and those from the action's, "
                        "as far as the data say they differ (docs/reference/semantics.md); none: "
                        "each "
                        "estimate from its own observations only (the paper's estimator).")(f)


def engine_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """--engine."""
    return click.option("--engine", type=click.Choice(["vector", "reference"]),
                        default="vector", show_default=True,
                        help="vector: many runs at once in numpy; reference: the reference "
                        "interpreter, one run at a time (the executable specification).")(f)


RAY_HELP = ("Run the episodes on a Ray cluster: 'auto' joins the one $RAY_ADDRESS names or "
            "starts one on this machine; ADDRESS joins that cluster (its nodes need "
            "selfassess installed; the database stays here). docs/guides/scale.md.")


def workers_options(workers_help: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """--workers (its help ``workers_help``) and --ray: episodes in parallel
    (:func:`selfassess.assess.training.parallel.run_parallel`)."""
    def options(f: Callable[..., Any]) -> Callable[..., Any]:
        f = click.option("--ray", "ray_address", metavar="auto|ADDRESS", help=RAY_HELP)(f)
        return click.option("--workers", type=click.IntRange(min=1), default=1,
                            show_default=True, help=workers_help)(f)
    return options


def load(domain_path: str | None, problem_path: str | None, *,
         task: str | None = None) -> tuple[Domain, Problem]:
    """The domain and the problem the user chose, or the defaults (see
    :func:`selfassess.executive.loading.load`); no default problem is a usage error."""
    domain = load_domain_checked(domain_path, task, problem_path)
    path = problem_path or domain.default_problem
    if path is None:
        raise click.UsageError("the domain names no default problem: give --problem FILE")
    return domain, load_problem(domain, path)


@contextmanager
def progress(total: int, label: str, enabled: bool = True,
             minimum: int = 200) -> Iterator[Callable[[int], None]]:
    """A progress bar on standard error, when it is a terminal and there are at least
    ``minimum`` steps."""
    if not enabled or not sys.stderr.isatty() or total < minimum:
        yield lambda _n: None
        return
    with click.progressbar(length=total, label=label, file=sys.stderr) as bar:
        last = [0]

        def step(n: int) -> None:
            bar.update(n - last[0])
            last[0] = n

        yield step


def emit_json(data: Any) -> None:
    """Print a JSON document to standard output (docs/reference/json.md; its schema in
    ``selfassess.schemas``)."""
    click.echo(json_text(data))


