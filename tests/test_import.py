"""Importing experience from CSV and from standard input: the same records as JSON Lines,
and the same guarantees (one line for a bad row, exit status 2, nothing written)."""

from __future__ import annotations

import csv
import gzip
import io
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.records import CSV_COLUMNS, experience_format, parse_experience
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains.errors import ExperienceError
from selfassess.domains.model import Domain

from conftest import document

HEADER = ",".join(c for c in CSV_COLUMNS if c not in ("domain", "fingerprint"))
ROW = ('pickup,robot;largegear,"grasping(robot, largegear); see(robot, largegear)",'
       '"grasping(robot, largegear);holding(robot, largegear)",9.8,2026-01-01T03:00:41Z,'
       'robot7,,ep-1,,')


def as_csv(observations: list[Observation]) -> str:
    """Observations as the CSV docs/guides/experience.md describes."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    for obs in observations:
        rec = obs.to_json()
        tag = rec.pop("domain", None) or {}
        rec |= {"domain": tag.get("name"), "fingerprint": tag.get("fingerprint")}
        writer.writerow([";".join(rec[c]) if isinstance(rec[c], list) else
                         "" if rec[c] is None else repr(rec[c]) if c == "duration" else rec[c]
                         for c in CSV_COLUMNS])
    return out.getvalue()


def run(args: list[str], stdin: bytes | str | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, args, input=stdin)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def some() -> list[Observation]:
    return list(embedded("standin").observations[:300])


def test_csv_gives_the_records_json_lines_gives(fetchit: Domain,
                                                some: list[Observation]) -> None:
    from_csv = parse_experience(as_csv(some), "x.csv", "csv", fetchit)
    assert from_csv == some
    assert [o.uid for o in from_csv] == [o.uid for o in some]


def test_a_row_reads_as_documented(fetchit: Domain) -> None:
    (obs,) = parse_experience(f"{HEADER}\n{ROW}\n", "x.csv", "csv", fetchit)
    assert obs.args == ("robot", "largegear") and obs.duration == 9.8
    assert {str(a) for a in obs.after} == {"grasping(robot, largegear)",
                                           "holding(robot, largegear)"}
    assert (obs.source, obs.path, obs.episode, obs.tag) == ("robot7", "", "ep-1", "train")
    # Columns in any order, the optional ones left out; an empty list cell is no atoms.
    (bare,) = parse_experience("duration,action,args,before,after\n3,opengripper,robot,,\n",
                               "y.csv", "csv", fetchit)
    assert bare.before == frozenset() and bare.source == "import"


def test_the_format_follows_the_name() -> None:
    assert [experience_format(n) for n in ("a.csv", "A.CSV.gz", "a.jsonl", "a.jsonl.gz",
                                           "-", "log.txt")] == \
        ["csv", "csv", "jsonl", "jsonl", "jsonl", "jsonl"]


@pytest.mark.parametrize("text,where,message", [
    (f"{HEADER}\n{ROW}\n{ROW.replace('9.8', '-1')}\n", "x.csv:3:1",
     "field 'duration' must be finite and non-negative, found -1.0"),
    (f"{HEADER}\n{ROW.replace('9.8', 'nan')}\n", "x.csv:2:1",
     "field 'duration' must be a number of seconds, found 'nan'"),
    (f"{HEADER}\n{ROW.replace('pickup', 'pick')}\n", "x.csv:2:1",
     "unknown action 'pick'; actions of domain 'fetchit': carry, carry-perimeter"),
    (f"{HEADER}\n{ROW.replace('robot;largegear', 'robot')}\n", "x.csv:2:1",
     "arity mismatch: 'pickup' takes 2 argument(s), the record gives 1"),
    (f"{HEADER}\n{ROW.replace('see(robot, largegear)', 'see(robot')}\n", "x.csv:2:1",
     "field 'before': cannot read atom 'see(robot'"),
    (f"{HEADER.replace('episode', 'epsiode')}\n{ROW}\n", "x.csv:1:1",
     "unknown column(s) 'epsiode'; columns: action, args, before, after, duration, time"),
    (f"{HEADER},tag\n{ROW},\n", "x.csv:1:1", "column(s) tag given twice"),
    ("action,args,before,after\npickup,,,\n", "x.csv:1:1", "missing column(s) duration"),
    (f"{HEADER}\n{ROW}\n{ROW[:23]}", "x.csv:3:1",
     "the row has 3 cell(s), the header 11 column(s) (the last line is cut short"),
    (f"{HEADER}\n{ROW},extra\n{ROW}\n", "x.csv:2:1",
     "the row has 12 cell(s), the header 11 column(s)"),
    (f'{HEADER}\n\n{ROW}\npickup,"robot', "x.csv:4:1", "not valid CSV: unexpected end of data"),
])
def test_a_bad_row_is_one_error_at_its_line(fetchit: Domain, text: str, where: str,
                                            message: str) -> None:
    with pytest.raises(ExperienceError) as info:
        parse_experience(text, "x.csv", "csv", fetchit)
    assert str(info.value).startswith(f"{where}: {message}")


def test_import_a_csv_file_all_or_nothing(tmp_path: Path, some: list[Observation]) -> None:
    good, bad, db = tmp_path / "some.csv.gz", tmp_path / "bad.csv", tmp_path / "x.db"
    good.write_bytes(gzip.compress(as_csv(some).encode()))
    lines = as_csv(some).splitlines()
    wrong = "pikcup" + lines[100][lines[100].index(","):]  # the action, misspelt
    bad.write_text("\n".join([*lines[:100], wrong, *lines[101:]]) + "\n")
    code, out, err = run(["experience", "import", str(bad), "--db", str(db)])
    assert code == 2 and not out
    assert err.startswith(f"selfassess: {bad}:101:1: unknown action 'pikcup'")
    assert err.count("\n") == 1
    assert not db.exists()  # nothing written
    data = document(run(["experience", "import", str(good), "--db", str(db), "--json"])[1])
    assert data["format"] == "csv" and data["imported"] == len(some)
    with ExperienceStore(str(db), create=False) as store:
        assert store.observations(tag=None) == some


def test_import_from_standard_input(tmp_path: Path, some: list[Observation]) -> None:
    db = str(tmp_path / "x.db")
    jsonl = "".join(json.dumps(o.to_json()) + "\n" for o in some)
    code, out, _ = run(["experience", "import", "-", "--db", db, "--json"], jsonl)
    data = document(out)
    assert code == 0 and data["file"] == "<stdin>" and data["format"] == "jsonl"
    assert data["imported"] == len(some)
    # The same records again, as CSV and gzipped: all there already.
    code, out, _ = run(["experience", "import", "-", "--format", "csv", "--db", db,
                        "--json"], gzip.compress(as_csv(some).encode()))
    assert code == 0 and document(out)["already_present"] == len(some)


@pytest.mark.parametrize("stdin,args,message", [
    ('{"action": "find"}\n{"action": "find", "args": [', [],
     "<stdin>:1:1: missing field(s) args, before, after, duration"),
    (f"{HEADER}\n{ROW}\n{ROW.replace('9.8', '')}\n", ["--format", "csv"],
     "<stdin>:3:1: missing field(s) duration"),
    (f"{HEADER}\n{ROW}\n", [], "<stdin>:1:1: not valid JSON"),
    (b"\xff\xfe", [], "<stdin>:1:1: standard input is not UTF-8 text"),
])
def test_a_bad_stdin_writes_nothing(tmp_path: Path, stdin: str | bytes, args: list[str],
                                    message: str) -> None:
    db = tmp_path / "x.db"
    code, out, err = run(["experience", "import", "-", "--db", str(db), *args], stdin)
    assert code == 2 and not out
    assert err.startswith(f"selfassess: {message}") and err.count("\n") == 1
    assert not db.exists()


def test_an_unknown_format_names_the_valid_ones(tmp_path: Path) -> None:
    code, _, err = run(["experience", "import", "-", "--format", "xml", "--db",
                        str(tmp_path / "x.db")], "")
    assert code == 2 and "'xml' is not one of 'jsonl', 'csv'" in err


def _variants() -> list[dict[str, object]]:
    """Records as robots' logs may write them: without uids, upper case, integer durations,
    another domain's, empty optional fields, a repeated atom, atoms spaced otherwise, a uid
    of their own, non-ASCII text."""
    out = []
    for i, o in enumerate(embedded("standin").observations[:400]):
        r: dict[str, object] = dict(o.to_json())
        if i % 7 == 0:
            del r["uid"]
        if i % 5 == 1:
            r["domain"] = None
        if i % 11 == 2:
            r["action"] = o.action.upper()
            r["args"] = [a.upper() for a in o.args]
        if i % 13 == 3:
            r["duration"] = int(o.duration)
        if i % 17 == 4:
            r["domain"] = {"name": "Gripper1", "fingerprint": "182e74b8c7f83abf"}
        if i % 19 == 5:
            r.update(source="", tag=None, path=None, time=None)
        if i % 23 == 6:
            r["before"] = [*r["before"], *r["before"][:1]]  # type: ignore[misc]
        if i % 29 == 7:
            r["after"] = [a.replace(", ", ",") for a in r["after"]]  # type: ignore[attr-defined]
        if i % 31 == 8:
            r["uid"] = f"robot-uid-{i}"
        if i % 37 == 9:
            r["source"] = "robot-é"
        out.append(r)
    return out


def test_quick_rows_are_the_checked_rows(fetchit: Domain) -> None:
    # Most records take the quick way to their row: it must be the row the full check makes.
    from selfassess.assess.experience.observation import observation_from_json
    from selfassess.assess.experience.records import RowReader
    from selfassess.assess.experience.rows import row_of
    from selfassess.domains.errors import Position
    from selfassess.domains.identity import domain_tag

    records = _variants()
    for recorded_for in (None, domain_tag(fetchit)):
        reader = RowReader(fetchit, recorded_for)
        quick = sum(reader._quick(r) is not None for r in records)
        assert quick >= 0.9 * len(records)  # else this compares the full check with itself
        rows = list(reader.rows((Position("x", i + 1, 1), r) for i, r in enumerate(records)))
        assert rows == [row_of(observation_from_json(r, fetchit, Position("x", i + 1, 1),
                                                     recorded_for=recorded_for))
                        for i, r in enumerate(records)]


@pytest.mark.parametrize("change", [
    {"action": "fly"}, {"args": ["robot"]}, {"args": ["robot", ""]}, {"args": "robot"},
    {"before": ["nosuch(robot)"]}, {"after": ["at(robot)"]}, {"before": ["at(robot,"]},
    {"before": "at(robot, caddy)"}, {"duration": float("nan")}, {"duration": -1.0},
    {"duration": True}, {"duration": 2e9}, {"duration": "9.8"}, {"source": 7},
    {"tag": "\ud800"}, {"extra": 1}, {"domain": {"name": "fetchit"}}, {"domain": "fetchit"},
])
def test_quick_rows_leave_every_bad_record_to_the_full_check(fetchit: Domain,
                                                              change: dict[str, object]) -> None:
    from selfassess.assess.experience.observation import observation_from_json
    from selfassess.assess.experience.records import RowReader
    from selfassess.domains.errors import Position

    record = {**embedded("standin").observations[3].to_json(), **change}
    assert RowReader(fetchit, None)._quick(record) is None
    with pytest.raises(ExperienceError):
        observation_from_json(record, fetchit, Position("x", 1, 1))
