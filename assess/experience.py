"""Experience: one observation per execution of a primitive action, kept in SQLite.

The store is the robot's memory: statistics are derived from it, never stored instead of it,
so a changed domain is re-read from the same data. Every record the store acknowledges is
committed (WAL journal, ``synchronous=FULL``) before ``add`` returns. JSON Lines is the
exchange format (``docs/experience.md``); an import takes the whole file or nothing.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import json
import math
import os
import re
import sqlite3
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from importlib import resources
from typing import Any

from selfassess.domains.errors import ExperienceError, Position, choices
from selfassess.domains.files import atomic
from selfassess.domains.identity import DomainTag, domain_tag
from selfassess.domains.model import Atom, Domain

SCHEMA_VERSION = 3
ENV_DB = "SELFASSESS_DB"
# A file descriptor to which the store writes the uid of every observation it has committed,
# a line each, once it is committed: the acknowledgement channel a supervising process reads.
ENV_ACK_FD = "SELFASSESS_ACK_FD"
_ATOM = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\((.*)\))?\s*$")
REQUIRED = ("action", "args", "before", "after", "duration")
OPTIONAL = ("time", "source", "path", "episode", "tag", "uid", "domain")
# The longest duration a record may give, in seconds: the bound of a companion prior's mean.
MAX_DURATION = 1e9


@dataclass(frozen=True)
class Observation:
    """One execution of one primitive action, as the robot saw it.

    ``before`` and ``after`` hold the atoms that were true (closed world: an atom not listed
    was false); the learner looks only at the atoms the action's conditions mention.
    ``domain`` is the domain it was recorded for (None: recorded before records kept it).
    """

    action: str
    args: tuple[str, ...]
    before: frozenset[Atom]
    after: frozenset[Atom]
    duration: float
    time: str | None = None
    source: str = "import"
    path: str = ""
    episode: str | None = None
    tag: str = "train"
    uid: str = field(default="", compare=False)
    domain: DomainTag | None = None

    def with_uid(self) -> Observation:
        """This observation with its content hash as ``uid`` if it has none."""
        return self if self.uid else replace(self, uid=content_uid(self))

    def to_json(self) -> dict[str, Any]:
        """The JSON Lines record of this observation (docs/experience.md); ``domain`` only
        where the record knows it."""
        out: dict[str, Any] = {
            "action": self.action,
            "args": list(self.args),
            "before": sorted(str(a) for a in self.before),
            "after": sorted(str(a) for a in self.after),
            "duration": self.duration,
            "time": self.time,
            "source": self.source,
            "path": self.path,
            "episode": self.episode,
            "tag": self.tag,
            "uid": self.with_uid().uid,
        }
        if self.domain is not None:
            out["domain"] = self.domain.to_json()
        return out


def content_uid(obs: Observation) -> str:
    """A hash of everything an observation says: the same record imported twice is one.
    The domain counts where the record has one (the same execution recorded for two domains
    is two records); a record without one hashes as it did before domains were kept."""
    fields: list[Any] = [obs.action, list(obs.args), sorted(map(str, obs.before)),
                         sorted(map(str, obs.after)), repr(obs.duration), obs.time, obs.source,
                         obs.path, obs.episode, obs.tag]
    if obs.domain is not None:
        fields.append([obs.domain.name, obs.domain.fingerprint])
    body = json.dumps(fields, separators=(",", ":"))
    return hashlib.sha256(body.encode()).hexdigest()[:32]


def stamped(obs: Observation, domain: DomainTag) -> Observation:
    """``obs`` as a record of ``domain``. A uid that was the hash of its content becomes the
    hash of its content with the domain, so the same record reaches the same uid whether it
    came with its domain or was given one; a uid assigned otherwise is kept."""
    derived = not obs.uid or obs.uid == content_uid(obs)
    return replace(obs, domain=domain, uid="" if derived else obs.uid).with_uid()


def now_iso() -> str:
    """The current time, UTC, ISO 8601."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def parse_atom(text: str) -> Atom:
    """Read ``pred(a, b)`` (paper notation) into an atom."""
    m = _ATOM.match(text)
    if not m:
        raise ValueError(f"cannot read atom '{text}'; write it as pred(arg, ...)")
    args = tuple(a.strip().lower() for a in m.group(2).split(",")) if m.group(2) else ()
    if any(not a for a in args):
        raise ValueError(f"empty argument in atom '{text}'")
    return Atom(m.group(1).lower(), args)


