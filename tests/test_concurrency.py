"""Two processes writing one experience database at once lose nothing, duplicate nothing,
and never surface "database is locked": one commits observation by observation (as a robot
executing does), the other imports in batches (as `selfassess experience import` does).
Against both stores (an SQLite file, a PostgreSQL database); the statistics kept in each
transaction equal a recount afterwards."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import pytest

from selfassess.assess.experience.databases import open_store

WRITER = """
import sys
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.databases import open_store
from selfassess.domains.model import Atom
path, who, n, mode, tag = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
before = frozenset({Atom("at", ("robot", "screw1"))})
after = before | {Atom("see", ("robot", "screw1"))}
obs = [Observation("find", ("robot", "screw1"), before, after, 1.0 + i * 1e-6, None, tag,
                   "", f"{tag}-{i // 50}", "train") for i in range(n)]
with open_store(path) as s:
    if mode == "one":
        for o in obs:
            s.add(o)
    else:
        for k in range(0, n, 500):
            s.add_many(obs[k:k + 500])
print("done", who)
"""

N = 10_000
# The PostgreSQL store's writers do not wait for each other (tests/helpers/fleet.py runs eight under
# faults): fewer records keep its share of the suite small.
N_POSTGRES = 2_000


def run_two(db: str, tags: tuple[str, str], n: int) -> None:
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, db, who, str(n), mode, tag],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for who, mode, tag in (("robot", "one", tags[0]), ("import", "many", tags[1]))]
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
        assert "locked" not in err.lower() and out.startswith("done")


@pytest.mark.parametrize("overlap", [False, True])
def test_two_writers_at_once(store_db: str, overlap: bool) -> None:
    # Distinct records: all 2 × N arrive. The same records from both: each is stored once.
    n = N_POSTGRES if store_db.startswith("postgresql") else N
    run_two(store_db, ("same", "same") if overlap else ("robot", "import"), n)
    with open_store(store_db, create=False) as store:
        uids = [o.uid for o in store.observations()]
        checked = store.verify()
    assert len(uids) == len(set(uids)) == (n if overlap else 2 * n)
    assert checked.ok and checked.records == len(uids)
    if not store_db.startswith("postgresql"):
        with sqlite3.connect(store_db) as con:
            assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
