"""The store interface, against both stores (an SQLite file, and a database on the session's
PostgreSQL server, tests/helpers/pgserver.py): records, content uids and dedupe, all-or-nothing
imports, acknowledgements, domain scoping, schema versions, and the sufficient statistics,
which must equal a recount of the records after every kind of write."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from selfassess.assess.experience import rows as common
from selfassess.assess.experience.databases import open_store
from selfassess.assess.experience.loading import embedded, load_experience
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.rows import MERGE_AT, SCHEMA_VERSION, redact
from selfassess.assess.experience.statistics import Statistics
from selfassess.assess.model.learned import LearnedModel
from selfassess.cli.main import cli
from selfassess.domains.errors import ExperienceError
from selfassess.domains.identity import DomainTag, domain_tag
from selfassess.domains.model import Domain, Problem


def chunks(db: str) -> int:
    """How many rows of statistics the store keeps."""
    with open_store(db, create=False) as store:
        return int(store._read(lambda cur: cur.execute("SELECT COUNT(*) FROM durations")
                               .fetchone()[0]))


def test_records_dedupe_and_statistics_equal_a_recount(store_db: str) -> None:
    obs = embedded("standin").observations
    with open_store(store_db) as store:
        assert store.add_many(obs[:300]) == (300, 0)
        assert store.add_many(obs[:500]) == (200, 300)  # the same records are stored once
        for o in obs[500:540]:  # a robot's way: one commit a record
            assert store.add(o)
        assert not store.add(obs[0])
        assert store.import_records(obs) == (len(obs) - 540, 540)
        back = store.observations()
        assert back == list(obs) and [o.uid for o in back] == [o.uid for o in obs]
        assert store.count() == len(obs)
        checked = store.verify()
        assert checked.ok and checked.records == len(obs)
        kept = store.statistics(tag="train")
    counted = Statistics.of(obs)
    assert [(s.action, s.args, s.before, s.after, s.n) for s in kept.signatures] == \
        [(s.action, s.args, s.before, s.after, s.n) for s in counted.signatures]
    assert np.array_equal(kept.sig, counted.sig)
    assert np.array_equal(kept.seconds, counted.seconds)


def test_one_by_one_commits_merge_their_chunks(store_db: str) -> None:
    # Every record its own transaction, all of one signature: past MERGE_AT small chunks
    # they are merged, so reading stays a few rows whatever the number of commits.
    base = embedded("standin").observations[0]
    with open_store(store_db) as store:
        for i in range(3 * MERGE_AT):
            store.add(Observation(base.action, base.args, base.before, base.after,
                                  1.0 + i, episode=f"e{i}"))
        assert store.verify().ok
        (stats,) = [store.statistics()]
    assert chunks(store_db) <= MERGE_AT
    assert list(stats.seconds) == [1.0 + i for i in range(3 * MERGE_AT)]


def test_an_import_is_all_or_nothing(store_db: str) -> None:
    obs = embedded("standin").observations[:2500]

    def broken() -> object:
        yield from obs[:2000]
        raise ExperienceError("a bad record", None)

    with open_store(store_db) as store:
        store.add_many(obs[:10])
        with pytest.raises(ExperienceError):
            store.import_records(broken())  # type: ignore[arg-type]
        assert store.count() == 10 and store.verify().ok
        assert store.import_records(obs) == (2490, 10)
        assert store.verify().ok


def test_learning_from_the_statistics_is_learning_from_the_records(
        store_db: str, fetchit: Domain, fetchit_problem: Problem) -> None:
    obs = embedded("default").observations
    with open_store(store_db, domain=domain_tag(fetchit)) as store:
        store.import_records(obs)
    exp = load_experience(store_db, fetchit)
    assert len(exp.observations) == len(obs)  # counted from the statistics, nothing read
    stored = LearnedModel(fetchit, exp.statistics, fetchit_problem.objects)
    direct = LearnedModel(fetchit, obs, fetchit_problem.objects)
    assert stored.used == direct.used == len(obs)
    for key in direct._ground:
        action, args, piset = key
        a = stored.model_of(fetchit.actions[action], args, piset)
        b = direct.model_of(fetchit.actions[action], args, piset)
        assert (a.group_p, a.branches, a.backoffs, a.borrowed) == \
            (b.group_p, b.branches, b.backoffs, b.borrowed)
        assert {k: (d.mean, d.std) for k, d in a.durations.items()} == \
            {k: (d.mean, d.std) for k, d in b.durations.items()}


def test_domain_scoping(store_db: str, fetchit: Domain) -> None:
    mine = domain_tag(fetchit)
    other = DomainTag("gripper1", "182e74b8c7f83abf")
    obs = embedded("standin").observations[:40]
    with open_store(store_db, domain=mine) as store:
        store.add_many(obs[:30])
    with open_store(store_db, domain=other) as store:
        store.add_many(Observation(o.action, o.args, o.before, o.after, o.duration,
                                   episode=o.episode) for o in obs[30:])
    exp = load_experience(store_db, fetchit)
    assert len(exp.observations) == 30 and exp.elsewhere == ((str(other), 10),)
    assert {o.domain for o in exp.observations} == {mine}
    with open_store(store_db, create=False) as store:
        assert store.domains() == {mine: 30, other: 10}


ACKED = textwrap.dedent("""
    import sys
    from selfassess.assess.experience.loading import embedded
    from selfassess.assess.experience.databases import open_store
    obs = embedded("standin").observations
    with open_store(sys.argv[1]) as store:
        for o in obs:
            store.add(o)
