"""Reading experience records: JSON Lines and CSV (docs/guides/experience.md), from a file or
from a stream such as standard input.

Each CSV row becomes the record dict a JSON Lines line would be, so that one validator,
:func:`~selfassess.assess.experience.observation.observation_from_json`, checks both formats alike.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import io
import json
import re
import sys
from collections.abc import Iterable, Iterator
from typing import IO, Any, cast

from selfassess.assess.experience.observation import (
    FIELDS,
    MAX_DURATION,
    REQUIRED,
    Observation,
    content_hash,
    json_records,
    observation_from_json,
    parse_atom,
    parse_json_lines,
    state_text,
)
from selfassess.assess.experience.rows import Row, row_of
from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag
from selfassess.domains.model import Domain


def decode_text(data: bytes, name: str, what: str) -> str:
    """Bytes read from a stream (standard input) as text: gunzipped when they are gzip's,
    then UTF-8; errors at ``name:1:1``."""
    try:
        if data[:2] == b"\x1f\x8b":
            data = gzip.decompress(data)
        return data.decode("utf-8")
    except (OSError, EOFError) as exc:
        raise ExperienceError(f"cannot read {what}: {exc}", Position(name, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise ExperienceError(f"{what} is not UTF-8 text", Position(name, 1, 1)) from exc


# CSV: one record a row under a header naming its columns; the list fields hold their
# items separated by ';' (atoms have commas of their own), an empty cell is an empty list.
# The record's ``domain`` object is two columns, ``domain`` (its name) and ``fingerprint``.
CSV_COLUMNS = (*REQUIRED, "time", "source", "path", "episode", "tag", "uid", "domain",
               "fingerprint")
CSV_LISTS = ("args", "before", "after")
FORMATS = ("jsonl", "csv")
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def experience_format(name: str) -> str:
    """The format a file's name says: ``csv`` for ``.csv`` (``.csv.gz``), else ``jsonl``."""
    return "csv" if name.lower().removesuffix(".gz").endswith(".csv") else "jsonl"


def _csv_header(row: list[str], pos: Position) -> list[str]:
    header = [c.strip() for c in row]
    header[0] = header[0].removeprefix("\ufeff")  # the byte-order mark spreadsheets write
    unknown = [c for c in header if c not in CSV_COLUMNS]
    twice = sorted({c for c in header if header.count(c) > 1})
    missing = [c for c in REQUIRED if c not in header]
    if unknown or twice or missing:
        what = (f"unknown column(s) {', '.join(repr(c) for c in unknown)}" if unknown else
                f"column(s) {', '.join(twice)} given twice" if twice else
                f"missing column(s) {', '.join(missing)}")
        raise ExperienceError(f"{what}; columns: {', '.join(CSV_COLUMNS)} (the first "
                              f"{len(REQUIRED)} required)", pos)
    return header


def csv_record(header: list[str], row: list[str]) -> dict[str, Any]:
    """The JSON record of a CSV row: list cells split at ';', a number cell for
    ``duration`` read as a number, other empty cells left out (a missing optional field)."""
    record: dict[str, Any] = {}
    for column, raw in zip(header, row, strict=True):
        cell = raw.strip()
        if column in CSV_LISTS:
            record[column] = [item.strip() for item in cell.split(";")] if cell else []
        elif column == "duration" and _NUMBER.match(cell):
            record[column] = float(cell)
        elif cell:
            record[column] = cell
    if "domain" in record or "fingerprint" in record:
        # Both or neither: the record's check names what is missing.
        record["domain"] = {k: v for k, v in (("name", record.get("domain")),
                                              ("fingerprint", record.pop("fingerprint", None)))
                            if v is not None}
    return record


def _cells_error(cells: int, columns: int, last: bool, pos: Position) -> ExperienceError:
    hint = " (the last line is cut short: was the file truncated?)" \
        if last and cells < columns else ""
    return ExperienceError(f"the row has {cells} cell(s), the header {columns} "
                           f"column(s){hint}", pos)


def parse_csv(text: str, name: str) -> Iterator[tuple[Position, dict[str, Any]]]:
    """The records of CSV text read from ``name`` (docs/guides/experience.md), each with the
    position of its row; blank rows are skipped."""
    return csv_records(io.StringIO(text, newline=""), name)


