"""``selfassess timeline``: a run's events drawn as one self-contained page, ``run.html``
(:mod:`selfassess.executive.timeline`)."""

from __future__ import annotations

import click

from selfassess.executive.timeline import write_page


@click.command("timeline", short_help="Draw an events file as run.html.")
@click.argument("events_file", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              default="selfassess-timeline", show_default=True,
              help="Directory for run.html and its figures (fig-timeline.png, .svg).")
def timeline(events_file: str, out_dir: str) -> None:
    """Draw EVENTS_FILE (from 'selfassess execute --events FILE', or selfassess run's
    events.jsonl) as run.html: P(success from here) and the expected finish after every
    action, with the deviations marked, and a table of the steps."""
    click.echo(f"wrote {write_page(events_file, out_dir)}")
