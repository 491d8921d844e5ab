"""Training, evaluations and executions in several worker processes (or on Ray): the same
observations, uid for uid, as one process, each episode committed whole as it ends, and a
cut-short store completed."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from conftest import document, need


def _uids(db: Path) -> set[str]:
    with sqlite3.connect(db) as con:
        return {r[0] for r in con.execute("SELECT uid FROM observations")}


def _episodes(db: Path) -> dict[str, int]:
    with sqlite3.connect(db) as con:
        return dict(con.execute("SELECT episode, count(*) FROM observations GROUP BY episode"))


def test_workers_give_the_sequential_observations(fetchit, fetchit_problem,  # type: ignore[no-untyped-def]
                                                   tmp_path: Path) -> None:
    from selfassess.assess.experience.sqlite import ExperienceStore
    from selfassess.assess.training.protocol import paper_protocol, train
    from selfassess.assess.training.standin import StandinWorld
    from selfassess.drake_arena.worlds import Worlds

    episodes = paper_protocol(fetches=3, assembles=2, parts=("screw1", "largegear"),
                              name="w")
    one = tmp_path / "one.db"
    with ExperienceStore(str(one)) as store:
        train(fetchit_problem, episodes, store, lambda rng, _t: StandinWorld(fetchit, rng),
              seed=3, source="standin")
    # A store holding part of the protocol (the first episodes, the last of them cut short
    # after one observation), completed by two workers: the same observations, each
    # episode whole.
    part = tmp_path / "part.db"
    with ExperienceStore(str(part)) as store, ExperienceStore(str(one)) as src:
        obs = sorted(src.observations(), key=lambda o: (o.episode, o.time))
        first = [o for o in obs if o.episode in {episodes[0].id, episodes[1].id}]
        cut = [o for o in obs if o.episode == episodes[2].id][:1]
        store.add_many(first + cut)
    seen: list[str] = []
    with ExperienceStore(str(part)) as store:
        ran = train(fetchit_problem, episodes, store, seed=3, source="standin", workers=2,
                    worlds=Worlds("standin"), progress=lambda ep, _r: seen.append(ep.id))
    assert sorted(seen) == sorted(ep.id for ep in episodes)  # each episode told once
    assert ran == len(episodes) - 2  # the cut-short one ran again
    assert _uids(part) == _uids(one)
    assert _episodes(part) == _episodes(one)


def test_train_command_takes_workers(tmp_path: Path) -> None:
    from selfassess.cli.main import cli

    args = ["train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
            "--parts", "screw2", "--seed", "4"]
    one = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "a.db")])
    two = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "b.db"), "--workers", "2"])
    assert one.exit_code == 0 and two.exit_code == 0, (one.output, two.output)
    assert _uids(tmp_path / "a.db") == _uids(tmp_path / "b.db")
    bad = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "c.db"), "--workers", "0"])
    assert bad.exit_code == 2 and "'--workers'" in bad.output
    assert not (tmp_path / "c.db").exists()


def test_episodes_on_a_local_ray_cluster(tmp_path: Path) -> None:
    """--ray auto with no cluster named starts one on this machine (Ray's own local
    cluster, two actors): the same observations as one process; and on a Ray already
    started, it runs there."""
    ray_module = need("ray", "ray")
    from selfassess.cli.main import cli

    args = ["train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
            "--parts", "smallgear", "--seed", "6"]
    one = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "a.db")])
    ray = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "b.db"), "--ray", "auto",
                                   "--workers", "2", "--json"])
    assert one.exit_code == 0 and ray.exit_code == 0, (one.output, ray.output)
    assert _uids(tmp_path / "a.db") == _uids(tmp_path / "b.db")
    assert len(_uids(tmp_path / "a.db")) >= 10
    assert not ray_module.is_initialized()  # the command started Ray, and shut it down
    # execute --ray on a Ray this process started (a local cluster): the same executions
    # as one process, and the Ray left running, as it is not the command's to shut down.
    ray_module.init(log_to_driver=False, include_dashboard=False)
    try:
        on_ray = _executed(tmp_path, "ray", *EXECUTE, "--ray", "auto", "--workers", "2")
        assert ray_module.is_initialized()
    finally:
        ray_module.shutdown()
    assert on_ray == _executed(tmp_path, "one", *EXECUTE)


EXECUTE = ("fetch(robot, largegear, caddy)", "--backend", "standin", "--episodes", "4",
           "--seed", "3")


def _stem(episode: str) -> str:
    """An execution's episode name without its stamp (``-YYYYmmddTHHMMSS-PID``)."""
    return episode.rsplit("-", 2)[0]


