"""``selfassess run``: a fresh seed each run, an episode named by what determines it, a repeat
executed but not recorded twice, and each run's outputs kept in a directory of their own."""

from __future__ import annotations

import json
import os
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.domains import bundled_domain_dir
from selfassess.domains.identity import DomainTag
from selfassess.domains.model import Atom
from selfassess.executive.job import claim_run_dir, episode_id, point_latest

from conftest import document

START = frozenset({Atom("at", ("robot", "caddy"))})
TAG = DomainTag("fetchit", "0123456789abcdef")
STEPS = ["opengripper(robot)", "goto(robot, largegear, caddy)"]


def _id(seed: int = 3, steps: list[str] = STEPS, mode: str = "strict",
        recovery: tuple[object, ...] = ("none",), start: frozenset[Atom] = START) -> str:
    return episode_id(seed, steps, mode=mode, recovery=recovery, start=start, domain=TAG)


def test_an_episode_is_named_by_what_determines_it() -> None:
    assert re.fullmatch(r"run-s3-[0-9a-f]{12}", _id())
    assert _id() == _id()
    others = [_id(seed=4), _id(steps=STEPS[:1]), _id(mode="monitor"),
              _id(recovery=("replan", None, 3)), _id(start=frozenset())]
    assert len({_id(), *others}) == 1 + len(others)


def test_each_run_claims_a_new_directory_and_latest_follows(tmp_path: Path) -> None:
    parent = str(tmp_path / "out")
    first = claim_run_dir(parent, "run-s3-abc")
    (Path(first) / "report.json").write_text("{}", encoding="utf-8")
    second = claim_run_dir(parent, "run-s3-abc")
    assert (first, second) == (os.path.join(parent, "run-s3-abc"),
                               os.path.join(parent, "run-s3-abc-2"))
    assert (Path(first) / "report.json").exists()  # nothing earlier is overwritten
    latest = point_latest(parent, first)
    assert os.readlink(latest) == "run-s3-abc"  # relative: the tree can be moved
    point_latest(parent, second)
    assert os.readlink(latest) == "run-s3-abc-2"
    assert sorted(os.listdir(parent)) == ["latest", "run-s3-abc", "run-s3-abc-2"]


def test_the_store_knows_its_episodes(tmp_path: Path) -> None:
    with ExperienceStore(str(tmp_path / "x.db")) as store:
        assert not store.has_episode("run-s3-abc")
        store.add(Observation("opengripper", ("robot",), START, START, 1.0,
                              episode="run-s3-abc"))
        assert store.has_episode("run-s3-abc") and not store.has_episode("run-s3-ab")


# One step (the CI share of the drawn-seed test below: two whole runs of the main job, the
# Drake arena's set-up each time, but a one-action episode).
OPEN_GRIPPER = """; One step: open the gripper.
(define (problem open-gripper)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (gripper-open robot)))
"""


def test_a_drawn_seed_repeated_is_executed_but_not_recorded(tmp_path: Path) -> None:
    """A run without --seed draws one and says how to repeat it; the repeat executes the
    same episode, records nothing, and leaves the first run's outputs where they were."""
    problem = tmp_path / "open-gripper.pddl"
    problem.write_text(OPEN_GRIPPER, encoding="utf-8")
    _drawn_seed_repeated(tmp_path, str(problem))


@pytest.mark.slow
def test_a_drawn_seed_repeated_is_executed_but_not_recorded_fetch(tmp_path: Path) -> None:
    """The same, for the seven steps of fetching the large gear."""
    _drawn_seed_repeated(tmp_path, os.path.join(bundled_domain_dir(), "problems",
                                                "fetch-largegear.pddl"))


