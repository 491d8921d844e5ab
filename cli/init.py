"""``selfassess init``: a first companion file for a domain, so it can be assessed at once."""

from __future__ import annotations

import os
import tempfile

import click

from selfassess.cli.common import emit_json
from selfassess.domains import COMPANION_SUFFIX, load_domain
from selfassess.domains.errors import DomainError, Position
from selfassess.domains.skeleton import PLACEHOLDER, companion_skeleton


def _write_new(path: str, text: str, *, force: bool) -> None:
    """Write ``text`` to ``path`` whole or not at all; an existing file only with ``force``."""
    if os.path.exists(path) and not force:
        raise DomainError(f"'{path}' exists; it is kept (give --force to replace it, or "
                          "--out FILE to write elsewhere)", Position(path, 1, 1))
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise DomainError(f"cannot write the companion file: {exc.strerror}",
                          Position(path, 1, 1)) from exc


@click.command("init", short_help="Write a first companion file for a PDDL domain.")
@click.argument("domain_file", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(dir_okay=False),
              help="Where to write the companion (default: beside DOMAIN_FILE, with the "
              f"'{COMPANION_SUFFIX}' suffix, where selfassess looks for it).")
@click.option("--force", is_flag=True, help="Replace an existing companion file.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as JSON.")
def init(domain_file: str, out: str | None, force: bool, as_json: bool) -> None:
    """Write a first companion file for DOMAIN_FILE (a PDDL domain): every action with its
    effect as one success group and a prior marked PLACEHOLDER, so that tasks of the domain
    can be assessed before the robot has any experience of it."""
    path = out or os.path.splitext(domain_file)[0] + COMPANION_SUFFIX
    if os.path.exists(path) and not force:
        _write_new(path, "", force=False)  # refuse before reading anything
    domain = load_domain(domain_file, companion=False)
    text = companion_skeleton(domain, os.path.basename(domain_file))
    _write_new(path, text, force=force)
    actions = sorted(domain.actions)
    if as_json:
        emit_json({"schema": "selfassess.init/1", "domain": domain.name, "companion": path,
                   "actions": actions, "placeholder_priors": actions})
        return
    click.echo(f"wrote {path}: {len(actions)} action(s), each with its effect as one "
               f"success group and a prior marked {PLACEHOLDER}")
    click.echo("  fill in each prior (or record executions), name the failure modes, and "
               "split effects into groups where they fail apart: docs/guides/companion.md")
