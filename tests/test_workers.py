"""Training in several worker processes: the same observations, uid for uid, as one
process, each episode committed whole as it ends, and a cut-short store completed."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import need


def _uids(db: Path) -> set[str]:
    with sqlite3.connect(db) as con:
        return {r[0] for r in con.execute("SELECT uid FROM observations")}


def _episodes(db: Path) -> dict[str, int]:
    with sqlite3.connect(db) as con:
        return dict(con.execute("SELECT episode, count(*) FROM observations GROUP BY episode"))


def test_workers_give_the_sequential_observations(fetchit, fetchit_problem,  # type: ignore[no-untyped-def]
                                                   tmp_path: Path) -> None:
    from selfassess.assess.experience import ExperienceStore
    from selfassess.assess.standin import StandinWorld
    from selfassess.assess.training import Worlds, paper_protocol, train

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
    cluster, two actors): the same observations as one process."""
    need("ray", "ray")
    from selfassess.cli.main import cli

    args = ["train", "--backend", "standin", "--fetches", "2", "--assembles", "1",
            "--parts", "smallgear", "--seed", "6"]
    one = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "a.db")])
    ray = CliRunner().invoke(cli, [*args, "--db", str(tmp_path / "b.db"), "--ray", "auto",
                                   "--workers", "2", "--json"])
    assert one.exit_code == 0 and ray.exit_code == 0, (one.output, ray.output)
    assert _uids(tmp_path / "a.db") == _uids(tmp_path / "b.db")
    assert len(_uids(tmp_path / "a.db")) >= 10


@pytest.mark.slow
@pytest.mark.drake
def test_drake_workers_give_the_sequential_observations(fetchit, fetchit_problem,  # type: ignore[no-untyped-def]
                                                        tmp_path: Path) -> None:
    need("drake", "pydrake")
    from selfassess.assess.experience import ExperienceStore
    from selfassess.assess.training import Episode, Worlds, train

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
