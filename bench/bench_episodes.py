"""Training episodes per minute: one process, local worker processes, Ray's local cluster.

    python bench/bench_episodes.py [--episodes N] [--workers 2] [--task TASK]

Trains the same N seeded arena episodes (default: fetches of the large gear) into a fresh
database three or more ways in one run, one after the other: in this process (the
baseline), with ``--workers`` local processes, and on a local Ray cluster with as many
actors; it prints episodes per minute beside the baseline's, the wall time of each (start-up
included: what a user waits for) and checks that every way stored the same observations,
uid for uid. On a machine with as many cores as workers, N episodes in W workers cannot go
faster than W times one process; the start-up (each worker imports Drake and builds its
station) is paid once a worker.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import tempfile
import time

from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.training.protocol import Episode, train
from selfassess.drake_arena.worlds import Worlds


def uids(db: str) -> set[str]:
    """The uids a database holds."""
    with sqlite3.connect(db) as con:
        return {r[0] for r in con.execute("SELECT uid FROM observations")}


def main() -> None:
    """Run each way, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--task", default="fetch(robot, largegear, caddy)")
    ap.add_argument("--backend", default="drake", choices=("drake", "standin"))
    ap.add_argument("--no-ray", action="store_true")
    a = ap.parse_args()
    worlds = Worlds(a.backend)
    problem = worlds.load()
    episodes = [Episode(f"bench-{i:04d}", i, a.task) for i in range(a.episodes)]
    ways: list[tuple[str, dict[str, object]]] = [
        ("one process", {}), (f"{a.workers} local workers", {"workers": a.workers})]
    if not a.no_ray:
        ways.append((f"Ray local cluster, {a.workers} actors",
                     {"workers": a.workers, "ray": "auto"}))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, kw) in enumerate(ways):
            db = os.path.join(tmp, f"{i}.db")
            t0 = time.perf_counter()
            with ExperienceStore(db) as store:
                if kw:
                    train(problem, episodes, store, seed=2019, source=a.backend,
                          worlds=worlds, **kw)  # type: ignore[arg-type]
                else:
                    train(problem, episodes, store, worlds.maker(problem), seed=2019,
                          source=a.backend)
            wall = time.perf_counter() - t0
            rows.append((label, wall, uids(db)))
    base = rows[0][1]
    print(f"{a.episodes} episodes of {a.task} ({a.backend}), os.cpu_count() = {os.cpu_count()}")
    print(f"{'way':<32} {'wall s':>8} {'episodes/min':>13} {'× one process':>14} {'same uids':>10}")
    for label, wall, got in rows:
        print(f"{label:<32} {wall:>8.1f} {60 * a.episodes / wall:>13.2f} {base / wall:>14.2f} "
              f"{'yes' if got == rows[0][2] else 'NO':>10}")


if __name__ == "__main__":
    main()
