"""Train in the Drake arena and write the experience as a data file with its provenance.

    python -m selfassess.drake_arena.trained --db paper.db [--out-dir assess/data]

runs (or resumes: the database keeps every episode done) the paper's training protocol in
the arena, seed 2019: fetch each part 25 times, then assemble 25 times; then, so that the
alternatives a planner chooses between have experience of their own, 25 fetches of each
part by each fetch variant the arena can execute (top grasp, long routes, the pickup that
grasps by itself); then 25 more fetches of each part and 25 assemblies with the caddy on
the tray (arena 4). ``--workers N`` runs episodes in N processes (the same observations,
uid for uid). It writes
``arena_experience.jsonl.gz`` with ``arena_experience.json`` beside it (seed, protocol,
arena version, command, observation count, the simulated and wall time the episodes took,
SHA-256 of the data). Episodes are seeded one by one, so the same code gives the same data.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

from selfassess.assess.experience.loading import write_experience
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.kit import KIT
from selfassess.assess.training.protocol import Episode, protocol, train
from selfassess.domains.identity import domain_tag
from selfassess.drake_arena import ARENA_VERSION
from selfassess.drake_arena.worlds import Worlds

SEED = 2019
FETCHES = 25
ASSEMBLES = 25
PROTOCOL = "paper"
VARIANTS = ("fetch-top", "fetch-long", "fetch-direct")
# Arena 4: more side-grasp fetches, where the evaluation showed a tail the first 25 did not
# (the small gear dropped from a side grasp 9 times in 73 carries against 1 in 70 in
# training), and the caddy taken along on the tray.
MORE_FETCHES = 25
ONBOARD = 25
DATA = "arena_experience.jsonl.gz"
PROVENANCE = "arena_experience.json"
COMMAND = "python -m selfassess.drake_arena.trained --db DB --out-dir assess/data"


def episodes() -> list[Episode]:
    """The paper's protocol, then the fetch variants.

    The variant episodes come after the paper's and are numbered on from them, so the
    paper's episodes keep their numbers and seeds (a database trained on the paper's
    protocol alone resumes into this one), and no two episodes share a seed.
    """
    paper = protocol(PROTOCOL, fetches=FETCHES, assembles=ASSEMBLES,
                     episode_prefix=f"{PROTOCOL}-drake-{SEED}")
    tasks = [f"{script}(robot, {part}, caddy)" for script in VARIANTS for part in KIT
             for _ in range(FETCHES)]
    out = paper + [Episode(f"variants-drake-{SEED}-{i:05d}", len(paper) + i, t)
                   for i, t in enumerate(tasks)]
    more = [f"fetch(robot, {part}, caddy)" for part in KIT for _ in range(MORE_FETCHES)]
    more += ["assemble-onboard(robot, caddy)"] * ONBOARD
    return out + [Episode(f"arena4-drake-{SEED}-{i:05d}", len(out) + i, t)
                  for i, t in enumerate(more)]


def _progress(total: int) -> Any:
    count = [0]

    def tick(ep: Episode, run: Any) -> None:
        count[0] += 1
        if run is not None:  # a long training says where it is, one line an episode
            verdict = "success" if run.success else "failure"
            print(f"episode {count[0]}/{total} {ep.task}: {verdict}, {run.duration:.1f} s",
                  file=sys.stderr, flush=True)
    return tick


def generate(db: str, out_dir: str, workers: int = 1) -> dict[str, Any]:
    """Train (resuming what ``db`` holds, in ``workers`` processes), then write the data
    file and its provenance."""
    worlds = Worlds("drake")
    problem = worlds.load()
    domain = problem.domain
    todo = episodes()
    t0 = time.perf_counter()
    with ExperienceStore(db, domain=domain_tag(domain)) as store:
        ran = train(problem, todo, store, None if workers > 1 else worlds.maker(problem),
                    seed=SEED, source="drake", progress=_progress(len(todo)),
                    workers=workers, worlds=worlds)
        observations = store.observations()
    wall = time.perf_counter() - t0
    provenance: dict[str, Any] = {
        "label": f"the Drake FetchIt! arena (version {ARENA_VERSION}), paper protocol, "
                 "fetch variants, more fetches and assemblies on the tray",
        "standin": False,
        "world": "selfassess.drake_arena.world.ArenaWorld",
        "arena_version": ARENA_VERSION,
        # The records carry no domain of their own: the whole file is this domain's.
        "domain": domain_tag(domain).to_json(),
        "protocol": {"name": f"{PROTOCOL}, then fetch variants, then more fetches and the "
                             "assemblies on the tray",
                     "fetches_per_part": FETCHES, "assemblies": ASSEMBLES,
                     "variants": list(VARIANTS), "variant_fetches_per_part": FETCHES,
                     "more_fetches_per_part": MORE_FETCHES,
                     "onboard_assemblies": ONBOARD},
        "seed": SEED,
        "episodes": len(todo),
        "observations": len(observations),
        "simulated_seconds": round(sum(o.duration for o in observations), 1),
        "episodes_run_by_this_command": ran,
        "wall_seconds_of_this_command": round(wall, 1),
        "command": COMMAND,
    }
    return write_experience(observations, out_dir, "arena_experience", provenance)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: train and write the data file and its provenance."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True, help="training database (resumes what it holds)")
    ap.add_argument("--out-dir", default=os.path.join("assess", "data"))
    ap.add_argument("--workers", type=int, default=1,
                    help="episodes in this many processes at once (default 1)")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers must be at least 1, not {args.workers}")
    prov = generate(args.db, args.out_dir, args.workers)
    print(json.dumps(prov, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
