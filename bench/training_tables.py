"""What the arena did in a training database, by episode: docs/guides/arena.md's training tables.

    python bench/training_tables.py DB

reads the observations of the training protocol (``python -m selfassess.drake_arena.trained
--db DB``) and prints, as Markdown, for every task of the protocol: the episodes, how many
succeeded, and where the failures stopped: the action whose success condition failed (the
last one the episode recorded), or "next step" where every recorded step succeeded and the
next did not (its pre-condition did not hold, or the simulator faulted in it, which records
nothing). An episode succeeded when its last observation is the task's last step and that
step succeeded (the training's scripts have no retries).
"""

from __future__ import annotations

import argparse
import collections
from typing import Any

from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.domains.model import Action, Atom, binding_of, ground_conj
from selfassess.drake_arena.trained import episodes
from selfassess.drake_arena.worlds import Worlds


def failed(action: Action, args: tuple[str, ...], after: frozenset[Atom]) -> bool:
    """Whether a success group of ``action(args)`` does not hold in ``after``."""
    b = binding_of(action.params, args)
    return not all(lit.holds(after) for g in action.groups
                   for lit in ground_conj(g.literals, b))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db")
    args = ap.parse_args()
    problem = Worlds("drake").load()
    domain = problem.domain
    by_episode: dict[str, list[Any]] = collections.defaultdict(list)
    with ExperienceStore(args.db, create=False) as store:
        for o in store.observations():
            by_episode[o.episode].append(o)
    rows: dict[str, list[Any]] = {}
    for ep in episodes():
        obs = by_episode.get(ep.id)
        if not obs:
            continue
        row = rows.setdefault(f"{ep.id.split('-')[0]}: {ep.task}", [0, 0, collections.Counter()])
        row[0] += 1
        last = obs[-1]
        action = domain.actions[last.action]
        stop = last.action if failed(action, last.args, last.after) else None
        script = domain.scripts[ep.task.split("(", 1)[0]]
        if stop is None and last.path.startswith(f"{ep.task} / {len(script.body)}:"):
            row[1] += 1
        else:
            row[2][stop or "next step"] += 1
    print("| protocol and task | episodes | succeeded | where the failures stopped |")
    print("|---|---:|---:|---|")
    for name, (n, k, where) in rows.items():
        stops = ", ".join(f"{a} {c}" for a, c in where.most_common())
        print(f"| {name} | {n} | {k} | {stops} |")


if __name__ == "__main__":
    main()