def _drawn_seed_repeated(tmp_path: Path, problem: str) -> None:
    exe = os.path.join(os.path.dirname(sys.executable), "selfassess")
    db = tmp_path / "experience.db"
    argv = [exe, "run", "--problem", problem, "-k", "2", "--runs", "200", "--no-replay",
            "--db", str(db)]

    def run(*extra: str) -> tuple[str, dict[str, object]]:
        out = subprocess.run([*argv, *extra], capture_output=True, text=True, check=True,
                             cwd=tmp_path).stdout
        return out, document((tmp_path / "selfassess-run" / "latest" / "report.json")
                             .read_text(encoding="utf-8"))

    def count() -> int:
        with sqlite3.connect(db) as con:
            return int(con.execute("SELECT count(*) FROM observations").fetchone()[0])

    out, first = run()
    m = re.search(r"seed (\d+) \(drawn; '--seed (\d+)' repeats this run\)", out)
    assert m is not None and m.group(1) == m.group(2) == str(first["seed"]), out
    assert first["recorded"] is True and first["episode"] == \
        f"run-s{first['seed']}-{str(first['episode']).rsplit('-', 1)[1]}"
    n = count()
    assert n == first["update"]["observations_after"]  # type: ignore[index]

    out, again = run("--seed", m.group(1))
    assert "(drawn" not in out
    said = f"episode {first['episode']} is already in the experience: this repeat is " \
           "executed but not recorded"
    assert out.count(said) == 2  # at step 3, and at step 4
    assert again["recorded"] is False and again["episode"] == first["episode"]
    assert count() == n  # nothing added twice
    same = ("success", "duration", "failure_location", "observations", "plan")
    assert {k: again["execution"][k] for k in same} == \
        {k: first["execution"][k] for k in same}  # type: ignore[index]
    runs = tmp_path / "selfassess-run"
    assert os.path.isfile(str(first["directory"]).replace("selfassess-run", str(runs), 1)
                          + "/report.json")
    # Beside the runs, the lock the runs held while they ran (executive/job.py).
    assert sorted(os.listdir(runs)) == sorted([".selfassess.lock", "latest",
                                               str(first["episode"]), f"{first['episode']}-2"])
    assert json.loads((runs / str(first["episode"]) / "report.json").read_text())["recorded"]


# What differs between two runs of one episode: where they wrote (the experience is named by
# its database), and the clock (an observation's uid is made with its time).
ELSEWHERE = frozenset({"database", "directory", "plan_file", "replay", "events", "timeline",
                       "experience", "wall_seconds", "seconds", "time", "uid"})


def _same_job(doc: object) -> object:
    if isinstance(doc, dict):
        return {k: _same_job(v) for k, v in doc.items() if k not in ELSEWHERE}
    if isinstance(doc, list):
        return [_same_job(v) for v in doc]
    return doc


def test_the_main_job_is_the_same_through_the_api_and_the_command(tmp_path: Path) -> None:
    """``selfassess.run_job`` and ``selfassess run`` are one job: with the same seed, each
    from a fresh database, the same report (but where each wrote, and the clock)."""
    problem = tmp_path / "open-gripper.pddl"
    problem.write_text(OPEN_GRIPPER, encoding="utf-8")
    exe = os.path.join(os.path.dirname(sys.executable), "selfassess")
    subprocess.run([exe, "run", "--problem", str(problem), "-k", "2", "--runs", "200",
                    "--no-replay", "--seed", "5", "--db", str(tmp_path / "cli.db"),
                    "--out", str(tmp_path / "cli")], capture_output=True, text=True,
                   check=True)
    by_cli = document((tmp_path / "cli" / "latest" / "report.json").read_text("utf-8"))
    code = ("import sys, json, selfassess\n"
            "done = selfassess.run_job(problem=sys.argv[1], k=2, runs=200, replay=False,\n"
            "                          seed=5, db=sys.argv[2], out_dir=sys.argv[3])\n"
            "print(json.dumps({'success': done.success, 'directory': done.directory}))\n")
    out = subprocess.run([sys.executable, "-c", code, str(problem), str(tmp_path / "api.db"),
                          str(tmp_path / "api")], capture_output=True, text=True,
                         check=True).stdout
    by_api = document((tmp_path / "api" / "latest" / "report.json").read_text("utf-8"))
    said = json.loads(out)
    assert said["success"] == by_api["execution"]["success"]
    assert os.path.samefile(said["directory"], tmp_path / "api" / "latest")
    assert by_api["recorded"] and by_api["seed"] == 5
    assert _same_job(by_api) == _same_job(by_cli)