def _plain(data: Any) -> Any:
    """An execution's output without what the wall clock decides: the observations' times
    (and their uids, which hash them), the wall seconds, the stamp that ends each episode's
    name (the run's start time and process)."""
    if isinstance(data, dict):
        return {k: _plain(v) if k != "episode" else _stem(v)
                for k, v in data.items() if k not in ("time", "uid", "wall_seconds")}
    if isinstance(data, list):
        return [_plain(v) for v in data]
    return data


def _executed(tmp_path: Path, name: str, *args: str) -> tuple[Any, list[Any], list[Any]]:
    """``execute ARGS`` into NAME.db and NAME.jsonl: its --json document, its stored
    observations (every field a uid hashes but the time) and its --save-runs lines by
    episode, all :func:`_plain`, and the database each episode names checked and left
    out."""
    from selfassess.cli.main import cli

    db, runs = tmp_path / f"{name}.db", tmp_path / f"{name}.jsonl"
    result = CliRunner().invoke(cli, ["execute", *args, "--db", str(db), "--save-runs",
                                      str(runs), "--json"])
    assert result.exit_code == 0, result.output
    with sqlite3.connect(db) as con:
        stored = sorted((_stem(episode), *rest) for episode, *rest in con.execute(
            "SELECT episode, action, args, before, after, duration, source, path, tag, "
            "domain, fingerprint FROM observations"))
    assert len(_uids(db)) == len(stored) > 0
    lines = sorted(_plain([json.loads(line) for line in runs.read_text().splitlines()]),
                   key=lambda r: r["episode"])
    doc = _plain(document(result.stdout))
    for episode in doc.get("episodes", [doc]):
        assert episode.pop("recorded_into") == str(db)
    return doc, stored, lines


def test_execute_in_workers_gives_the_episodes_of_one_process(tmp_path: Path) -> None:
    one = _executed(tmp_path, "one", *EXECUTE)
    two = _executed(tmp_path, "two", *EXECUTE, "--workers", "2")
    assert two == one
    doc, _, lines = one
    # The document lists the episodes in order, whatever order the workers ended them in.
    assert [e["episode"] for e in doc["episodes"]] == [f"execute-standin-3-{i}"
                                                       for i in range(4)]
    assert len(lines) == 4 and {e["success"] for e in doc["episodes"]} == {True, False}


def test_execute_in_workers_recovers_as_one_process(tmp_path: Path) -> None:
    """Each worker builds the replanner and the re-assessment --replan-below reads as the
    command does: the same switch after the first action, the same plan from there."""
    args = ("fetch(robot, largegear, caddy)", "--backend", "standin", "--seed", "3",
            "--experience", "standin", "--recover", "replan", "--replan-below", "1",
            "--max-replans", "1", "--monitor-runs", "100")
    one = _executed(tmp_path, "one", *args)
    two = _executed(tmp_path, "two", *args, "--workers", "2")
    assert two == one
    [switch] = one[0]["switches"]
    assert switch["status"] == "found" and switch["step"] == 1


def test_execute_refuses_events_and_record_in_workers(tmp_path: Path) -> None:
    from selfassess.cli.main import cli

    args = ["execute", *EXECUTE, "--db", str(tmp_path / "x.db")]
    events = tmp_path / "events.jsonl"
    for extra, says in ((["--workers", "2", "--events", str(events)], "--events"),
                        (["--ray", "auto", "--events", str(events)], "--events"),
                        (["--workers", "2", "--record", str(tmp_path / "r.html")], "--record"),
                        (["--workers", "0"], "'--workers'")):
        result = CliRunner().invoke(cli, [*args, *extra])
        assert result.exit_code == 2 and says in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1, result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.drake
