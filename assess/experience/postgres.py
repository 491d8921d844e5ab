"""The PostgreSQL store: a server's database that a fleet shares (docs/guides/scale.md).

``--db postgresql://USER@HOST:PORT/DB`` (a password in the URL, ``PGPASSWORD`` or
``~/.pgpass``, as libpq reads them; the tables go in the connection's current schema). The
same records, uids and statistics as the SQLite store, through :class:`Store`'s shared code:

- every write is one transaction, committed (``synchronous_commit = on`` for the session,
  whatever the server's default) before the records are acknowledged;
- writers do not wait for each other, except where two write the same new uid or
  signature at once; a transaction the server aborts to break a deadlock is run again, and
  so is one whose connection was lost: a server that does not answer (restarting) is waited
  for up to 60 s (``$SELFASSESS_PG_WAIT``), when opening and for each transaction; with
  content uids, writing a record again stores it once;
- a database without the tables gets them from the first command that records; the schema
  version is ``meta.schema_version``, and an older one is migrated with a backup of every
  table in a schema of its own (``selfassess_v3_backup``) kept beside it.
"""

from __future__ import annotations

import os
import random
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

import psycopg
from psycopg import errors

from selfassess.assess.experience import rows as common
from selfassess.assess.experience.rows import (
    COLUMNS,
    RECORD_TABLES,
    SCHEMA_VERSION,
    STATISTICS_TABLES,
    Cursor,
    Row,
    dialect,
    redact,
)
from selfassess.assess.experience.store import Store, rebuild_statistics
from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag

T = TypeVar("T")

# Advisory locks: making or migrating the tables (one process at a time), and merging one
# signature's chunks (the second key).
SETUP_LOCK = 0x5E1FA55E
COMPACT_LOCK = 0x5E1F
# A server that does not answer (restarting, a connection lost) is waited for this long,
# in seconds, when opening and for each transaction; $SELFASSESS_PG_WAIT sets it.
ENV_WAIT = "SELFASSESS_PG_WAIT"
# The server's states that pass: starting up, shutting down, a connection it ended.
TRANSIENT = {"57P01", "57P02", "57P03"}


def wait_seconds() -> float:
    """How long a server that does not answer is waited for ($SELFASSESS_PG_WAIT, else
    60 s)."""
    try:
        return max(0.0, float(os.environ.get(ENV_WAIT, "60")))
    except ValueError:
        return 60.0


def _transient(exc: psycopg.OperationalError) -> bool:
    """A failure to reach the server (refused, reset, restarting), not one it answered
    with (a wrong password, no such database)."""
    return exc.sqlstate is None or exc.sqlstate in TRANSIENT


STATISTICS = dialect(STATISTICS_TABLES, "postgres")
# The tables of version 3 (the layout before the statistics), and with them version 4's.
RECORDS = dialect(RECORD_TABLES, "postgres")
SCHEMA = (*RECORDS, *STATISTICS)
# The steps from version k to k + 1. A PostgreSQL store was first made at version 4; the
# step from 3 is the SQLite store's (tests/test_store.py lays a version-3 database out).
MIGRATIONS: dict[int, tuple[str | Callable[[Store, Cursor], None], ...]] = {
    3: (*STATISTICS, rebuild_statistics),
}
TABLES = ("meta", "observations", "signatures", "durations")


class _Cursor:
    """A psycopg cursor taking the shared code's ``?`` parameters."""

    def __init__(self, cur: psycopg.Cursor[Any]) -> None:
        self.raw = cur

    def execute(self, sql: str, params: Sequence[Any] = ()) -> _Cursor:
        self.raw.execute(sql.replace("?", "%s"), params)
        return self

    def executemany(self, sql: str, params: Iterable[Sequence[Any]]) -> _Cursor:
        self.raw.executemany(sql.replace("?", "%s"), params)
        return self

    def fetchone(self) -> Any:
        return self.raw.fetchone()

    def fetchall(self) -> list[Any]:
        return self.raw.fetchall()

    def fetchmany(self, size: int = 1) -> list[Any]:
        return self.raw.fetchmany(size)