# --- validation -------------------------------------------------------------------------------

def observation_from_json(record: Any, domain: Domain | None, pos: Position) -> Observation:
    """Check one JSON record and build its observation; errors name the field."""
    def fail(msg: str) -> ExperienceError:
        return ExperienceError(msg, pos)

    if not isinstance(record, dict):
        raise fail("a record must be a JSON object")
    missing = [k for k in REQUIRED if k not in record]
    if missing:
        raise fail(f"missing field(s) {', '.join(missing)}; required: {', '.join(REQUIRED)}")
    unknown = [k for k in record if k not in REQUIRED + OPTIONAL]
    if unknown:
        raise fail(f"unknown field(s) {', '.join(unknown)}; valid: "
                   f"{', '.join(REQUIRED + OPTIONAL)}")
    action = record["action"]
    if not isinstance(action, str) or not action:
        raise fail(f"field 'action' must be a non-empty string, found {action!r}")
    args = record["args"]
    if not isinstance(args, list) or not all(isinstance(a, str) and a for a in args):
        raise fail(f"field 'args' must be a list of names, found {args!r}")
    duration = check_duration(record["duration"], fail)
    for key, value in record.items():
        if not _unicode(value):
            raise fail(f"field '{key}' holds text that is not Unicode (a lone surrogate, "
                       "such as \\ud800)")
    atoms: dict[str, frozenset[Atom]] = {}
    for key in ("before", "after"):
        value = record[key]
        if not isinstance(value, list) or not all(isinstance(a, str) for a in value):
            raise fail(f"field '{key}' must be a list of atoms such as \"at(robot, caddy)\"")
        try:
            atoms[key] = frozenset(parse_atom(a) for a in value)
        except ValueError as exc:
            raise fail(f"field '{key}': {exc}") from None
    for key in OPTIONAL:
        value = record.get(key)
        if key != "domain" and value is not None and not isinstance(value, str):
            raise fail(f"field '{key}' must be a string or null, found {value!r}")
    obs = Observation(action.lower(), tuple(a.lower() for a in args), atoms["before"],
                      atoms["after"], duration, record.get("time"),
                      record.get("source") or "import", record.get("path") or "",
                      record.get("episode"), record.get("tag") or "train",
                      record.get("uid") or "", _tag_of(record.get("domain"), fail))
    if domain is not None and (obs.domain is None or obs.domain.name == domain.name):
        # A record of another domain is that domain's to check; it is kept, not learned from.
        check_against_domain(obs, domain, pos)
    return obs.with_uid()


def check_duration(value: Any, fail: Callable[[str], ExperienceError]) -> float:
    """A record's ``duration``: a number of seconds in [0, :data:`MAX_DURATION`]. An integer
    is compared as it is, since one of 400 digits has no float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(f"field 'duration' must be a number of seconds, found {value!r}")
    if (isinstance(value, float) and not math.isfinite(value)) or value < 0:
        raise fail(f"field 'duration' must be finite and non-negative, found {value!r}")
    if value > MAX_DURATION:
        shown = f"{value:.6g}" if isinstance(value, float) or value < 10**20 else \
            f"an integer of {len(str(value))} digits"
        raise fail(f"field 'duration' must be at most {MAX_DURATION:g} seconds, found {shown}")
    return float(value)


def _unicode(value: Any) -> bool:
    """Whether every string in a JSON value can be written as UTF-8 (JSON's ``\\ud800``
    reads into a lone surrogate, which no database or file can hold)."""
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            return False
        return True
    if isinstance(value, list):
        return all(_unicode(v) for v in value)
    if isinstance(value, dict):
        return all(_unicode(k) and _unicode(v) for k, v in value.items())
    return True


def _tag_of(value: Any, fail: Callable[[str], ExperienceError]) -> DomainTag | None:
    """The record's ``domain`` field: null, or ``{"name": ..., "fingerprint": ...}``."""
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) != {"name", "fingerprint"} \
            or not all(isinstance(v, str) and v for v in value.values()):
        raise fail("field 'domain' must be null or an object with the strings 'name' and "
                   f"'fingerprint', found {value!r}")
    return DomainTag(value["name"].lower(), value["fingerprint"])


