"""Reading experience records: JSON Lines and CSV (docs/experience.md), from a file or
from a stream such as standard input.

Each CSV row becomes the record dict a JSON Lines line would be, so that one validator,
:func:`~selfassess.assess.experience.observation_from_json`, checks both formats alike.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import io
import re
import sys
from collections.abc import Iterable, Iterator
from typing import IO, Any, cast

from selfassess.assess.experience import (
    REQUIRED,
    Observation,
    json_records,
    observation_from_json,
    parse_json_lines,
)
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
    """The records of CSV text read from ``name`` (docs/experience.md), each with the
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
    file as :func:`~selfassess.assess.experience.read_text` reads one (newlines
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
