"""A database password never leaves the command that was given it: every command that takes
``--db`` is run against a PostgreSQL URL that carries a planted password (``user:PW@`` and
``?password=PW``), and neither its output, its errors nor any file it writes holds it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from selfassess.domains import bundled_domain_dir

SECRET = "Pl4nted-s3cret"
FETCH = "fetch(robot, largegear, caddy)"
OPEN_GRIPPER = """(define (problem open-gripper)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (gripper-open robot)))
"""


def _with_password(url: str, form: str) -> str:
    scheme, rest = url.split("://", 1)
    if form == "userinfo":
        who, _, where = rest.partition("@")
        return f"{scheme}://{who}:{SECRET}@{where}"
    return f"{url}?password={SECRET}"


def _run(work: Path, *argv: str, ok: bool = True) -> str:
    exe = os.path.join(os.path.dirname(sys.executable), "selfassess")
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    done = subprocess.run([exe, *argv], capture_output=True, text=True, cwd=work, env=env,
                          timeout=600)
    assert (done.returncode == 0) == ok, (argv, done.stdout[-2000:], done.stderr[-2000:])
    return done.stdout + done.stderr


def _written(work: Path) -> str:
    """Every file under ``work``, as text where it is text."""
    out = []
    for path in work.rglob("*"):
        if path.is_file() and path.suffix not in (".db", ".png"):
            out.append(path.read_bytes().decode("utf-8", "replace"))
    return "\n".join(out)


def test_no_command_shows_the_password(postgres_url: str, tmp_path: Path) -> None:
    url = _with_password(postgres_url, "userinfo")
    said = [
        _run(tmp_path, "train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
             "--parts", "screw1", "--db", url),
        _run(tmp_path, "train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
             "--parts", "screw1", "--db", url, "--json"),
        _run(tmp_path, "experience", "export", "--db", url, "--out", "out.jsonl", "--json"),
        _run(tmp_path, "experience", "import", "out.jsonl", "--db", url),
        _run(tmp_path, "experience", "import", "out.jsonl", "--db", url, "--json"),
        _run(tmp_path, "experience", "summary", "--db", url),
        _run(tmp_path, "experience", "summary", "--db", url, "--json", "--verify"),
        _run(tmp_path, "experience", "diagnose", "--db", url, "--json"),
        _run(tmp_path, "execute", "fetch(robot, screw1, caddy)", "--backend", "standin",
             "--db", url, "--save-runs", "runs.jsonl", "--events", "events.jsonl"),
        _run(tmp_path, "execute", "fetch(robot, screw1, caddy)", "--backend", "standin",
             "--seed", "1", "--db", url, "--json"),
        _run(tmp_path, "explain", "runs.jsonl", "--db", url),
        _run(tmp_path, "explain", "runs.jsonl", "--db", url, "--json"),
        _run(tmp_path, "plan", "-k", "1", "--db", url, "--json"),
        # A database that is not there: the error names it, without the password.
        _run(tmp_path, "assess", FETCH, "--db", url.replace("/test_", "/missing_"),
             ok=False),
    ]
    assert not [s for s in said if SECRET in s]
    assert SECRET not in _written(tmp_path)


def test_a_password_parameter_is_masked_too(postgres_url: str, tmp_path: Path) -> None:
    """``?password=PW``: the same redaction, in a line, a document and an error."""
    url = _with_password(postgres_url, "parameter")
    said = [
        _run(tmp_path, "train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
             "--parts", "screw1", "--db", url),
        _run(tmp_path, "experience", "summary", "--db", url, "--json"),
        _run(tmp_path, "execute", "fetch(robot, screw1, caddy)", "--backend", "standin",
             "--db", url, "--json"),
        _run(tmp_path, "assess", FETCH, "--db", url.replace("/test_", "/missing_"),
             ok=False),
    ]
    assert not [s for s in said if SECRET in s]
    assert "password=***" in said[0]


@pytest.mark.drake
def test_the_main_job_shows_no_password(postgres_url: str, tmp_path: Path) -> None:
    """``run`` records into the URL (its lines, report.json, the events and pages) and
    ``evaluate`` learns from it: neither shows the password."""
    problem = tmp_path / "open-gripper.pddl"
    problem.write_text(OPEN_GRIPPER, encoding="utf-8")
    url = _with_password(postgres_url, "userinfo")
    said = [
        _run(tmp_path, "run", "--problem", str(problem), "-k", "1", "--runs", "200",
             "--no-replay", "--seed", "3", "--db", url),
        _run(tmp_path, "run", "--problem", str(problem), "-k", "1", "--runs", "200",
             "--no-replay", "--seed", "3", "--db", url, "--json"),
        _run(tmp_path, "evaluate", "--plan", str(tmp_path / "selfassess-run" / "latest" /
                                                   "plan.plan"),
             "--problem", str(problem), "--runs", "1", "--simulations", "200",
             "--posterior", "0", "--db", url, "--out", "eval"),
        _run(tmp_path, "assess", FETCH, "--db", url, "--json", "--problem",
             os.path.join(bundled_domain_dir(), "problems", "fetch-largegear.pddl")),
        _run(tmp_path, "ask", "How likely am I to fetch the large gear?", "--db", url),
        _run(tmp_path, "report", "--db", url, "--runs", "200", "--json"),
        _run(tmp_path, "rank", "-k", "1", "--runs", "100", "--db", url),
    ]
    assert not [s for s in said if SECRET in s]
    assert SECRET not in _written(tmp_path)
