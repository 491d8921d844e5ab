"""Opening the store a name gives: a PostgreSQL server's database for a ``postgresql://``
URL, else an SQLite file. The one ``open_store`` of the package: the commands, the executive
and the public API (``selfassess.open_store``) all call it."""

from __future__ import annotations

import os

from selfassess.assess.experience.rows import URL_SCHEMES, is_url, redact
from selfassess.assess.experience.store import Store
from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag


def open_store(db: str | os.PathLike[str], *, create: bool = True,
               domain: DomainTag | None = None) -> Store:
    """The store ``db`` names: ``postgresql://USER@HOST:PORT/DB`` a PostgreSQL server's
    database (docs/guides/scale.md), anything else an SQLite file; use it as a context
    manager. ``create``: make it (its tables) when it has none, else an error; ``domain``:
    the domain recorded observations get when they name none."""
    db = os.fspath(db)
    if is_url(db):
        scheme = db.split("://", 1)[0]
        if scheme.lower() not in URL_SCHEMES:
            raise ExperienceError(f"unknown database URL scheme '{scheme}'; valid: "
                                  "postgresql://USER@HOST:PORT/DB, or a file name",
                                  Position(redact(db), 1, 1))
        from selfassess.assess.experience.postgres import PostgresStore

        return PostgresStore(db, create=create, domain=domain)
    from selfassess.assess.experience.sqlite import ExperienceStore

    return ExperienceStore(db, create=create, domain=domain)
