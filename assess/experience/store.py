"""The experience store: one interface, two databases.

:class:`Store` is what every command records into and learns from; it has two
implementations, :class:`~selfassess.assess.experience.sqlite.ExperienceStore` (SQLite, one
file: the embedded default) and :class:`~selfassess.assess.experience.postgres.PostgresStore`
(a PostgreSQL server a fleet shares), and
:func:`~selfassess.assess.experience.databases.open_store` picks one by the name ``--db``
gives (``postgresql://...`` or a file). Both hold the same records under the same content
uids, commit each write before acknowledging it, import all or nothing, and keep, in the
same transaction as every record, the learner's sufficient statistics
(:mod:`selfassess.assess.experience.statistics`): per signature, the records' ids and
durations, in chunks of packed numbers (table ``durations``), so that an assessment reads a
few thousand rows instead of every record. ``experience summary --verify`` recounts them
from the records."""

from __future__ import annotations

import itertools
import json
import marshal
import os
import tempfile
from abc import ABC, abstractmethod
from array import array
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np

from selfassess.assess.experience.observation import (
    ENV_ACK_FD,
    Observation,
    check_duration,
    stamped,
)
from selfassess.assess.experience.rows import (
    BATCH,
    COLUMNS,
    MERGE_AT,
    SIG_COLUMNS,
    SMALL,
    Cursor,
    Row,
    SigKey,
    T,
    _atoms,
    _json_list,
    _pack,
    _unpack,
    is_url,
    key_of,
    observation_of,
    redact,
    row_of,
    signature_key,
)
from selfassess.assess.experience.statistics import Signature, Statistics
from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag


@dataclass(frozen=True)
class Verification:
    """The statistics against a recount of the records: equal, or what differs."""

    records: int
    signatures: int
    differences: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Whether the statistics equal the recount."""
        return not self.differences


Groups: TypeAlias = "dict[SigKey, tuple[array[int], array[float]]]"


def _checked(obs: Observation) -> Observation:
    """``obs``, if a store may keep it: its duration as an import checks a record's (a
    database may refuse a negative one by its own constraint, quietly, or keep a NaN), so
    that nothing is acknowledged that was not stored."""
    def fail(msg: str) -> ExperienceError:
        return ExperienceError(f"{obs.action}({', '.join(obs.args)}): {msg}")

    check_duration(obs.duration, fail)
    return obs


def stamp(obs: Observation, domain: DomainTag | None) -> Observation:
    """``obs`` as recorded for ``domain`` where it names none, with its uid."""
    return (stamped(obs, domain) if obs.domain is None and domain else obs).with_uid()


class Spool:
    """The rows of an import, read and checked, in a temporary file (marshal, a batch at a
    time); ``total`` is how many."""

    def __init__(self, folder: str | None = None) -> None:
        self._file = tempfile.TemporaryFile(prefix="selfassess-import-",  # noqa: SIM115
                                            dir=folder)
        self.total = 0

    def write(self, rows: list[Row]) -> None:
        """Add a batch of rows."""
        data = marshal.dumps(rows)
        self._file.write(len(data).to_bytes(8, "little") + data)
        self.total += len(rows)

    def batches(self) -> Iterator[list[Row]]:
        """The batches, from the first."""
        self._file.seek(0)
        while head := self._file.read(8):
            # One read a batch (marshal.load of a file reads it in many small ones).
            yield marshal.loads(self._file.read(int.from_bytes(head, "little")))

    def __enter__(self) -> Spool:
        return self

    def __exit__(self, *exc: object) -> None:
        self._file.close()


def spool_records(observations: Iterable[Observation], domain: DomainTag | None,
                  db: str) -> Spool:
    """Read (and so check, where ``observations`` checks them) every record of an import
    into a :class:`Spool`, as recorded for ``domain``, to be imported into ``db``: an error
    stops it before anything is written to a store."""
    return spool_rows((row_of(stamp(o, domain)) for o in observations), db)


def spool_rows(rows: Iterable[Row], db: str) -> Spool:
    """Read every row of an import into a :class:`Spool` (:func:`spool_records`); an error
    of ``rows`` stops it. A file's spool is beside it (on the disk that must take the
    records anyway), a server's in the temporary directory."""
    where = redact(db)
    try:
        folder = None if is_url(db) else os.path.dirname(os.path.abspath(db))
        spool = Spool(folder if folder and os.path.isdir(folder) else None)
    except OSError as exc:
        raise ExperienceError(f"cannot write to the experience database: cannot spool the "
                              f"import ({exc})", Position(where, 1, 1)) from exc
    try:
        for batch in _batched(rows, BATCH):
            spool.write(batch)
    except OSError as exc:
        spool.__exit__()
        raise ExperienceError(f"cannot write to the experience database: cannot spool the "
                              f"import ({exc})", Position(where, 1, 1)) from exc
    except BaseException:
        spool.__exit__()
        raise
    return spool