""")


def test_acknowledged_records_survive_sigkill(store_db: str) -> None:
    r, w = os.pipe()
    proc = subprocess.Popen([sys.executable, "-c", ACKED, store_db], pass_fds=(w,),
                            env={**os.environ, "SELFASSESS_ACK_FD": str(w)})
    os.close(w)
    acked: list[str] = []
    buf = b""
    with os.fdopen(r, "rb") as pipe:
        while len(acked) < 120:
            chunk = pipe.read1(4096)
            assert chunk, "the writer ended before the kill"
            buf += chunk
            acked = buf.decode().split("\n")[:-1]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        acked = (buf + pipe.read()).decode().split("\n")[:-1]
    with open_store(store_db, create=False) as store:
        stored = [o.uid for o in store.observations()]
        assert set(acked) <= set(stored) and len(stored) == len(set(stored))
        assert store.verify().ok


def test_a_newer_schema_is_refused_naming_both_versions(store_db: str) -> None:
    open_store(store_db).close()
    with open_store(store_db) as store:
        store._write(lambda cur: cur.execute(
            "UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),)))
    if not store_db.startswith("postgresql"):
        import sqlite3

        with sqlite3.connect(store_db) as con:
            con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    with pytest.raises(ExperienceError, match=f"database schema version {SCHEMA_VERSION + 1} "
                       f"is newer than this selfassess supports \\(version {SCHEMA_VERSION}\\)"):
        open_store(store_db)


@pytest.fixture(scope="module")
def standin_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The stand-in's training as JSON Lines (experience export)."""
    log = tmp_path_factory.mktemp("log") / "standin.jsonl"
    assert CliRunner().invoke(cli, ["experience", "export", "--db", "standin", "--out",
                                    str(log)]).exit_code == 0
    return log


@functools.cache
def assessed(db: str) -> Any:
    """``assess fetch(robot, largegear, caddy) --json`` from ``db``, 200 runs."""
    result = CliRunner().invoke(cli, ["assess", "fetch(robot, largegear, caddy)", "--db", db,
                                      "--runs", "200", "--json"])
    assert result.exit_code == 0, result.output + result.stderr
    return json.loads(result.stdout)


def test_commands_record_and_assess_through_either_store(store_db: str, standin_log: Path
                                                         ) -> None:
    log = standin_log
    runner = CliRunner()
    first = runner.invoke(cli, ["experience", "import", str(log), "--db", store_db, "--json"])
    assert first.exit_code == 0, first.output + first.stderr
    assert json.loads(first.stdout)["imported"] == 4683
    assert "created a new experience database" in first.stderr
    again = runner.invoke(cli, ["experience", "import", str(log), "--db", store_db, "--json"])
    assert json.loads(again.stdout)["already_present"] == 4683
    summary = runner.invoke(cli, ["experience", "summary", "--db", store_db, "--verify",
                                  "--json"])
    assert summary.exit_code == 0, summary.output + summary.stderr
    data = json.loads(summary.stdout)
    assert data["observations"] == 4683 and data["sources"] == {"standin": 4683}
    assert data["verified"] == {"records": 4683, "signatures": 179, "equal": True,
                                "differences": []}
    # The same records, learned from the store's statistics: the same assessment.
    a, b = assessed(store_db), assessed("standin")
    assert a["success_probability"] == b["success_probability"]
    assert a["duration"] == b["duration"]


def test_summary_verify_finds_a_row_changed_behind_the_store(store_db: str) -> None:
    with open_store(store_db) as store:
        store.add_many(embedded("standin").observations[:50])
        store._write(lambda cur: cur.execute(
            "UPDATE observations SET duration = duration + 1 WHERE id = "
            "(SELECT MIN(id) FROM observations)"))
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", store_db, "--verify"])
    assert result.exit_code == 1
    assert "the statistics hold other durations than the records" in result.stdout
    assert "Statistics DIFFER from a recount of 50 record(s)" in result.stdout


