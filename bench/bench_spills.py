"""Spills in recorded assemblies: what each place did to the parts already in the caddy, and
how each deliver ended, database beside database.

    selfassess execute "assemble(robot, caddy)" --episodes 20 --seed 7 --db before.db
    ... (change the arena) ...
    selfassess execute "assemble(robot, caddy)" --episodes 20 --seed 7 --db after.db
    python bench/bench_spills.py before.db after.db

Everything is read off the recorded atoms, not off the domain's success groups, so that
databases recorded under two versions of the domain are counted alike: a place knocked a
part out when a part ``in`` the caddy before it is not after it; a deliver succeeded when
the caddy is ``on`` the inspection table, the robot ``at`` the inspection station and
nothing ``spilled``; it spilled *before* it began when its before-state already showed a
part missing (``spilled``, as the domain had it until spills were charged to the action
that caused them), *during* it when a part in the caddy before it is not after it.
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Iterable

from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.domains.model import Atom

ROWS = ("episodes", "assemble succeeded", "places", "places whose part missed the caddy",
        "places that knocked a part out", "delivers", "deliver succeeded",
        "deliver: spilled before it began", "deliver: spilled during it",
        "deliver: base off-station", "deliver: caddy not grasped", "deliver: caddy off the table")


def inside(atoms: Iterable[Atom]) -> set[str]:
    """The parts an observation's state has in the caddy."""
    return {a.args[0] for a in atoms if a.pred == "in"}


def count(observations: list[Observation]) -> tuple[collections.Counter[str],
                                                     collections.Counter[str]]:
    """The rows' counts, and how often each place knocked which part out."""
    rows: collections.Counter[str] = collections.Counter()
    knocks: collections.Counter[str] = collections.Counter()
    episodes = {o.episode for o in observations}
    rows["episodes"] = len(episodes)
    for o in observations:
        lost = inside(o.before) - inside(o.after)
        if o.action == "place":
            rows["places"] += 1
            if o.args[1] not in inside(o.after):
                rows["places whose part missed the caddy"] += 1
            if lost:
                rows["places that knocked a part out"] += 1
                knocks[f"place({o.args[1]}) knocked out {', '.join(sorted(lost))}"] += 1
        elif o.action == "deliver":
            rows["delivers"] += 1
            after = {(a.pred, a.args) for a in o.after}
            spilled = ("spilled", ("caddy",))
            on = ("on", ("caddy", "inspection")) in after
            there = ("at", ("robot", "inspection")) in after
            if on and there and spilled not in after:
                rows["deliver succeeded"] += 1
                if len(inside(o.after)) == 6:
                    rows["assemble succeeded"] += 1
            elif any(a.pred == "spilled" for a in o.before):
                rows["deliver: spilled before it began"] += 1
            elif lost:
                rows["deliver: spilled during it"] += 1
            elif ("at", ("robot", "caddy")) in after:
                rows["deliver: caddy not grasped"] += 1
            elif not there:
                rows["deliver: base off-station"] += 1
            else:
                rows["deliver: caddy off the table"] += 1
    return rows, knocks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("db", nargs="+", help="experience databases of assemble episodes")
    args = ap.parse_args()
    counted = []
    for db in args.db:
        with ExperienceStore(db, create=False) as store:
            counted.append(count(store.observations()))
    width = max(len(r) for r in ROWS)
    print(f"{'':<{width}} " + " ".join(f"{d[-24:]:>24}" for d in args.db))
    for row in ROWS:
        print(f"{row:<{width}} " + " ".join(f"{c[row]:>24}" for c, _ in counted))
    for db, (_, knocks) in zip(args.db, counted, strict=True):
        for what, n in sorted(knocks.items()):
            print(f"{db}: {what}: {n}")


if __name__ == "__main__":
    main()