def _groups() -> Groups:
    return defaultdict(lambda: (array("q"), array("d")))


class Store(ABC):
    """An experience store (see the module's text). Use as a context manager, or call
    :meth:`close`.

    ``path`` is what messages name (a file, or a URL without its password); ``domain`` the
    domain this store records for: :meth:`add` and :meth:`add_many` give it to every
    observation that does not name one itself.
    """

    path: str
    domain: DomainTag | None

    def __init__(self, path: str, domain: DomainTag | None) -> None:
        self.path = path
        self.domain = domain
        ack = os.environ.get(ENV_ACK_FD, "")
        self._ack_fd: int | None = int(ack) if ack.isdigit() else None
        self._sigs: dict[SigKey, int] = {}  # signature ids committed: they never change
        self._pending: dict[SigKey, int] = {}  # made by the transaction under way

    # --- what each database does its own way ---------------------------------------------

    @abstractmethod
    def _write(self, fn: Callable[[Cursor], T]) -> T:
        """``fn`` in one write transaction, committed before this returns (run again from
        the start where the database asks for it); errors as ExperienceError."""

    @abstractmethod
    def _insert(self, cur: Cursor, rows: Sequence[Row]) -> list[tuple[int, int]]:
        """Insert the rows whose uid is not stored yet (the first of a uid given twice);
        returns (id, index in ``rows``) of each row inserted."""

    @abstractmethod
    def _read(self, fn: Callable[[Cursor], T]) -> T:
        """``fn`` on one consistent snapshot of the database; errors as ExperienceError."""

    def _may_compact(self, cur: Cursor, sig: int) -> bool:
        """Whether this transaction may merge signature ``sig``'s small chunks now."""
        return True

    @abstractmethod
    def close(self) -> None:
        """Close the database."""

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writing -----------------------------------------------------------------------------

    def add(self, obs: Observation) -> bool:
        """Store one observation and commit it; False when it was already stored."""
        inserted, _ = self.add_many([obs])
        return inserted == 1

    def add_many(self, observations: Iterable[Observation]) -> tuple[int, int]:
        """Store observations in one transaction: all of them or, on an error, none.

        Returns (inserted, already present).
        """
        rows = [row_of(stamp(_checked(o), self.domain)) for o in observations]

        def write(cur: Cursor) -> int:
            groups = _groups()
            self._pending = {}
            new = self._insert(cur, rows)
            for rid, i in new:
                ids, secs = groups[key_of(rows[i])]
                ids.append(rid)
                secs.append(rows[i][5])
            self._append(cur, groups)
            return len(new)

        inserted = self._commit(write) if rows else 0
        self._ack(r[0] for r in rows)
        return inserted, len(rows) - inserted

    def import_spool(self, spool: Spool) -> tuple[int, int]:
        """Store every record of a spooled import in one transaction, or none: the records
        were read and checked into ``spool`` before (:func:`spool_records`), so the
        transaction holds the database only for the writing, and memory stays a batch's
        whatever the import's size.

        Returns (inserted, already present).
        """
        def write(cur: Cursor) -> int:
            groups = _groups()
            self._pending = {}
            inserted = 0
            for rows in spool.batches():
                for rid, i in self._insert(cur, rows):
                    ids, secs = groups[key_of(rows[i])]
                    ids.append(rid)
                    secs.append(rows[i][5])
                    inserted += 1
            self._append(cur, groups)
            return inserted

        inserted = self._commit(write) if spool.total else 0
        for rows in spool.batches():
            self._ack(r[0] for r in rows)
        return inserted, spool.total - inserted

    def import_records(self, observations: Iterable[Observation]) -> tuple[int, int]:
        """:meth:`import_spool` of ``observations`` spooled with this store's domain."""
        with spool_records(observations, self.domain, self.path) as spool:
            return self.import_spool(spool)

    def _commit(self, write: Callable[[Cursor], int]) -> int:
        try:
            out = self._write(write)
        finally:
            pending, self._pending = self._pending, {}
        self._sigs.update(pending)  # only once committed: a rolled-back id is no one's
        return out

    def _ack(self, uids: Iterable[str]) -> None:
        """Write the uids of committed records to the acknowledgement channel."""
        if self._ack_fd is None:
            return
        data = "".join(f"{u}\n" for u in uids).encode()
        try:
            while data:
                data = data[os.write(self._ack_fd, data):]
        except OSError:
            # The records are committed whoever listens; a reader gone stops the acks,
            # not the recording.
            self._ack_fd = None

    def _signature_ids(self, cur: Cursor, keys: Iterable[SigKey]) -> dict[SigKey, int]:
        """The ids of signatures, made where new (in a fixed order, so that two writers
        making the same new ones never wait on each other in a circle)."""
        out: dict[SigKey, int] = {}
        for key in sorted(keys):
            sig = self._sigs.get(key) or self._pending.get(key)
            if sig is None:
                digest = signature_key(key)
                row = cur.execute("SELECT id FROM signatures WHERE key = ?",
                                  (digest,)).fetchone()
                if row is None:
                    cur.execute(f"INSERT INTO signatures (key, {', '.join(SIG_COLUMNS)}) "
                                "VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT DO NOTHING",
                                (digest, *key))
                    row = cur.execute("SELECT id FROM signatures WHERE key = ?",
                                      (digest,)).fetchone()
                sig = self._pending[key] = int(row[0])
            out[key] = sig
        return out

    def _append(self, cur: Cursor, groups: Groups) -> None:
        """Add the new records' ids and durations to their signatures' statistics."""
        ids_of = self._signature_ids(cur, groups)
        for key in sorted(groups):
            ids, secs = groups[key]
            sig = ids_of[key]
            cur.execute("INSERT INTO durations (sig, n, ids, seconds) VALUES (?, ?, ?, ?)",
                        (sig, len(ids), _pack(ids, "<i8"), _pack(secs, "<f8")))
            if len(ids) < SMALL:
                self._compact(cur, sig)

    def _compact(self, cur: Cursor, sig: int) -> None:
        (small,) = cur.execute("SELECT COUNT(*) FROM durations WHERE sig = ? AND n < ?",
                               (sig, SMALL)).fetchone()
        if small < MERGE_AT or not self._may_compact(cur, sig):
            return
        # Exactly the chunks this statement deleted are merged (another writer's merge of
        # the same chunks leaves this one none to delete).
        parts = cur.execute("DELETE FROM durations WHERE sig = ? AND n < ? "
                            "RETURNING ids, seconds", (sig, SMALL)).fetchall()
        ids = np.concatenate([_unpack(p[0], "<i8") for p in parts])
        secs = np.concatenate([_unpack(p[1], "<f8") for p in parts])
        order = np.argsort(ids, kind="stable")
        cur.execute("INSERT INTO durations (sig, n, ids, seconds) VALUES (?, ?, ?, ?)",
                    (sig, len(ids), _pack(ids[order], "<i8"), _pack(secs[order], "<f8")))

    def _rebuild(self, cur: Cursor) -> None:
        """Count every stored record into the statistics anew (a migration to version 4)."""
        cur.execute("DELETE FROM durations")
        cur.execute("DELETE FROM signatures")
        groups = _groups()
        cur.execute(f"SELECT id, {', '.join(COLUMNS)} FROM observations ORDER BY id")
        while rows := cur.fetchmany(BATCH):
            for row in rows:
                ids, secs = groups[key_of(row[1:])]
                ids.append(int(row[0]))
                secs.append(float(row[6]))
        self._pending = {}
        self._append(cur, groups)

    # --- reading -------------------------------------------------------------------------

    def observations(self, *, tag: str | None = None,
                     domain: DomainTag | None = None) -> list[Observation]:
        """Every observation, oldest first; only those with ``tag`` when given, and only
        those of ``domain`` and those recorded before records kept their domain when
        given (the caller decides whether those older ones fit)."""
        return list(self.iter_observations(tag=tag, domain=domain))

    def iter_observations(self, *, tag: str | None = None,
                          domain: DomainTag | None = None) -> Iterator[Observation]:
        """Observations, oldest first (see :meth:`observations`), read in batches."""
        where, params = _selection(tag, domain, "")
        sql = f"SELECT id, {', '.join(COLUMNS)} FROM observations{where} ORDER BY id"

        def read(cur: Cursor) -> list[Observation]:
            cur.execute(sql, params)
            out: list[Observation] = []
            while rows := cur.fetchmany(BATCH):
                out.extend(observation_of(tuple(r), self.path) for r in rows)
            return out

        yield from self._read(read)

    def statistics(self, *, tag: str | None = None,
                   domain: DomainTag | None = None) -> Statistics:
        """The sufficient statistics of the records :meth:`observations` would give."""
        where, params = _selection(tag, domain, "s.")
        sql = ("SELECT s.id, s.domain, s.fingerprint, s.action, s.args, s.before, s.after, "
               f"d.ids, d.seconds FROM signatures s JOIN durations d ON d.sig = s.id{where}")
        rows = self._read(lambda cur: cur.execute(sql, params).fetchall())
        parts: dict[int, list[tuple[bytes, bytes]]] = defaultdict(list)
        heads: dict[int, tuple[Any, ...]] = {}
        for sig, dom, fp, action, args, before, after, ids, secs in rows:
            heads[sig] = (dom, fp, action, args, before, after)
            parts[sig].append((ids, secs))
        out = []
        for sig, (dom, fp, action, args, before, after) in heads.items():
            ids = np.concatenate([_unpack(p[0], "<i8") for p in parts[sig]])
            secs = np.concatenate([_unpack(p[1], "<f8") for p in parts[sig]])
            try:
                sg = Signature(action, tuple(_json_list(args, "args")), _atoms(before, "before"),
                               _atoms(after, "after"), DomainTag(dom, fp) if dom else None,
                               len(ids))
            except ValueError as exc:
                raise ExperienceError(f"row {sig} of the signatures table is corrupt: {exc}; "
                                      "rebuild the statistics (docs/guides/experience.md)",
                                      Position(self.path, 1, 1)) from None
            out.append((sg, ids, secs))
        return Statistics.assemble(out)

    def count(self) -> int:
        """How many observations are stored."""
        return int(self._read(
            lambda cur: cur.execute("SELECT COUNT(*) FROM observations").fetchone()[0]))

    def domains(self, *, tag: str | None = None) -> dict[DomainTag | None, int]:
        """How many observations each domain has (None: recorded before records kept
        their domain); only those with ``tag`` when given."""
        where, params = _selection(tag, None, "s.")
        sql = ("SELECT s.domain, s.fingerprint, SUM(d.n) FROM signatures s JOIN durations d "
               f"ON d.sig = s.id{where} GROUP BY s.domain, s.fingerprint")
        rows = self._read(lambda cur: cur.execute(sql, params).fetchall())
        return {(DomainTag(d, f) if d else None): int(n) for d, f, n in rows}

    def sources(self, *, tag: str | None = None,
                domain: DomainTag | None = None) -> dict[str, int]:
        """How many of the observations :meth:`observations` would give came from each
        source, first seen first."""
        where, params = _selection(tag, domain, "")
        sql = (f"SELECT source, COUNT(*) FROM observations{where} GROUP BY source "
               "ORDER BY MIN(id)")
        rows = self._read(lambda cur: cur.execute(sql, params).fetchall())
        return {str(s): int(n) for s, n in rows}

    def has_episode(self, episode: str) -> bool:
        """Whether any observation of ``episode`` is stored (one indexed look-up)."""
        return self._read(lambda cur: cur.execute(
            "SELECT 1 FROM observations WHERE episode = ? LIMIT 1", (episode,)
        ).fetchone()) is not None

    def episodes(self) -> set[str]:
        """The episode identifiers present, for resuming long runs."""
        rows = self._read(lambda cur: cur.execute(
            "SELECT DISTINCT episode FROM observations WHERE episode IS NOT NULL").fetchall())
        return {r[0] for r in rows}

    def verify(self) -> Verification:
        """Recount the statistics from the records, on one snapshot, and compare: every
        signature's count, and its records' ids and durations, exactly."""
        def read(cur: Cursor) -> Verification:
            counted = _groups()
            cur.execute(f"SELECT id, {', '.join(COLUMNS)} FROM observations ORDER BY id")
            records = 0
            while rows := cur.fetchmany(BATCH):
                for row in rows:
                    ids, secs = counted[key_of(row[1:])]
                    ids.append(int(row[0]))
                    secs.append(float(row[6]))
                    records += 1
            kept: dict[SigKey, list[tuple[bytes, bytes]]] = defaultdict(list)
            cur.execute(f"SELECT {', '.join('s.' + c for c in SIG_COLUMNS)}, d.ids, d.seconds "
                        "FROM signatures s JOIN durations d ON d.sig = s.id")
            for row in cur.fetchall():
                kept[tuple(row[:7])].append((row[7], row[8]))
            return Verification(records, len(counted), tuple(_differences(counted, kept)))

        return self._read(read)