def csv_records(lines: Iterable[str], name: str) -> Iterator[tuple[Position, dict[str, Any]]]:
    """The records of CSV read line by line from ``name`` (a file or a stream, never held
    whole), as :func:`parse_csv` gives."""
    source = iter(lines)
    reader = csv.reader(source, strict=True)
    header: list[str] | None = None
    line = 1
    try:
        for row in reader:
            pos, line = Position(name, line, 1), reader.line_num + 1
            if not any(c.strip() for c in row):
                continue
            if header is None:
                header = _csv_header(row, pos)
                continue
            if len(row) != len(header):
                last = all(not rest.strip("\r\n") for rest in source)
                raise _cells_error(len(row), len(header), last, pos)
            yield pos, csv_record(header, row)
    except csv.Error as exc:
        raise ExperienceError(f"not valid CSV: {exc}", Position(name, reader.line_num, 1)) \
            from None


def read_experience(file: str, fmt: str, domain: Domain | None, *,
                    recorded_for: DomainTag | None = None) -> Iterator[Observation]:
    """Check every record of an experience file (``-``: standard input; gzipped or not) in
    format ``fmt`` and give its observations, reading it line by line; the first bad record
    is an error at its position, an unreadable file or one that is not UTF-8 an error at
    ``FILE:1:1``. ``recorded_for``: the domain a record that names none was recorded for."""
    name, what = ("<stdin>", "standard input") if file == "-" else (file, "experience file")
    if fmt not in FORMATS:
        raise ExperienceError(f"unknown format '{fmt}'; formats: {', '.join(FORMATS)}",
                              Position(name, 1, 1))
    try:
        with _text(file) as stream:
            records = csv_records(stream, name) if fmt == "csv" else \
                json_records(stream, name)
            for pos, record in records:
                yield observation_from_json(record, domain, pos, recorded_for=recorded_for)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise ExperienceError(f"cannot read {what}: {exc}", Position(name, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise ExperienceError(f"{what} is not UTF-8 text", Position(name, 1, 1)) from exc


@contextlib.contextmanager
def _text(file: str) -> Iterator[IO[str]]:
    """The text of a file or of standard input (``-``), gunzipped where it is gzip's: a
    file as :func:`~selfassess.assess.experience.observation.read_text` reads one (newlines
    translated), standard input as it comes (lines end at ``\\n``)."""
    with contextlib.ExitStack() as stack:
        if file == "-":
            raw: IO[bytes] = sys.stdin.buffer
            newline: str | None = "\n"
        else:
            raw, newline = stack.enter_context(open(file, "rb")), None
        # Buffered, to peek at gzip's magic number without consuming it.
        peek = raw if isinstance(raw, io.BufferedReader) else io.BufferedReader(cast(Any, raw))
        binary: IO[bytes] = peek
        if peek.peek(2)[:2] == b"\x1f\x8b":
            binary = cast(IO[bytes], stack.enter_context(gzip.GzipFile(fileobj=peek, mode="rb")))
        text = io.TextIOWrapper(binary, encoding="utf-8", newline=newline)
        try:
            yield text
        finally:
            text.detach()  # the files are closed by the stack; standard input stays open


def parse_experience(text: str, name: str, fmt: str,
                     domain: Domain | None) -> list[Observation]:
    """Check every record of an experience text in format ``fmt`` (``jsonl`` or ``csv``)
    and build its observations; the first bad record is an error at its position."""
    if fmt not in FORMATS:
        raise ExperienceError(f"unknown format '{fmt}'; formats: {', '.join(FORMATS)}",
                              Position(name, 1, 1))
    records = parse_csv(text, name) if fmt == "csv" else parse_json_lines(text, name)
    return [observation_from_json(record, domain, pos) for pos, record in records]


class RowReader:
    """The rows of an import's records, most of them without building an observation.

    A record that is plainly valid (ASCII text, the common types, atoms and an action the
    domain has) becomes its row directly, its states' text looked up once per distinct
    state; any other goes through :func:`observation_from_json`, which gives the row the
    same way or the error at its position. The rows are those of
    ``row_of(observation_from_json(record, domain, pos, recorded_for=...))``, byte for byte
    (tests/test_import.py).
    """

    def __init__(self, domain: Domain | None, recorded_for: DomainTag | None) -> None:
        self.domain = domain
        self.recorded_for = recorded_for
        # A state's raw atoms -> (its row's JSON, its atoms' sorted text, whether the
        # domain has every predicate with its arity); None where one does not parse.
        self._states: dict[tuple[str, ...], tuple[str, tuple[str, ...], bool] | None] = {}
        self._tags: dict[tuple[str, str], DomainTag] = {}

    def rows(self, records: Iterable[tuple[Position, Any]]) -> Iterator[Row]:
        """The row of every record, in order; the first bad one raises its error."""
        for pos, record in records:
            row = self._quick(record)
            if row is None:
                row = row_of(observation_from_json(record, self.domain, pos,
                                                   recorded_for=self.recorded_for))
            yield row

    def _state(self, value: Any) -> tuple[str, tuple[str, ...], bool] | None:
        if type(value) is not list:
            return None
        key = tuple(value)
        if key in self._states:
            return self._states[key]
        found: tuple[str, tuple[str, ...], bool] | None = None
        if all(type(a) is str and a.isascii() for a in key):
            try:
                atoms = frozenset(parse_atom(a) for a in key)
            except ValueError:
                atoms = None
            if atoms is not None:
                preds = self.domain.predicates if self.domain is not None else {}
                known = all(len(preds.get(a.pred, ())) == len(a.args) and a.pred in preds
                            for a in atoms)
                text = state_text(atoms)
                found = (json.dumps(list(text)), text, known)
        self._states[key] = found
        return found

    def _quick(self, record: Any) -> Row | None:
        """The row of a plainly valid record, or None (for the full check)."""
        if type(record) is not dict or not FIELDS.issuperset(record) \
                or not all(k in record for k in REQUIRED):
            return None
        action, args, duration = record["action"], record["args"], record["duration"]
        if type(action) is not str or not action or not action.isascii() \
                or type(args) is not list \
                or not all(type(a) is str and a and a.isascii() for a in args):
            return None
        if type(duration) is int:
            if not 0 <= duration <= MAX_DURATION:
                return None
        elif type(duration) is not float or not 0 <= duration <= MAX_DURATION:
            return None  # NaN fails the comparison too
        optional = []
        for key in ("time", "source", "path", "episode", "tag", "uid"):
            value = record.get(key)
            if value is not None and (type(value) is not str or not value.isascii()):
                return None
            optional.append(value)
        time, source, path, episode, tag, uid = optional
        before, after = self._state(record["before"]), self._state(record["after"])
        if before is None or after is None:
            return None
        plain, own = self._tag(record.get("domain", None))
        if not plain:
            return None
        action = action.lower()
        names = tuple(a.lower() for a in args)
        domain = self.domain
        if domain is not None and (own is None or own.name == domain.name):
            act = domain.actions.get(action)
            if act is None or len(act.params) != len(names) or not before[2] or not after[2]:
                return None  # the full check names what is wrong
        content = (action, names, before[1], after[1], float(duration), time,
                   source or "import", path or "", episode, tag or "train")
        mine = own
        uid = uid or ""
        if own is None and self.recorded_for is not None:
            mine = self.recorded_for
            if uid and uid == content_hash(*content, None):
                uid = ""  # its content's hash: hashed again with the domain
        uid = uid or content_hash(*content, mine)
        return (uid, action, json.dumps(list(names)), before[0], after[0], float(duration),
                time, content[6], content[7], episode, content[9],
                mine.name if mine else None, mine.fingerprint if mine else None)

    def _tag(self, value: Any) -> tuple[bool, DomainTag | None]:
        """Whether the record's ``domain`` is plainly null or a domain, and which."""
        if value is None:
            return True, None
        if type(value) is not dict or len(value) != 2:
            return False, None
        name, fingerprint = value.get("name"), value.get("fingerprint")
        if type(name) is not str or type(fingerprint) is not str or not name \
                or not fingerprint or not name.isascii() or not fingerprint.isascii():
            return False, None
        key = (name, fingerprint)
        if key not in self._tags:
            self._tags[key] = DomainTag(name.lower(), fingerprint)
        return True, self._tags[key]


def read_rows(file: str, fmt: str, domain: Domain | None, *,
              recorded_for: DomainTag | None = None) -> Iterator[Row]:
    """The rows of every record of an experience file, as :func:`read_experience` reads and
    checks them (and with its errors), made by :class:`RowReader`."""
    name, what = ("<stdin>", "standard input") if file == "-" else (file, "experience file")
    if fmt not in FORMATS:
        raise ExperienceError(f"unknown format '{fmt}'; formats: {', '.join(FORMATS)}",
                              Position(name, 1, 1))
    reader = RowReader(domain, recorded_for)
    try:
        with _text(file) as stream:
            records = csv_records(stream, name) if fmt == "csv" else \
                json_records(stream, name)
            yield from reader.rows(records)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise ExperienceError(f"cannot read {what}: {exc}", Position(name, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise ExperienceError(f"{what} is not UTF-8 text", Position(name, 1, 1)) from exc
