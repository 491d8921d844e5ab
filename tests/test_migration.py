"""An older experience database is migrated forward in one transaction, with a backup kept;
a newer one is refused naming both versions. ``tests/data/experience-v1.db`` is a real
database written by selfassess at schema version 1 (40 observations of the stand-in's
training; how, in tests/data/README.md)."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.assess.experience import sqlite
from selfassess.assess.experience.rows import SCHEMA_VERSION
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains.errors import ExperienceError

V1 = Path(__file__).parent / "data" / "experience-v1.db"


def rows(path: Path) -> list[tuple[object, ...]]:
    with sqlite3.connect(path) as con:
        return con.execute("SELECT * FROM observations ORDER BY id").fetchall()


def version(path: Path) -> int:
    with sqlite3.connect(path) as con:
        return int(con.execute("PRAGMA user_version").fetchone()[0])


def indexes(path: Path) -> set[str]:
    with sqlite3.connect(path) as con:
        return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='index'")}


def test_a_version_1_database_is_migrated_with_a_backup(tmp_path: Path) -> None:
    db = tmp_path / "experience.db"
    shutil.copy(V1, db)
    before = rows(db)
    assert version(db) == 1 and len(before) == 40
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", str(db)])
    assert result.exit_code == 0, result.output
    backup = tmp_path / "experience.db.v1.bak"
    assert result.stderr.strip() == (
        f"selfassess: {db}: migrated the experience database from schema version 1 to "
        f"{SCHEMA_VERSION}; the version-1 database is kept as {backup}")
    assert "40" in result.stdout
    assert version(db) == SCHEMA_VERSION and "observations_tag" in indexes(db)
    # Version 3 gives every row the domain it was recorded for; older rows have none.
    assert "observations_domain" in indexes(db)
    assert rows(db) == [(*row, None, None) for row in before]
    assert version(backup) == 1 and rows(backup) == before
    assert "observations_tag" not in indexes(backup)
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] \
            == str(SCHEMA_VERSION)
    # Version 4 counted the records there were into the learner's statistics.
    with ExperienceStore(str(db), create=False) as store:
        checked = store.verify()
        assert checked.ok and checked.records == 40
        assert store.statistics().count == 40
    # Once is enough: a second open neither migrates nor backs up again.
    again = CliRunner().invoke(cli, ["experience", "summary", "--db", str(db)])
    assert again.exit_code == 0 and again.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir() if ".bak" in p.name) == [backup.name]


def test_a_failed_migration_changes_nothing(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "experience.db"
    shutil.copy(V1, db)
    before = rows(db)
    # The first statement succeeds and the second fails: the first must not stay.
    monkeypatch.setitem(sqlite.MIGRATIONS, 1, (
        "CREATE INDEX observations_tag ON observations (tag)",
        "ALTER TABLE no_such_table ADD COLUMN x TEXT"))
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", str(db)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0] == (f"selfassess: {db}:1:1: cannot migrate the database from schema "
                        f"version 1 to {SCHEMA_VERSION} (no such table: no_such_table); it "
                        "is unchanged")
    assert version(db) == 1 and "observations_tag" not in indexes(db)
    assert rows(db) == before
    assert rows(tmp_path / "experience.db.v1.bak") == before


def test_two_processes_opening_one_old_database_migrate_it_once(tmp_path: Path) -> None:
    db = tmp_path / "experience.db"
    shutil.copy(V1, db)
    code = ("import sys; from selfassess.assess.experience.sqlite import ExperienceStore\n"
            "with ExperienceStore(sys.argv[1]) as s: print(s.count())")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(db)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert out.strip() == "40"
    assert version(db) == SCHEMA_VERSION
    assert [p.name for p in tmp_path.iterdir() if ".bak" in p.name] == ["experience.db.v1.bak"]


def test_a_newer_database_is_refused_naming_both_versions(tmp_path: Path) -> None:
    db = tmp_path / "experience.db"
    shutil.copy(V1, db)
    with sqlite3.connect(db) as con:
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    with pytest.raises(ExperienceError) as err:
        ExperienceStore(str(db))
    assert str(err.value) == (
        f"{db}:1:1: database schema version {SCHEMA_VERSION + 1} is newer than this "
        f"selfassess supports (version {SCHEMA_VERSION}); upgrade selfassess")
    assert version(db) == SCHEMA_VERSION + 1