def check_against_domain(obs: Observation, domain: Domain, pos: Position | None) -> None:
    """An observation must name a primitive action of the domain, with its arity, and atoms
    of declared predicates with their arity."""
    act = domain.actions.get(obs.action)
    if act is None:
        raise ExperienceError(f"unknown action '{obs.action}'; actions of domain "
                              f"'{domain.name}': {choices(domain.actions)}", pos)
    if len(obs.args) != len(act.params):
        raise ExperienceError(f"arity mismatch: '{obs.action}' takes {len(act.params)} "
                              f"argument(s), the record gives {len(obs.args)}", pos)
    for atom in obs.before | obs.after:
        params = domain.predicates.get(atom.pred)
        if params is None:
            raise ExperienceError(f"unknown predicate '{atom.pred}' in atom '{atom}'; valid: "
                                  f"{choices(domain.predicates)}", pos)
        if len(params) != len(atom.args):
            raise ExperienceError(f"arity mismatch in atom '{atom}': '{atom.pred}' takes "
                                  f"{len(params)} argument(s)", pos)


def _open_text(path: str) -> Any:
    if path.endswith(".gz"):
        return gzip.open(path, "rt", encoding="utf-8")
    return open(path, encoding="utf-8")


def read_text(path: str, what: str) -> str:
    """The text of a file (``.gz`` too); an unreadable or non-UTF-8 file is an error at
    ``path:1:1``."""
    try:
        with _open_text(path) as f:
            return str(f.read())
    except (OSError, EOFError) as exc:
        raise ExperienceError(f"cannot read {what}: {exc}", Position(path, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise ExperienceError(f"{what} is not UTF-8 text", Position(path, 1, 1)) from exc


def json_lines(path: str, what: str) -> Iterator[tuple[Position, Any]]:
    """The records of a JSON Lines file (``.gz`` too) with their positions; blank lines are
    skipped, and a line that is not JSON is an error at its ``file:line:col``."""
    return parse_json_lines(read_text(path, what), path)


def parse_json_lines(text: str, name: str) -> Iterator[tuple[Position, Any]]:
    """The records of JSON Lines text read from ``name``, as :func:`json_lines` gives."""
    lines = text.split("\n")
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            last = i == len(lines) or (i == len(lines) - 1 and not lines[-1])
            hint = " (the last line is cut short: was the log truncated?)" if last else ""
            # json's messages end "... at" (the position, which the error gives itself).
            msg = re.sub(r"\s+(starting\s+)?at$", "", exc.msg)
            raise ExperienceError(f"not valid JSON: {msg}{hint}",
                                  Position(name, i, exc.colno)) from None
        except ValueError:  # Python's bound on the digits of an integer (4,300)
            raise ExperienceError(f"a number of more than {sys.get_int_max_str_digits():,} "
                                  "digits", Position(name, i, 1)) from None
        except RecursionError:
            raise ExperienceError("lists or objects nested too deep for a record",
                                  Position(name, i, 1)) from None
        yield Position(name, i, 1), record


def read_jsonl(path: str, domain: Domain | None) -> list[Observation]:
    """Read and check a whole JSON Lines file (``.gz`` too); the first bad line is an error."""
    return [observation_from_json(record, domain, pos)
            for pos, record in json_lines(path, "experience file")]


def write_jsonl(observations: Iterable[Observation], path: str | None) -> int:
    """Write observations as JSON Lines to ``path`` (atomically) or to standard output."""
    import sys

    n = 0
    if path is None:
        for obs in observations:
            sys.stdout.write(json.dumps(obs.to_json(), sort_keys=True) + "\n")
            n += 1
        return n
    with atomic(path, "the experience") as raw:
        # mtime=0: the same observations give the same bytes, so shipped data is checkable.
        sink: Any = gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) \
            if path.endswith(".gz") else raw
        for obs in observations:
            sink.write((json.dumps(obs.to_json(), sort_keys=True) + "\n").encode())
            n += 1
        if sink is not raw:
            sink.close()
    return n


# --- the SQLite store -------------------------------------------------------------------------

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS observations (
    id INTEGER PRIMARY KEY,
    uid TEXT NOT NULL UNIQUE,
    action TEXT NOT NULL,
    args TEXT NOT NULL,
    before TEXT NOT NULL,
    after TEXT NOT NULL,
    duration REAL NOT NULL CHECK (duration >= 0),
    time TEXT,
    source TEXT NOT NULL,
    path TEXT NOT NULL,
    episode TEXT,
    tag TEXT NOT NULL,
    domain TEXT,
    fingerprint TEXT
);
CREATE INDEX IF NOT EXISTS observations_action ON observations (action);
CREATE INDEX IF NOT EXISTS observations_episode ON observations (episode);
CREATE INDEX IF NOT EXISTS observations_tag ON observations (tag);
CREATE INDEX IF NOT EXISTS observations_domain ON observations (domain, fingerprint);
"""

# The statements that take a database from version k to k + 1, in order. Every version a
# selfassess ever wrote has its step here, so any older database can be brought forward.
MIGRATIONS: dict[int, tuple[str, ...]] = {
    # 2: assessments read one tag (train) of the experience: index it.
    1: ("CREATE INDEX IF NOT EXISTS observations_tag ON observations (tag)",),
    # 3: every record knows the domain it was recorded for (NULL: recorded before this).
    2: ("ALTER TABLE observations ADD COLUMN domain TEXT",
        "ALTER TABLE observations ADD COLUMN fingerprint TEXT",
        "CREATE INDEX IF NOT EXISTS observations_domain ON observations (domain, fingerprint)"),
}


def _say_nothing(message: str) -> None:
    """The default for :data:`notify`."""


# Where the store says what it did on the user's behalf (a migration); the CLI prints it.
notify: Callable[[str], None] = _say_nothing


def default_db_path() -> str:
    """Where the robot's experience lives when no ``--db`` is given: ``$SELFASSESS_DB``,
    else the user data directory."""
    env = os.environ.get(ENV_DB)
    if env:
        return env
    import platformdirs

    return os.path.join(platformdirs.user_data_dir("selfassess"), "experience.db")


class ExperienceStore:
    """An experience database file. Use as a context manager, or call :meth:`close`.

    ``domain``: the domain this store records for; :meth:`add` and :meth:`add_many` give it
    to every observation that does not name one itself. ``create``: make the file when it
    does not exist (and say so through :data:`notify`), else an error.
    """

    def __init__(self, path: str, *, create: bool = True,
                 domain: DomainTag | None = None) -> None:
        self.path = path
        self.domain = domain
        ack = os.environ.get(ENV_ACK_FD, "")
        self._ack_fd: int | None = int(ack) if ack.isdigit() else None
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
            notify(f"{path}: created a new experience database")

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
                    db.execute(stmt)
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
        notify(f"{self.path}: migrated the experience database from schema version {now} "
               f"to {SCHEMA_VERSION}; the version-{now} database is kept as {backup}")

    def _abandon(self, part: str) -> None:
        """Roll back a migration and close; remove its partial backup."""
        db = self._db
        if db.in_transaction:
            db.execute("ROLLBACK")
        db.close()
        if part and os.path.exists(part):
            os.unlink(part)

    def __enter__(self) -> ExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the database."""
        self._db.close()

    def add(self, obs: Observation) -> bool:
        """Store one observation and commit it; False when it was already stored."""
        inserted, _ = self.add_many([obs])
        return inserted == 1

    def add_many(self, observations: Iterable[Observation]) -> tuple[int, int]:
        """Store observations in one transaction: all of them or, on an error, none.

        Returns (inserted, already present).
        """
        rows = [_row(self._stamped(o).with_uid()) for o in observations]
        try:
            self._db.execute("BEGIN IMMEDIATE")
            before = self._db.total_changes
            self._db.executemany(
                "INSERT OR IGNORE INTO observations (uid, action, args, before, after, "
                "duration, time, source, path, episode, tag, domain, fingerprint) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)", rows)
            inserted = self._db.total_changes - before
            self._db.execute("COMMIT")
        except sqlite3.Error as exc:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")
            raise ExperienceError(f"cannot write to the experience database: {exc}",
                                  Position(self.path, 1, 1)) from exc
        if self._ack_fd is not None and rows:
            data = "".join(f"{r[0]}\n" for r in rows).encode()
            try:
                while data:
                    data = data[os.write(self._ack_fd, data):]
            except OSError:
                # The records are committed whoever listens; a reader gone stops the acks,
                # not the recording.
                self._ack_fd = None
        return inserted, len(rows) - inserted

    def _stamped(self, obs: Observation) -> Observation:
        return stamped(obs, self.domain) if obs.domain is None and self.domain else obs

    def observations(self, *, tag: str | None = None,
                     domain: DomainTag | None = None) -> list[Observation]:
        """Every observation, oldest first; only those with ``tag`` when given, and only
        those of ``domain`` and those recorded before records kept their domain when
        given (the caller decides whether those older ones fit)."""
        return list(self.iter_observations(tag=tag, domain=domain))

    def iter_observations(self, *, tag: str | None = None,
                          domain: DomainTag | None = None) -> Iterator[Observation]:
        """Observations one by one, oldest first (see :meth:`observations`)."""
        sql = ("SELECT id, uid, action, args, before, after, duration, time, source, path, "
               "episode, tag, domain, fingerprint FROM observations")
        where: list[str] = []
        params: tuple[str, ...] = ()
        if tag is not None:
            where.append("tag = ?")
            params += (tag,)
        if domain is not None:
            where.append("((domain = ? AND fingerprint = ?) OR domain IS NULL)")
            params += (domain.name, domain.fingerprint)
        if where:
            sql += " WHERE " + " AND ".join(where)
        try:
            for row in self._db.execute(sql + " ORDER BY id", params):
                yield _obs(row, self.path)
        except sqlite3.DatabaseError as exc:
            raise ExperienceError(f"cannot read the experience database: {exc}",
                                  Position(self.path, 1, 1)) from exc

    def count(self) -> int:
        """How many observations are stored."""
        return int(self._db.execute("SELECT COUNT(*) FROM observations").fetchone()[0])

    def domains(self, *, tag: str | None = None) -> dict[DomainTag | None, int]:
        """How many observations each domain has (None: recorded before records kept
        their domain); only those with ``tag`` when given."""
        sql = "SELECT domain, fingerprint, COUNT(*) FROM observations"
        params: tuple[str, ...] = ()
        if tag is not None:
            sql += " WHERE tag = ?"
            params = (tag,)
        rows = self._db.execute(sql + " GROUP BY domain, fingerprint", params).fetchall()
        return {(DomainTag(d, f) if d is not None else None): int(n) for d, f, n in rows}

    def has_episode(self, episode: str) -> bool:
        """Whether any observation of ``episode`` is stored (one indexed look-up)."""
        row = self._db.execute("SELECT 1 FROM observations WHERE episode = ? LIMIT 1",
                               (episode,)).fetchone()
        return row is not None

    def episodes(self) -> set[str]:
        """The episode identifiers present, for resuming long runs."""
        rows = self._db.execute("SELECT DISTINCT episode FROM observations "
                                "WHERE episode IS NOT NULL")
        return {r[0] for r in rows}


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


def _row(o: Observation) -> tuple[Any, ...]:
    return (o.uid, o.action, json.dumps(list(o.args)),
            json.dumps(sorted(map(str, o.before))), json.dumps(sorted(map(str, o.after))),
            o.duration, o.time, o.source, o.path, o.episode, o.tag,
            o.domain.name if o.domain else None, o.domain.fingerprint if o.domain else None)


def _obs(row: tuple[Any, ...], db_path: str) -> Observation:
    """The observation of one database row; a row that no selfassess wrote (edited by hand,
    damaged) is refused, naming its id and field, rather than half-read."""
    rid, uid, action, args, before, after, duration, time, source, path, episode, tag, dom, \
        fp = row
    try:
        names = _json_list(args, "args")
        atoms = {k: _atoms(v, k) for k, v in (("before", before), ("after", after))}
        if isinstance(duration, str | bytes) or not math.isfinite(float(duration)) \
                or float(duration) < 0:
            raise ValueError(f"field 'duration' is not a number of seconds ({duration!r})")
    except (ValueError, TypeError) as exc:
        raise ExperienceError(f"row {rid} of the observations table (uid {uid!r}) is corrupt: "
                              f"{exc}; repair or delete that row (docs/experience.md)",
                              Position(db_path, 1, 1)) from None
    return Observation(action, tuple(names), atoms["before"], atoms["after"],
                       float(duration), time, source, path, episode, tag, uid,
                       DomainTag(dom, fp) if dom is not None else None)


def _atoms(text: Any, field: str) -> frozenset[Atom]:
    """A row's ``before`` or ``after``: a JSON list of atoms."""
    try:
        return frozenset(parse_atom(a) for a in _json_list(text, field))
    except ValueError as exc:
        message = str(exc)
        raise ValueError(message if message.startswith("field") else
                         f"field '{field}': {message}") from None


def _json_list(text: Any, field: str) -> list[str]:
    """A row's JSON list of strings (``args``, ``before``, ``after``)."""
    try:
        value = json.loads(text)
    except (json.JSONDecodeError, TypeError):
        raise ValueError(f"field '{field}' is not JSON ({text!r})") from None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"field '{field}' is not a JSON list of strings ({text!r})")
    return value


