"""Regenerate the embedded stand-in experience (``--db standin``) and its provenance.

    python -m selfassess.assess.training.standin_data [--out-dir DIR]

executes the ``explore`` training protocol against the stand-in stochastic world
(:mod:`selfassess.assess.training.standin`), seed 2019: the paper's protocol (fetch each part 25
times, then assemble 25 times) with, before the assemblies, 25 fetches of each part by each fetch
variant (top grasp, long routes, direct pickup) and, after the assemblies, 25 assemblies with the
caddy on board. It writes ``standin_experience.jsonl.gz`` and ``standin_experience.json``
(provenance: seed, protocol, world, command, observation count, SHA-256 of the data). The same code
and seed give the same bytes; a test checks the shipped file against a fresh run.

The stand-in is not the default (that is the training in the Drake arena): it is the fast,
documented world the tests and examples use where a physical episode would be too slow.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from typing import Any

from selfassess.assess.experience.loading import write_experience
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.training.protocol import VARIANTS, protocol, train
from selfassess.assess.training.standin import LABEL, StandinWorld
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.identity import domain_tag

SEED = 2019
FETCHES = 25
ASSEMBLES = 25
PROTOCOL = "explore"
COMMAND = "python -m selfassess.assess.training.standin_data --out-dir assess/data"


def generate(out_dir: str) -> dict[str, Any]:
    """Train on the stand-in world and write the data file and its provenance."""
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    episodes = protocol(PROTOCOL, fetches=FETCHES, assembles=ASSEMBLES,
                        episode_prefix=f"{PROTOCOL}-standin-{SEED}")
    with tempfile.TemporaryDirectory() as tmp:
        db = os.path.join(tmp, "train.db")
        with ExperienceStore(db) as store:
            train(problem, episodes, store, lambda rng, _task: StandinWorld(domain, rng),
                  seed=SEED, source="standin")
            observations = store.observations()
    provenance: dict[str, Any] = {
        "label": LABEL,
        "standin": True,
        "world": "selfassess.assess.training.standin.StandinWorld",
        "protocol": {"name": PROTOCOL, "fetches_per_part_and_script": FETCHES,
                     "fetch_scripts": ["fetch", *VARIANTS], "assembles": ASSEMBLES,
                     "assemble_scripts": ["assemble", "assemble-onboard"],
                     "semantics": "strict"},
        "seed": SEED,
        # The records carry no domain of their own: the whole file is this domain's.
        "domain": domain_tag(domain).to_json(),
        "problem": "problems/assemble.pddl",
        "observations": len(observations),
        "episodes": len(episodes),
        "command": COMMAND,
    }
    return write_experience(observations, out_dir, "standin_experience", provenance)


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    data = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data")
    parser.add_argument("--out-dir", default=data)
    args = parser.parse_args()
    os.makedirs(args.out_dir, exist_ok=True)
    prov = generate(args.out_dir)
    print(f"wrote {prov['observations']} observations to {args.out_dir} (sha256 "
          f"{str(prov['sha256'])[:12]}...)")


if __name__ == "__main__":
    main()
