"""The experience store: SQLite with WAL, all-or-nothing imports, nothing acknowledged lost."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.observation import read_jsonl, write_jsonl
from selfassess.assess.experience.rows import SCHEMA_VERSION
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.domains.model import Domain


def test_roundtrip(tmp_path: Path, fetchit: Domain) -> None:
    obs = embedded("standin").observations[:200]
    src = tmp_path / "a.jsonl"
    write_jsonl(obs, str(src))
    with ExperienceStore(str(tmp_path / "x.db")) as store:
        assert store.add_many(read_jsonl(str(src), fetchit)) == (200, 0)
        assert store.add_many(read_jsonl(str(src), fetchit)) == (0, 200)  # same records
        back = store.observations()
    assert back == list(obs)
    dst = tmp_path / "b.jsonl.gz"
    write_jsonl(back, str(dst))
    assert read_jsonl(str(dst), fetchit) == read_jsonl(str(src), fetchit)


def test_wal_and_schema_version(tmp_path: Path) -> None:
    db = tmp_path / "x.db"
    ExperienceStore(str(db)).close()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 4
    con.close()


WRITER = textwrap.dedent("""
    import sys
    from selfassess.assess.experience.loading import embedded
    from selfassess.assess.experience.sqlite import ExperienceStore
    obs = embedded("standin").observations
    with ExperienceStore(sys.argv[1]) as store:
        for o in obs:
            store.add(o)
            print(o.uid, flush=True)  # acknowledged: committed before this line
""")


def test_acknowledged_records_survive_sigkill(tmp_path: Path) -> None:
    db = tmp_path / "crash.db"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(db)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None
    acked = []
    for line in proc.stdout:
        acked.append(line.strip())
        if len(acked) == 150:
            os.kill(proc.pid, signal.SIGKILL)
            break
    proc.wait()
    with ExperienceStore(str(db)) as store:
        stored = {o.uid for o in store.observations()}
    assert set(acked) <= stored
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()


def test_export_to_stdout(capsys, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    obs = embedded("standin").observations[:3]
    assert write_jsonl(obs, None) == 3
    lines = capsys.readouterr().out.splitlines()
    assert [json.loads(x)["uid"] for x in lines] == [o.uid for o in obs]


def test_the_options_name_every_embedded_experience() -> None:
    # The commands check --db against these names without loading the store.
    from selfassess.assess.experience.loading import EMBEDDED
    from selfassess.executive.options import EMBEDDED_NAMES

    assert tuple(EMBEDDED) == EMBEDDED_NAMES