# --- where assessments take their experience from ---------------------------------------------

DEFAULT_DATA = "arena_experience.jsonl.gz"
DEFAULT_PROVENANCE = "arena_experience.json"


@dataclass(frozen=True)
class Experience:
    """The observations an assessment learns from, and a line saying where they came from.

    ``domain`` is the domain they were selected for (None: no selection); ``elsewhere``
    counts what the source holds for other domains, which is kept but not learned from.
    """

    observations: tuple[Observation, ...]
    description: str
    provenance: dict[str, Any] | None = None
    domain: DomainTag | None = None
    elsewhere: tuple[tuple[str, int], ...] = ()
    # A digest of exactly these observations where one is known without reading them all
    # (shipped experience: its file's): what a learned model of them is cached under.
    digest: str | None = None


# Experience shipped with selfassess, by the name ``--db`` takes. The default is the training
# in the Drake arena (python -m selfassess.drake_arena.trained); ``arena`` names it too. The
# stand-in model's training (python -m selfassess.assess.standin_data) is there for tests and
# for what the arena cannot execute, and is used only when asked for by name.
EMBEDDED = {"default": ("arena_experience", "embedded default"),
            "arena": ("arena_experience", "embedded arena training"),
            "standin": ("standin_experience", "embedded stand-in experience")}


