"""A write the disk cannot take (here: past a file-size limit, RLIMIT_FSIZE, which makes
every write beyond it fail as a full disk would) ends in one clear line and exit status 2,
with no partial record and the records committed before it intact."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from selfassess.cli.main import cli

LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails (EFBIG) instead of killing
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
from selfassess.cli.main import main
sys.argv = ["selfassess", "experience", "import", sys.argv[2], "--db", sys.argv[3]]
main()
"""


def test_import_onto_a_full_disk_writes_nothing_and_says_so(tmp_path: Path) -> None:
    everything = tmp_path / "all.jsonl"
    first = tmp_path / "first.jsonl"
    db = tmp_path / "x.db"
    runner = CliRunner()
    assert runner.invoke(cli, ["experience", "export", "--db", "standin", "--out",
                               str(everything)]).exit_code == 0
    lines = everything.read_text(encoding="utf-8").splitlines()
    first.write_text("\n".join(lines[:100]) + "\n", encoding="utf-8")
    assert runner.invoke(cli, ["experience", "import", str(first), "--db", str(db)]).exit_code == 0
    size = sum(p.stat().st_size for p in tmp_path.glob("x.db*"))
    # Room for a little more than what is there, far less than 4,683 records need.
    p = subprocess.run([sys.executable, "-c", LIMITED, str(size + 200_000), str(everything),
                        str(db)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    err = p.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith(f"selfassess: {db}:1:1: cannot write to the experience database")
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT count(*) FROM observations").fetchone()[0] == 100
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