def test_drake_workers_give_the_sequential_observations(fetchit, fetchit_problem,  # type: ignore[no-untyped-def]
                                                        tmp_path: Path) -> None:
    need("drake", "pydrake")
    from selfassess.assess.experience.sqlite import ExperienceStore
    from selfassess.assess.training.protocol import Episode, train
    from selfassess.drake_arena.worlds import Worlds

    episodes = [Episode(f"d-{i}", i, "fetch(robot, screw1, caddy)") for i in range(3)]
    one, two = tmp_path / "one.db", tmp_path / "two.db"
    worlds = Worlds("drake")
    with ExperienceStore(str(one)) as store:
        train(fetchit_problem, episodes, store, worlds.maker(fetchit_problem), seed=8,
              source="drake")
    with ExperienceStore(str(two)) as store:
        train(fetchit_problem, episodes, store, seed=8, source="drake", workers=2,
              worlds=worlds)
    assert _uids(one) == _uids(two) and len(_uids(one)) >= 3


@pytest.mark.slow
@pytest.mark.drake
def test_evaluate_in_workers_gives_the_runs_of_one_process(tmp_path: Path) -> None:
    need("drake", "pydrake")
    import json

    from selfassess.cli.main import cli

    args = ["evaluate", "fetch(robot, screw1, caddy)", "--runs", "3", "--simulations", "200",
            "--posterior", "0", "--db", "standin", "--seed", "5", "--json"]
    one = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "one")])
    two = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "two"), "--workers", "2"])
    assert one.exit_code == 0 and two.exit_code == 0, (one.output, two.output)

    def runs(d: str) -> dict[str, dict[str, object]]:
        with open(tmp_path / d / "actual.jsonl", encoding="utf-8") as f:
            return {r["episode"]: {k: v for k, v in r.items() if k != "wall_seconds"}
                    for r in map(json.loads, f)}

    assert runs("one") == runs("two") and len(runs("one")) == 3

    def observed(d: str) -> set[tuple[object, ...]]:
        # An evaluation's observations carry the wall-clock time they were made (and their
        # uids with it): everything else must be the same.
        with sqlite3.connect(tmp_path / d / "eval.db") as con:
            return set(con.execute("SELECT action, args, before, after, duration, path, "
                                   "episode FROM observations"))

    assert observed("one") == observed("two") and len(observed("one")) >= 3


@pytest.mark.slow
@pytest.mark.drake
def test_drake_execute_in_workers_gives_the_episodes_of_one_process(tmp_path: Path) -> None:
    need("drake", "pydrake")
    args = ("fetch(robot, screw1, caddy)", "--episodes", "2", "--seed", "8")
    one = _executed(tmp_path, "one", *args)
    assert _executed(tmp_path, "two", *args, "--workers", "2") == one
    assert len(one[1]) >= 2


HELPERS = '''
import os, time


def init(d):
    return d


def sleepy(d, i):
    open(os.path.join(d, f"pid-{os.getpid()}"), "w").close()
    time.sleep(600)
'''


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


def test_workers_end_with_the_command_that_started_them(tmp_path: Path) -> None:
    """A command killed (SIGKILL) while its workers are in the middle of an item: the
    workers end too, within seconds, rather than finishing work nobody will receive."""
    import os
    import signal
    import subprocess
    import sys
    import time

    (tmp_path / "parallel_helpers.py").write_text(HELPERS)
    script = (f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
              "import parallel_helpers as h\n"
              "from selfassess.assess.training.parallel import run_parallel\n"
              f"run_parallel([0, 1], h.sleepy, lambda r: None, init=h.init, "
              f"initargs=({str(tmp_path)!r},), workers=2)\n")
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("pid-*"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        pids = [int(p.name[4:]) for p in tmp_path.glob("pid-*")]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
    finally:
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [p for p in pids if _alive(p)]
    for p in left:  # not left running on the machine when the assertion fails
        os.kill(p, signal.SIGKILL)
    assert not left