def write_experience(observations: Sequence[Observation], out_dir: str, stem: str,
                     provenance: dict[str, Any]) -> dict[str, Any]:
    """Write shipped experience: ``stem.jsonl.gz`` and its provenance ``stem.json``, which
    gains the data's SHA-256. Returns the provenance."""
    data_path = os.path.join(out_dir, f"{stem}.jsonl.gz")
    write_jsonl(observations, data_path)
    with open(data_path, "rb") as f:
        provenance["sha256"] = hashlib.sha256(f.read()).hexdigest()
    with open(os.path.join(out_dir, f"{stem}.json"), "w", encoding="utf-8") as f:
        json.dump(provenance, f, indent=2)
        f.write("\n")
    return provenance


def embedded(name: str = "default", domain: Domain | None = None) -> Experience:
    """An experience shipped with selfassess (see ``EMBEDDED``), with its provenance; for
    ``domain``, nothing unless it is the domain the experience was recorded for."""
    stem, what = EMBEDDED[name]
    data = resources.files("selfassess.assess") / "data"
    prov = json.loads((data / f"{stem}.json").read_text(encoding="utf-8"))
    recorded = _tag_of(prov.get("domain"), ExperienceError)
    label = f"{what}: {prov['label']}"
    if domain is not None:
        mine = domain_tag(domain)
        if recorded != mine:
            n = int(prov.get("observations", 0))
            return Experience((), f"{what}: nothing of domain {mine} (it holds {n} "
                              f"observations of domain {recorded}, not used)", prov, mine,
                              ((str(recorded), n),))
    with resources.as_file(data / f"{stem}.jsonl.gz") as path:
        obs, digest = _shipped(str(path), recorded)
    return Experience(obs, label, prov, recorded, digest=digest)


