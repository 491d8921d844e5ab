"""The README's quickstart: its two commands stay what CI runs, and the main job runs."""

from __future__ import annotations

import os
import re
import shlex
import sqlite3
import subprocess
import sys

from conftest import document

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def quickstart() -> list[str]:
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        text = f.read()
    section = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.*?)\n```", section, re.S)


def test_two_commands() -> None:
    cmds = quickstart()
    assert len(cmds) == 2
    assert cmds[0].startswith("python3 -m venv .venv") and cmds[0].endswith("selfassess run")
    assert cmds[1].endswith("python -m pytest")


def test_ci_runs_the_readme_test_command() -> None:
    with open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8") as f:
        assert quickstart()[1] in f.read().splitlines()


def test_main_job_runs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The part of the first command that runs the main job, with this environment's
    # installed entry point (setting up a fresh venv is what CI's own install exercises),
    # with fewer candidates and simulations than the default to keep CI short.
    main_job = quickstart()[0].split("&&")[-1].strip()
    argv = shlex.split(main_job)
    assert argv[0].endswith("selfassess")
    exe = os.path.join(os.path.dirname(sys.executable), "selfassess")
    # A new user: no experience database yet, so the main job starts one from the embedded
    # training, in the user data directory.
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    env["XDG_DATA_HOME"] = str(tmp_path / "data")
    out = subprocess.run([exe, *argv[1:], "-k", "2", "--runs", "200"], capture_output=True,
                         text=True, check=True, env=env, cwd=tmp_path).stdout
    for step in range(1, 6):
        assert f"[{step}/5] " in out
    assert "stand-in" not in out
    run_dir = tmp_path / "selfassess-run"
    report = document((run_dir / "report.json").read_text(encoding="utf-8"))
    assert report["schema"] == "selfassess.run-report/1"
    assert len(report["ranking"]["plans"]) == 2
    # The chosen plan is the best ranked one, and only actions the arena executes.
    chosen = report["ranking"]["plans"][0]
    assert report["chosen"] == chosen["candidate"]
    assert not any(a.split("(")[0] in ("load-caddy", "place-onboard", "deliver-onboard")
                   for a in chosen["actions"])
    # The statistics were updated: the database holds the training and this run.
    db = report["database"]
    assert db.startswith(str(tmp_path / "data"))
    with sqlite3.connect(db) as con:
        (n,) = con.execute("SELECT count(*) FROM observations").fetchone()
    update = report["update"]
    assert update["observations_before"] == report["seeded"]
    assert n == update["observations_after"] == \
        report["seeded"] + report["execution"]["observations"]
    assert report["execution"]["observations"] >= 1
    assert 0.0 <= report["comparison"]["outcome_probability"] <= 1.0
    replay = (run_dir / "replay.html").read_text(encoding="utf-8")
    assert "<html" in replay.lower() and 'src="http' not in replay
    assert (run_dir / "ranking.html").stat().st_size > 0
    assert "dataset.tables" in (run_dir / "run.html").read_text(encoding="utf-8")  # self-check
    steps = [line for line in (run_dir / "plan.plan").read_text(encoding="utf-8").splitlines()
             if line.startswith("(")]  # the last line is its '; cost = N'
    assert len(steps) == len(chosen["actions"])
