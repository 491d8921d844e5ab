"""``selfassess experience diagnose``: what the learned model's conditions miss."""

from __future__ import annotations

import click

from selfassess.cli.common import db_option, domain_options, emit_json, load


@click.command("diagnose")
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
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/json.md).")
def diagnose(db: str | None, domain_path: str | None, problem_path: str | None,
             alpha: float, min_count: int, tag: str, all_tags: bool, as_json: bool) -> None:
    """Atoms of the before-state outside Π, plan or script contexts, and drift over time that
    split an action's outcomes beyond chance (Fisher's exact test, Benjamini–Hochberg),
    each with a suggested split of Π (docs/experience.md, "Diagnose")."""
    from selfassess.assess.diagnose import diagnose as run_diagnosis
    from selfassess.assess.diagnose import to_json
    from selfassess.assess.experience import load_experience

    domain, problem = load(domain_path, problem_path)
    exp = load_experience(db, domain, tag=None if all_tags else tag)
    result = run_diagnosis(domain, exp, problem.objects, alpha=alpha, min_count=min_count)
    if as_json:
        emit_json(to_json(result, exp.domain.to_json() if exp.domain else None))
        return
    findings = result.findings
    click.echo(f"Experience  {result.experience}")
    click.echo(f"Keys        {result.keys} with at least {min_count} observations, "
               f"{result.varying} of them with both outcomes")
    click.echo(f"Tests       {len(result.tests)} (Fisher's exact test; Benjamini–Hochberg at "
               f"α = {alpha:g} over all of them)")
    if not findings:
        click.echo("Findings    nothing beyond chance")
        if result.tests:
            t = result.tests[0]
            click.echo(f"            closest: {t.key}, {t.kind} {t.candidate}: p = {t.p:.3g}, "
                       f"q = {t.q:.3g}")
        return
    click.echo(f"Findings    {len(findings)} beyond chance, smallest q first")
    for i, t in enumerate(findings, start=1):
        click.echo("")
        click.echo(f"{i}. {t.key} ({t.level})  {t.kind}: {t.candidate}")
        for s in t.sides:
            click.echo(f"     {s.label}: {s.successes} of {s.n} succeeded ({s.rate:.3f})")
        click.echo(f"     p = {t.p:.3g}   q = {t.q:.3g}")
        if t.equivalent:
            click.echo(f"     the same split: {'; '.join(t.equivalent)}")
        click.echo(f"     suggestion: {t.suggestion}")