def _shipped(path: str, recorded: DomainTag | None) -> tuple[tuple[Observation, ...], str]:
    """The records of shipped experience, stamped with the domain they were recorded for;
    kept in the cache (:mod:`selfassess.domains.cache`) under the file's content, as
    reading and checking its thousands of lines takes most of a second. Returns them and
    the key, a digest of them."""
    from selfassess.domains import cache

    with open(path, "rb") as f:
        data = f.read()
    k = cache.key("experience", cache.code_digest("selfassess.assess.experience",
                                                  "selfassess.domains"), data, recorded)
    hit = cache.load("experience", k)
    if isinstance(hit, tuple):
        return hit, k
    obs = read_jsonl(path, None)
    if recorded is not None:
        obs = [stamped(o, recorded) for o in obs]
    # Equal atoms and states made one object each: pickle then writes (and reads back) each
    # once, not once a record.
    atoms: dict[Atom, Atom] = {}
    states: dict[frozenset[Atom], frozenset[Atom]] = {}

    def shared(state: frozenset[Atom]) -> frozenset[Atom]:
        return states.setdefault(state, frozenset(atoms.setdefault(a, a) for a in state))

    out = tuple(replace(o, before=shared(o.before), after=shared(o.after)) for o in obs)
    cache.store("experience", k, out)
    return out, k