def _message(exc: BaseException) -> str:
    """A server's error on one line (libpq's run to several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


class PostgresStore(Store):
    """An experience store in a PostgreSQL database (see the module's text)."""

    def __init__(self, url: str, *, create: bool = True,
                 domain: DomainTag | None = None) -> None:
        super().__init__(redact(url), domain)
        self._url = url
        self._conn: psycopg.Connection[Any] | None = None
        deadline = time.monotonic() + wait_seconds()
        try:
            while True:
                try:
                    self._connection()
                    self._setup(create)
                    break
                except psycopg.OperationalError as exc:
                    # Not there yet, or gone while this looked at its tables: again.
                    if not _transient(exc) or time.monotonic() > deadline:
                        raise
                    self.close()
                    time.sleep(0.2)
        except psycopg.Error as exc:
            self.close()
            raise ExperienceError(f"cannot open the experience database: {_message(exc)}",
                                  Position(self.path, 1, 1)) from exc
        except BaseException:
            self.close()
            raise

    def _connection(self) -> psycopg.Connection[Any]:
        if self._conn is None or self._conn.closed or self._conn.broken:
            if self._conn is not None:
                self._conn.close()
            self._conn = psycopg.connect(self._url, autocommit=True, connect_timeout=10)
            # Acknowledged means on disk, whatever the server's default for commits.
            self._conn.execute("SET synchronous_commit = on")
        return self._conn

    def close(self) -> None:
        """Close the connection."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _setup(self, create: bool) -> None:
        conn = self._connection()
        made = False
        with conn.transaction():
            conn.execute("SELECT pg_advisory_xact_lock(%s)", (SETUP_LOCK,))
            version = self._version(conn)
            if version is None:
                if not create:
                    raise ExperienceError("no selfassess experience database there (no "
                                          "'observations' table); a command that records "
                                          "makes one", Position(self.path, 1, 1))
                for stmt in SCHEMA:
                    conn.execute(stmt)
                conn.execute("INSERT INTO meta VALUES ('schema_version', %s)",
                             (str(SCHEMA_VERSION),))
                made = True
        if made:
            common.notify(f"{self.path}: created a new experience database")
            return
        assert version is not None
        if version > SCHEMA_VERSION:
            raise ExperienceError(
                f"database schema version {version} is newer than this selfassess supports "
                f"(version {SCHEMA_VERSION}); upgrade selfassess", Position(self.path, 1, 1))
        if version < SCHEMA_VERSION:
            self._migrate()

    def _version(self, conn: psycopg.Connection[Any]) -> int | None:
        """The schema version, or None where there are no tables."""
        row = conn.execute("SELECT to_regclass('observations') IS NOT NULL, "
                           "to_regclass('meta') IS NOT NULL").fetchone()
        assert row is not None
        if not row[0]:
            return None
        got = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'"
                           ).fetchone() if row[1] else None
        if got is None or not str(got[0]).isdigit():
            raise ExperienceError("a PostgreSQL database with an 'observations' table that "
                                  "selfassess did not make (no schema version)",
                                  Position(self.path, 1, 1))
        return int(got[0])

    def _migrate(self) -> None:
        """A backup of every table in a schema of its own (committed first, and kept), then
        every step in one transaction: all done or, on an error, none. The session holds an
        advisory lock throughout, so two processes opening one old database migrate it
        once."""
        conn = self._connection()
        where = Position(self.path, 1, 1)
        conn.execute("SELECT pg_advisory_lock(%s)", (SETUP_LOCK,))
        try:
            now = self._version(conn)
            assert now is not None
            if now >= SCHEMA_VERSION:
                return
            backup = self._backup(conn, now)
            try:
                with conn.transaction():
                    cur = _Cursor(conn.cursor())
                    for step in range(now, SCHEMA_VERSION):
                        for stmt in MIGRATIONS[step]:
                            if isinstance(stmt, str):
                                cur.execute(stmt)
                            else:
                                stmt(self, cur)
                    conn.execute("UPDATE meta SET value = %s WHERE key = 'schema_version'",
                                 (str(SCHEMA_VERSION),))
            except (psycopg.Error, KeyError) as exc:
                raise ExperienceError(f"cannot migrate the database from schema version {now} "
                                      f"to {SCHEMA_VERSION} ({_message(exc)}); it is "
                                      f"unchanged, and the backup is schema {backup}",
                                      where) from exc
        finally:
            if not conn.broken:
                conn.execute("SELECT pg_advisory_unlock(%s)", (SETUP_LOCK,))
        common.notify(f"{self.path}: migrated the experience database from schema version "
                      f"{now} to {SCHEMA_VERSION}; the version-{now} tables are kept in "
                      f"schema {backup}")

    @staticmethod
    def _backup(conn: psycopg.Connection[Any], version: int) -> str:
        """Copy every table into a new schema ``selfassess_vN_backup`` (numbered when that
        is taken: never overwritten); returns its name."""
        names = {r[0] for r in conn.execute("SELECT nspname FROM pg_namespace")}
        name, k = f"selfassess_v{version}_backup", 1
        while name in names:
            k += 1
            name = f"selfassess_v{version}_backup_{k}"
        with conn.transaction():
            conn.execute(f"CREATE SCHEMA {name}")
            for table in TABLES:
                found = conn.execute("SELECT to_regclass(%s) IS NOT NULL", (table,)).fetchone()
                if found and found[0]:
                    conn.execute(f"CREATE TABLE {name}.{table} AS TABLE {table}")
        return name

    # --- the shared code's primitives ---------------------------------------------------

    def _again(self, fn: Callable[[Cursor], T], what: str, read_only: bool) -> T:
        """``fn`` in one transaction, run again where the server aborted it to break a
        deadlock, or the server could not be reached (for up to :func:`wait_seconds`)."""
        deadline = time.monotonic() + wait_seconds()
        pause = 0.05
        while True:
            try:
                conn = self._connection()
                with conn.transaction():
                    cur = conn.cursor()
                    if read_only:
                        cur.execute("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ READ ONLY")
                    return fn(_Cursor(cur))
            except errors.TransactionRollback:
                time.sleep(random.uniform(0, pause))  # a deadlock broken: this one again
            except psycopg.OperationalError as exc:
                if not _transient(exc) or time.monotonic() > deadline:
                    raise ExperienceError(f"cannot {what} the experience database: "
                                          f"{_message(exc)}", Position(self.path, 1, 1)) from exc
                self.close()  # the server went away: reconnect and run it again
                time.sleep(pause)
                pause = min(1.0, 2 * pause)
            except psycopg.Error as exc:
                raise ExperienceError(f"cannot {what} the experience database: "
                                      f"{_message(exc)}", Position(self.path, 1, 1)) from exc

    def _write(self, fn: Callable[[Cursor], T]) -> T:
        return self._again(fn, "write to", read_only=False)

    def _read(self, fn: Callable[[Cursor], T]) -> T:
        return self._again(fn, "read", read_only=True)

    def _insert(self, cur: Cursor, rows: Sequence[Row]) -> list[tuple[int, int]]:
        columns = ", ".join(COLUMNS)
        out: list[tuple[int, int]] = []
        if len(rows) <= 16:  # a robot's records: a statement each
            for i, row in enumerate(rows):
                got = cur.execute(f"INSERT INTO observations ({columns}) VALUES "
                                  f"({', '.join('?' * len(COLUMNS))}) ON CONFLICT (uid) "
                                  "DO NOTHING RETURNING id", row).fetchone()
                if got is not None:
                    out.append((int(got[0]), i))
            return out
        # An import's batch: copied into a temporary table, inserted by one statement in
        # the batch's order (a uid given twice: its first row).
        assert isinstance(cur, _Cursor)
        types = ", ".join(f"{c} DOUBLE PRECISION" if c == "duration" else f"{c} TEXT"
                          for c in COLUMNS)
        cur.execute(f"CREATE TEMP TABLE IF NOT EXISTS incoming (seq INTEGER, {types}) "
                    "ON COMMIT DELETE ROWS")
        cur.execute("TRUNCATE incoming")
        with cur.raw.copy(f"COPY incoming (seq, {columns}) FROM STDIN") as copy:
            for i, row in enumerate(rows):
                copy.write_row((i, *row))
        cur.execute(f"INSERT INTO observations ({columns}) SELECT {columns} FROM incoming "
                    "ORDER BY seq ON CONFLICT (uid) DO NOTHING RETURNING id, uid")
        new = {uid: int(rid) for rid, uid in cur.fetchall()}
        for i, row in enumerate(rows):
            rid = new.pop(row[0], None)
            if rid is not None:
                out.append((rid, i))
        return out

    def _may_compact(self, cur: Cursor, sig: int) -> bool:
        # One writer merges a signature's chunks at a time; the others leave it to it.
        got = cur.execute("SELECT pg_try_advisory_xact_lock(?, ?)",
                          (COMPACT_LOCK, sig % 2**31)).fetchone()
        return bool(got[0])
