"""``selfassess experience diagnose``: what the learned model's conditions miss."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from selfassess.cli.common import db_option, domain_options, emit_json

if TYPE_CHECKING:
    from selfassess.executive.experience import SplitTest


@click.command("diagnose", short_help="Find what splits outcomes beyond chance.")
@db_option
@domain_options
@click.option("--alpha", type=click.FloatRange(min=0, max=1, min_open=True, max_open=True),
              default=0.05, show_default=True,
              help="False discovery rate: a test is a finding when its Benjamini–Hochberg q "
              "is at most this.")
@click.option("--min-count", type=click.IntRange(min=2), default=20, show_default=True,
              help="Observations a key (action, arguments or their types, the Π disjuncts "
              "that held) needs before it is tested.")
@click.option("--tag", default="train", show_default=True,
              help="Diagnose the observations with this tag (assessments learn from 'train'; "
              "evaluation runs are 'eval').")
@click.option("--all-tags", is_flag=True,
              help="Diagnose every tag together; the tag is then a context that may split "
              "outcomes too (training against evaluation).")
@click.option("--top", type=click.IntRange(min=0), default=0, show_default=True,
              help="Also list the N tests of smallest q that are not findings.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/reference/json.md).")
def diagnose(db: str | None, domain_path: str | None, problem_path: str | None,
             alpha: float, min_count: int, tag: str, all_tags: bool, top: int,
             as_json: bool) -> None:
    """Atoms of the before-state outside Π, plan or script contexts, and drift over time that
    split an action's outcomes beyond chance (Fisher's exact test, Benjamini–Hochberg),
    each with a suggested split of Π (docs/guides/experience.md, "Diagnose")."""
    from selfassess.executive.experience import diagnose_experience, diagnosis_json

    result, recorded_for = diagnose_experience(db, domain=domain_path, problem=problem_path,
                                               alpha=alpha, min_count=min_count,
                                               tag=None if all_tags else tag)
    if as_json:
        emit_json(diagnosis_json(result, recorded_for, top=top))
        return
    click.echo(f"Experience  {result.experience}")
    click.echo(f"Keys        {result.keys} with at least {min_count} observations, "
               f"{result.varying} of them with both outcomes")
    kinds = ", ".join(f"{n} {k}" for k, n in result.by_kind.items())
    click.echo(f"Tests       {len(result.tests)} ({kinds}; Fisher's exact test, "
               f"Benjamini–Hochberg at α = {alpha:g} over all of them)")
    findings = result.findings
    if findings:
        click.echo(f"Findings    {len(findings)} beyond chance, smallest q first")
    else:
        click.echo("Findings    nothing beyond chance")
        if result.tests and not top:
            t = result.tests[0]
            click.echo(f"            closest: {t.key}, {t.kind} {t.candidate}: p = {t.p:.3g}, "
                       f"q = {t.q:.3g}")
    for i, t in enumerate(findings, start=1):
        _block(f"{i}.", t)
    if top and result.others:
        click.echo("")
        click.echo(f"Not beyond chance: the {min(top, len(result.others))} of smallest q")
    for t in result.others[:top]:
        _block("-", t)


def _block(mark: str, t: SplitTest) -> None:
    """One test: its key, candidate, both sides' counts, p and q, and the suggestion."""
    click.echo("")
    click.echo(f"{mark} {t.key} ({t.level})  {t.kind}: {t.candidate}")
    for s in t.sides:
        click.echo(f"     {s.label}: {s.successes} of {s.n} succeeded ({s.rate:.3f})")
    click.echo(f"     p = {t.p:.3g}   q = {t.q:.3g}")
    if t.equivalent:
        click.echo(f"     the same split: {'; '.join(t.equivalent)}")
    click.echo(f"     suggestion: {t.suggestion}")