def embedded_default() -> Experience:
    """The experience shipped with selfassess as its default, with its provenance."""
    return embedded("default")


def load_experience(db: str | None, domain: Domain | None = None, *,
                    tag: str | None = "train") -> Experience:
    """The experience of ``db`` for ``domain``: its observations recorded for that domain,
    and those recorded before records kept their domain that name its actions and
    predicates. With no ``db``: ``$SELFASSESS_DB``, else the user data directory's database
    if it exists, else the embedded default. A database that was named but does not exist
    is an error (a typo must not silently assess from other data)."""
    if db in EMBEDDED:
        return embedded(db, domain)
    env = os.environ.get(ENV_DB)
    path = db or default_db_path()
    if db is None and not env and not os.path.exists(path):
        return embedded("default", domain)
    if not os.path.exists(path):
        named = f"${ENV_DB} names '{path}'" if db is None else f"no experience database at " \
            f"'{path}'"
        raise ExperienceError(f"{named}, which does not exist" if db is None else named,
                              Position(path, 1, 1))
    mine = domain_tag(domain) if domain is not None else None
    with ExperienceStore(path, create=False) as store:
        found = store.observations(tag=tag, domain=mine)
        counts = store.domains(tag=tag) if mine is not None else {}
    obs, legacy = _fitting(found, domain)
    what = f"database {path}" + (f", tag '{tag}'" if tag else "")
    elsewhere = tuple(sorted((str(d) if d else "unknown", n) for d, n in counts.items()
                             if d != mine and d is not None))
    skipped = counts.get(None, 0) - legacy
    if skipped:
        elsewhere += (("no domain recorded, not this domain's actions", skipped),)
    return Experience(tuple(obs), f"{what} ({_held(len(obs), mine, legacy, elsewhere)})",
                      None, mine, elsewhere)


def _fitting(found: list[Observation], domain: Domain | None
             ) -> tuple[list[Observation], int]:
    """The observations that fit ``domain``: its own, and those without a domain whose
    action, arity and predicates are the domain's. Returns them and how many had none."""
    if domain is None:
        return found, 0
    out: list[Observation] = []
    legacy = 0
    for o in found:
        if o.domain is None:
            try:
                check_against_domain(o, domain, None)
            except ExperienceError:
                continue
            legacy += 1
        out.append(o)
    return out, legacy


def _held(n: int, mine: DomainTag | None, legacy: int,
          elsewhere: tuple[tuple[str, int], ...]) -> str:
    """``4643 observations of domain fetchit (…)``, and what else the store holds."""
    text = f"{n} observations" + (f" of domain {mine}" if mine else "")
    if legacy:
        text += f", {legacy} of them recorded before records kept their domain"
    if elsewhere:
        text += "; not used: " + ", ".join(f"{k} observations of domain {d}" if not
                                             d.startswith("no domain") else f"{k} with {d}"
                                             for d, k in elsewhere)
    return text
