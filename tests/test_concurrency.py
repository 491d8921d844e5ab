"""Two processes writing one experience database at once lose nothing, duplicate nothing,
and never surface "database is locked": one commits observation by observation (as a robot
executing does), the other imports in batches (as `selfassess experience import` does)."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

WRITER = """
import sys
from selfassess.assess.experience import ExperienceStore, Observation
from selfassess.domains.model import Atom
path, who, n, mode, tag = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
before = frozenset({Atom("at", ("robot", "screw1"))})
after = before | {Atom("see", ("robot", "screw1"))}
obs = [Observation("find", ("robot", "screw1"), before, after, 1.0 + i * 1e-6, None, tag,
                   "", f"{tag}-{i // 50}", "train") for i in range(n)]
with ExperienceStore(path) as s:
    if mode == "one":
        for o in obs:
            s.add(o)
    else:
        for k in range(0, n, 500):
            s.add_many(obs[k:k + 500])
print("done", who)
"""

N = 10_000


def run_two(db: Path, tags: tuple[str, str]) -> None:
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(db), who, str(N), mode, tag],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for who, mode, tag in (("robot", "one", tags[0]), ("import", "many", tags[1]))]
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
        assert "locked" not in err.lower() and out.startswith("done")


@pytest.mark.parametrize("overlap", [False, True])
def test_two_writers_at_once(tmp_path: Path, overlap: bool) -> None:
    db = tmp_path / "shared.db"
    # Distinct records: all 2 × N arrive. The same records from both: each is stored once.
    run_two(db, ("same", "same") if overlap else ("robot", "import"))
    with sqlite3.connect(db) as con:
        n, uids = con.execute("SELECT count(*), count(DISTINCT uid) FROM observations").fetchone()
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert n == uids == (N if overlap else 2 * N)
