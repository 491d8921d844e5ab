"""The SQLite store: one file, the embedded default (docs/guides/experience.md).

WAL journal with ``synchronous=FULL``: a write returns once it is committed, so a record
that was acknowledged survives a crash. A busy database is waited for (60 s) rather than
reported as locked. Writers take the database's one write lock for a transaction at a time
(an import only for the writing: :meth:`Store.import_records` reads and checks first).
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
from collections.abc import Callable, Sequence
from typing import TypeVar

from selfassess.assess.experience import rows as common
from selfassess.assess.experience.rows import (
    COLUMNS,
    RECORD_TABLES,
    SCHEMA_VERSION,
    STATISTICS_TABLES,
    Cursor,
    Row,
    dialect,
)
from selfassess.assess.experience.store import Store, rebuild_statistics
from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag

T = TypeVar("T")

STATISTICS = dialect(STATISTICS_TABLES, "sqlite")
_SCHEMA = ";\n".join(dialect(RECORD_TABLES, "sqlite") + STATISTICS) + ";"

# The steps that take a database from version k to k + 1, in order: statements, or a
# function of the store and its cursor. Every version a selfassess ever wrote has its step
# here, so any older database can be brought forward.
Step = str | Callable[[Store, Cursor], None]
MIGRATIONS: dict[int, tuple[Step, ...]] = {
    # 2: assessments read one tag (train) of the experience: index it.
    1: ("CREATE INDEX IF NOT EXISTS observations_tag ON observations (tag)",),
    # 3: every record knows the domain it was recorded for (NULL: recorded before this).
    2: ("ALTER TABLE observations ADD COLUMN domain TEXT",
        "ALTER TABLE observations ADD COLUMN fingerprint TEXT",
        "CREATE INDEX IF NOT EXISTS observations_domain ON observations (domain, fingerprint)"),
    # 4: the learner's sufficient statistics, counted from the records there are.
    3: (*STATISTICS, rebuild_statistics),
}


class ExperienceStore(Store):
    """An experience database file. Use as a context manager, or call :meth:`close`.

    ``domain``: the domain this store records for; :meth:`add` and :meth:`add_many` give it
    to every observation that does not name one itself. ``create``: make the file when it
    does not exist (and say so through :data:`notify`), else an error.
    """

    def __init__(self, path: str, *, create: bool = True,
                 domain: DomainTag | None = None) -> None:
        super().__init__(path, domain)
        exists = os.path.exists(path)
        if not create and not exists:
            raise ExperienceError(f"no experience database at '{path}'", Position(path, 1, 1))
        if exists and not os.path.isfile(path):
            # SQLite would take a device such as /dev/null for an empty database and make
            # its journal beside it (/dev/null-journal).
            raise ExperienceError("not an experience database: not a regular file",
                                  Position(path, 1, 1))
        parent = os.path.dirname(os.path.abspath(path))
        try:
            os.makedirs(parent, exist_ok=True)
            self._db = sqlite3.connect(path, timeout=60.0, isolation_level=None)
        except (OSError, sqlite3.Error) as exc:
            raise ExperienceError(f"cannot open experience database: {exc}",
                                  Position(path, 1, 1)) from exc
        try:
            try:
                self._setup()
            except sqlite3.OperationalError:
                if not exists or _writable(path):
                    raise
                # A database on read-only storage: SQLite cannot make the WAL's shared
                # memory beside it, so it is opened as the immutable file it is, and read.
                self._db.close()
                self._db = sqlite3.connect(f"{_uri(path)}?mode=ro&immutable=1", uri=True,
                                           isolation_level=None)
                self._setup()
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise ExperienceError(f"not a selfassess experience database ({exc})",
                                  Position(path, 1, 1)) from exc
        if not exists:
            common.notify(f"{path}: created a new experience database")

    def _setup(self) -> None:
        db = self._db
        db.execute("PRAGMA busy_timeout = 60000")
        version = db.execute("PRAGMA user_version").fetchone()[0]
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if version > SCHEMA_VERSION:
            db.close()
            raise ExperienceError(
                f"database schema version {version} is newer than this selfassess supports "
                f"(version {SCHEMA_VERSION}); upgrade selfassess", Position(self.path, 1, 1))
        if tables and "observations" not in tables:
            db.close()
            raise ExperienceError("an SQLite database, but not a selfassess experience "
                                  f"database (tables: {', '.join(sorted(tables))})",
                                  Position(self.path, 1, 1))
        if tables and version < 1:
            db.close()
            raise ExperienceError(f"database schema version {version} is not one selfassess "
                                  f"wrote (versions 1 to {SCHEMA_VERSION})",
                                  Position(self.path, 1, 1))
        # A read-only file cannot switch to WAL: reads still work, and writes report the error.
        with contextlib.suppress(sqlite3.OperationalError):
            db.execute("PRAGMA journal_mode = WAL")
        db.execute("PRAGMA synchronous = FULL")
        if tables and version < SCHEMA_VERSION:
            self._migrate(version)
        if not tables:
            try:
                db.execute("BEGIN IMMEDIATE")
                for stmt in _SCHEMA.split(";"):
                    if stmt.strip():
                        db.execute(stmt)
                db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                           (str(SCHEMA_VERSION),))
                db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                db.execute("COMMIT")
            except sqlite3.Error as exc:
                if db.in_transaction:
                    db.execute("ROLLBACK")
                raise ExperienceError(f"cannot create the experience database: {exc}",
                                      Position(self.path, 1, 1)) from exc

    def _migrate(self, version: int) -> None:
        """Bring a version-``version`` database forward to :data:`SCHEMA_VERSION`: a backup
        first, then every step in one transaction, so that it is either all done or not
        at all (and the backup is kept either way)."""
        db = self._db
        where = Position(self.path, 1, 1)
        try:
            db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            db.close()
            raise ExperienceError(f"database schema version {version} needs migrating to "
                                  f"version {SCHEMA_VERSION}, but the database cannot be "
                                  f"written ({exc})", where) from exc
        now, part = version, ""
        try:
            # Another process may have migrated it while this one waited for the lock.
            now = db.execute("PRAGMA user_version").fetchone()[0]
            if now >= SCHEMA_VERSION:
                db.execute("COMMIT")
                return
            # A write before the backup: a database that cannot be written is refused
            # here, before a backup is made of it (one more on every attempt).
            db.execute(f"PRAGMA user_version = {now}")
            backup = _backup_path(self.path, now)
            part = f"{backup}.part"
            # A second connection reads the database as it is, which the lock this one
            # holds keeps still, into the backup; only a whole backup gets its name.
            with contextlib.closing(sqlite3.connect(self.path)) as src, \
                    contextlib.closing(sqlite3.connect(part)) as dst:
                src.backup(dst)
            os.replace(part, backup)
            part = ""
            for step in range(now, SCHEMA_VERSION):
                for stmt in MIGRATIONS[step]:
                    if isinstance(stmt, str):
                        db.execute(stmt)
                    else:
                        stmt(self, db.cursor())
            db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                       (str(SCHEMA_VERSION),))
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            db.execute("COMMIT")
        except (sqlite3.Error, OSError) as exc:
            self._abandon(part)
            if isinstance(exc, sqlite3.OperationalError) and \
                    ("readonly" in str(exc) or not _writable(self.path)):
                raise ExperienceError(f"database schema version {now} needs migrating to "
                                      f"version {SCHEMA_VERSION}, but the database cannot be "
                                      f"written ({exc}); it is unchanged", where) from exc
            raise ExperienceError(f"cannot migrate the database from schema version {now} "
                                  f"to {SCHEMA_VERSION} ({exc}); it is unchanged", where) \
                from exc
        common.notify(f"{self.path}: migrated the experience database from schema version {now} "
               f"to {SCHEMA_VERSION}; the version-{now} database is kept as {backup}")

    def _abandon(self, part: str) -> None:
        """Roll back a migration and close; remove its partial backup."""
        db = self._db
        if db.in_transaction:
            db.execute("ROLLBACK")
        db.close()
        if part and os.path.exists(part):
            os.unlink(part)

    def close(self) -> None:
        """Close the database."""
        self._db.close()

    def _write(self, fn: Callable[[Cursor], T]) -> T:
        db = self._db
        try:
            db.execute("BEGIN IMMEDIATE")
            out = fn(db.cursor())
            db.execute("COMMIT")
        except sqlite3.Error as exc:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise ExperienceError(f"cannot write to the experience database: {exc}",
                                  Position(self.path, 1, 1)) from exc
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise
        return out

    def _insert(self, cur: Cursor, rows: Sequence[Row]) -> list[tuple[int, int]]:
        # The write lock is this transaction's: the rows with ids past the largest before
        # are exactly the ones it inserts.
        (last,) = cur.execute("SELECT COALESCE(MAX(id), 0) FROM observations").fetchone()
        cur.executemany(f"INSERT OR IGNORE INTO observations ({', '.join(COLUMNS)}) "
                        f"VALUES ({', '.join('?' * len(COLUMNS))})", rows)
        new = dict(cur.execute("SELECT uid, id FROM observations WHERE id > ?",
                               (last,)).fetchall())
        out = []
        for i, row in enumerate(rows):
            rid = new.pop(row[0], None)  # a uid given twice: its first row
            if rid is not None:
                out.append((int(rid), i))
        return out

    def _read(self, fn: Callable[[Cursor], T]) -> T:
        db = self._db
        try:
            # One read transaction: every statement of ``fn`` sees the same snapshot.
            db.execute("BEGIN")
            try:
                return fn(db.cursor())
            finally:
                if db.in_transaction:
                    db.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            raise ExperienceError(f"cannot read the experience database: {exc}",
                                  Position(self.path, 1, 1)) from exc


def _writable(path: str) -> bool:
    """Whether this process may write the database file and make files beside it (its
    journal, the WAL's shared memory)."""
    return os.access(path, os.W_OK) and os.access(os.path.dirname(os.path.abspath(path)),
                                                  os.W_OK)


def _uri(path: str) -> str:
    """An SQLite ``file:`` URI of ``path``."""
    from urllib.parse import quote

    return "file:" + quote(os.path.abspath(path))


def _backup_path(path: str, version: int) -> str:
    """``experience.db.v1.bak``, or with a number when that is taken: never overwritten."""
    out = f"{path}.v{version}.bak"
    k = 1
    while os.path.exists(out):
        k += 1
        out = f"{path}.v{version}.{k}.bak"
    return out