def test_a_url_is_not_a_file_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", "mysql://u@h/db"])
    assert result.exit_code == 2
    assert result.stderr.strip() == ("selfassess: mysql://u@h/db:1:1: unknown database URL "
                                     "scheme 'mysql'; valid: postgresql://USER@HOST:PORT/DB, "
                                     "or a file name")
    assert list(tmp_path.iterdir()) == []  # no directory 'mysql:' with a database in it
    assert redact("postgresql://robot:s3cret@db:5432/fleet") == \
        "postgresql://robot:***@db:5432/fleet"


def test_postgres_unreachable_is_one_line(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import socket

    monkeypatch.setenv("SELFASSESS_PG_WAIT", "0.5")  # not the minute a fleet waits

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"postgresql://robot:s3cret@127.0.0.1:{port}/fleet"
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", url])
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "s3cret" not in line
    assert line.startswith(f"selfassess: postgresql://robot:***@127.0.0.1:{port}/fleet:1:1: "
                           "cannot open the experience database: ")


def test_postgres_a_version_3_database_is_migrated_with_a_backup(postgres_url: str) -> None:
    # A database laid out as version 3 was (no statistics), with records in it.
    import psycopg

    from selfassess.assess.experience.postgres import RECORDS
    from selfassess.assess.experience.rows import COLUMNS, row_of

    obs = [o.with_uid() for o in embedded("standin").observations[:60]]
    with psycopg.connect(postgres_url, autocommit=True) as conn:
        for stmt in RECORDS:
            conn.execute(stmt)
        conn.execute("INSERT INTO meta VALUES ('schema_version', '3')")
        with conn.cursor() as cur:
            cur.executemany(f"INSERT INTO observations ({', '.join(COLUMNS)}) VALUES "
                            f"({', '.join(['%s'] * len(COLUMNS))})", [row_of(o) for o in obs])
    said: list[str] = []
    old, common.notify = common.notify, said.append
    try:
        with open_store(postgres_url, create=False) as store:
            assert store.verify().ok and store.count() == 60
        with open_store(postgres_url, create=False) as store:  # once is enough
            pass
    finally:
        common.notify = old
    assert said == [f"{redact(postgres_url)}: migrated the experience database from schema "
                    f"version 3 to {SCHEMA_VERSION}; the version-3 tables are kept in schema "
                    "selfassess_v3_backup"]
    with psycopg.connect(postgres_url) as conn:
        assert conn.execute("SELECT COUNT(*) FROM selfassess_v3_backup.observations"
                            ).fetchone() == (60,)
        assert conn.execute("SELECT value FROM meta WHERE key = 'schema_version'"
                            ).fetchone() == (str(SCHEMA_VERSION),)


@pytest.mark.parametrize("duration", [-3.0, float("nan"), float("inf"), 2e9])
def test_a_record_import_refuses_is_refused_through_the_api_and_never_acknowledged(
        store_db: str, fetchit: Domain, duration: float,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``selfassess.record`` checks what an import checks, in both stores, and the store
    refuses such an observation however it comes (nothing stored, nothing acknowledged):
    an acknowledgement means stored."""
    import selfassess

    template = embedded("standin").observations[0]
    read, write = os.pipe()
    monkeypatch.setenv("SELFASSESS_ACK_FD", str(write))
    try:
        with open_store(store_db) as store:
            before = store.count()
            with pytest.raises(ExperienceError, match="'duration'"):
                selfassess.record(store, fetchit, template.action, template.args,
                                  before=template.before, after=template.after,
                                  duration=duration)
            bad = Observation(template.action, template.args, template.before,
                              template.after, duration, template.time, "api")
            with pytest.raises(ExperienceError, match="'duration'"):
                store.add(bad)
            assert store.count() == before
            good = selfassess.record(store, fetchit, template.action, template.args,
                                     before=template.before, after=template.after,
                                     duration=1.5)
            assert store.count() == before + 1
    finally:
        os.close(write)
    with os.fdopen(read) as acks:
        assert acks.read().split() == [good.uid]


@pytest.mark.parametrize("change", [
    {"duration": 9.25}, {"time": "2026-01-02T03:04:05.000Z"}, {"source": "elsewhere"},
    {"path": "fetch(robot, largegear, caddy) / 1:find(robot, largegear)"},
    {"episode": "another-episode"}, {"tag": "eval"}, {"args": ("robot", "smallgear")},
    {"after": frozenset()}, {"before": frozenset()},
])
def test_two_records_that_differ_in_one_field_are_two(store_db: str,
                                                      change: dict[str, Any]) -> None:
    """The content uid covers every field: were it to leave one out (an episode, a time, a
    duration), a second episode's steps would be dropped as duplicates of the first's."""
    import dataclasses

    first = dataclasses.replace(embedded("standin").observations[0], uid="",
                                episode="an-episode")
    second = dataclasses.replace(first, **change)
    with open_store(store_db) as store:
        before = store.count()
        assert store.add(first) and store.add(second)
        assert store.count() == before + 2