def rebuild_statistics(store: Store, cur: Cursor) -> None:
    """The migration step that counts the stored records into the statistics (version
    4)."""
    store._rebuild(cur)


def _differences(counted: Groups, kept: dict[SigKey, list[tuple[bytes, bytes]]]
                 ) -> Iterator[str]:
    """What differs between recounted and kept statistics, a line each."""
    for key in sorted(set(counted) | set(kept)):
        name = f"{key[3]}({', '.join(json.loads(key[4]))}) tag '{key[0]}'"
        ids, secs = counted.get(key, (array("q"), array("d")))
        parts = kept.get(key, [])
        got_ids = np.concatenate([_unpack(p[0], "<i8") for p in parts]) if parts else \
            np.zeros(0, dtype="<i8")
        got_secs = np.concatenate([_unpack(p[1], "<f8") for p in parts]) if parts else \
            np.zeros(0)
        order = np.argsort(got_ids, kind="stable")
        if len(got_ids) != len(ids):
            yield f"{name}: {len(ids)} record(s), the statistics count {len(got_ids)}"
        elif not np.array_equal(got_ids[order], np.asarray(ids, dtype="<i8")):
            yield f"{name}: the statistics hold other records than the table"
        elif not np.array_equal(got_secs[order], np.asarray(secs)):
            yield f"{name}: the statistics hold other durations than the records"


def _selection(tag: str | None, domain: DomainTag | None, prefix: str
               ) -> tuple[str, tuple[str, ...]]:
    """The WHERE clause selecting ``tag`` and ``domain`` (with the records of no domain)
    on the observations table (prefix '') or the signatures table ('s.', '' for none)."""
    where: list[str] = []
    params: tuple[str, ...] = ()
    if tag is not None:
        where.append(f"{prefix}tag = ?")
        params += (tag,)
    if domain is not None:
        none = f"{prefix}domain = ''" if prefix else "domain IS NULL"
        where.append(f"(({prefix}domain = ? AND {prefix}fingerprint = ?) OR {none})")
        params += (domain.name, domain.fingerprint)
    return (" WHERE " + " AND ".join(where) if where else ""), params


def _batched(items: Iterable[T], n: int) -> Iterator[list[T]]:
    it = iter(items)
    while batch := list(itertools.islice(it, n)):
        yield batch
