"""The README's quickstart: its two commands stay what CI runs; its examples print what the
README shows (made by tests/helpers/readme_examples.py), and the main job's writes what it says."""

from __future__ import annotations

import base64
import os
import re
import shlex
import sqlite3

from readme_examples import examples, execute, masked, readme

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


def _example(name: str) -> tuple[str, str]:
    """The README's example of ``selfassess NAME``: its command and its block."""
    (found,) = [(c, b) for c, b in examples(readme()) if shlex.split(c)[1] == name]
    return found


def test_the_examples_are_marked() -> None:
    assert sorted(shlex.split(c)[1] for c, _ in examples(readme())) == ["ask", "run"]


def test_the_ask_example_prints_what_the_readme_shows(tmp_path) -> None:  # type: ignore[no-untyped-def]
    command, block = _example("ask")
    assert masked(execute(command, str(tmp_path))) == masked(block)


def test_main_job_runs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The README's example of the main job, run as a new user would
    # (tests/helpers/readme_examples.py:
    # no database of their own, a fresh one named); it prints what the README shows, times
    # aside, and writes what it says.
    command, block = _example("run")
    assert masked(execute(command, str(tmp_path))) == masked(block)
    runs = tmp_path / "selfassess-run"
    run_dir = runs / "latest"
    report = document((run_dir / "report.json").read_text(encoding="utf-8"))
    assert report["schema"] == "selfassess.run-report/1"
    assert report["seed"] == int(shlex.split(command)[shlex.split(command).index("--seed") + 1])
    assert report["recorded"] is True
    assert os.readlink(runs / "latest") == report["episode"]
    assert len(report["ranking"]["plans"]) == 5
    # The chosen plan is the best ranked one, and only actions the arena executes.
    chosen = report["ranking"]["plans"][0]
    assert report["chosen"] == chosen["candidate"]
    assert not any(a.split("(")[0] in ("load-caddy", "place-onboard", "deliver-onboard")
                   for a in chosen["actions"])
    # The statistics were updated: the database holds the training and this run.
    db = report["database"]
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
    assert _camera_set(replay)
    assert (run_dir / "ranking.html").stat().st_size > 0
    assert "dataset.tables" in (run_dir / "run.html").read_text(encoding="utf-8")  # self-check
    steps = [line for line in (run_dir / "plan.plan").read_text(encoding="utf-8").splitlines()
             if line.startswith("(")]  # the last line is its '; cost = N'
    assert len(steps) == len(chosen["actions"])


def _camera_set(replay: str) -> bool:
    """Whether the replay places the camera: Meshcat's StaticHtml keeps each command as a
    base64 msgpack payload; SetCameraPose is a 'set_property' of the default camera's
    'position' and a 'set_target'."""
    payloads = [base64.b64decode(p) for p in
                re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", replay)]
    return any(b"/Cameras/default/rotated/<object>" in p and b"position" in p
               for p in payloads) and any(b"set_target" in p for p in payloads)
