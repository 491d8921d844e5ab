"""Training: a protocol of episodes executed in a world (the Drake arena or the stand-in
model), every observation recorded as it finishes (``selfassess train``,
:func:`selfassess.train`). Interrupted, it resumes where it stopped: the store holds every
episode done, and an episode it holds is not run again."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal, TypeAlias

from selfassess.assess.kit import KIT
from selfassess.domains.errors import TaskError
from selfassess.domains.identity import domain_tag
from selfassess.executive.loading import load
from selfassess.executive.options import Backend

ProtocolName: TypeAlias = Literal["paper", "explore"]
SCHEMA = "selfassess.training/1"


class UnknownPart(TaskError):
    """A part to train with that the problem has not."""


@dataclass(frozen=True)
class Trained:
    """What a training did: how many of the protocol's episodes it ran (the rest were
    recorded before), and how many observations the database now holds."""

    backend: str
    protocol: str
    seed: int
    database: str
    episodes: int
    ran: int
    observations: int

    def to_json(self) -> dict[str, Any]:
        """``selfassess.training/1`` (docs/reference/json.md)."""
        return {"schema": SCHEMA, "backend": self.backend, "protocol": self.protocol,
                "seed": self.seed, "database": self.database, "episodes": self.episodes,
                "ran": self.ran, "already_recorded": self.episodes - self.ran,
                "observations": self.observations}


def train(db: str | os.PathLike[str], *, backend: Backend = "drake",
          protocol: ProtocolName = "paper", fetches: int = 25, assembles: int = 25,
          parts: Iterable[str] = KIT, seed: int = 2019, workers: int = 1,
          ray: str | None = None, domain: str | os.PathLike[str] | None = None,
          problem: str | os.PathLike[str] | None = None,
          progress: Callable[[int, int], None] | None = None) -> Trained:
    """Execute ``protocol`` (``paper``: fetch each part ``fetches`` times, then assemble
    ``assembles`` times; ``explore``: also ``fetches`` fetches of each part by each fetch
    variant) in ``backend``'s world, recording into ``db``; ``workers`` processes (or Ray
    actors at ``ray``) run episodes at once, with the same observations, uid for uid.
    ``progress(done, total)`` hears each episode end."""
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.rows import redact
    from selfassess.assess.training.protocol import protocol as make_protocol
    from selfassess.assess.training.protocol import train as run_training
    from selfassess.drake_arena.worlds import Worlds

    domain_path = os.fspath(domain) if domain is not None else None
    problem_path = os.fspath(problem) if problem is not None else None
    the_domain, the_problem = load(domain_path, problem_path)
    chosen = tuple(parts)
    for p in chosen:
        if not the_domain.is_subtype(the_problem.objects.get(p, ""), "part"):
            raise UnknownPart(f"unknown part '{p}'; parts: {', '.join(KIT)}")
    episodes = make_protocol(protocol, fetches=fetches, assembles=assembles,
                             episode_prefix=f"{protocol}-{backend}-{seed}", parts=chosen)
    if backend == "drake":
        from selfassess.domains.tasks import parse_task
        from selfassess.drake_arena.world import Arenas

        for task in sorted({ep.task for ep in episodes}):
            t = parse_task(task, the_problem)
            Arenas.check(the_domain, t.target, t.call.args)  # before anything runs
    worlds = Worlds(backend, domain_path and os.path.abspath(domain_path),
                    problem_path and os.path.abspath(problem_path))
    path = os.fspath(db)
    with open_store(path, domain=domain_tag(the_domain)) as store:
        count = [0]

        def tick(_ep: Any, _run: Any) -> None:
            count[0] += 1
            if progress is not None:
                progress(count[0], len(episodes))

        ran = run_training(the_problem, episodes, store, worlds.maker(the_problem), seed=seed,
                           source=backend, progress=tick, workers=workers, ray=ray,
                           worlds=worlds)
        total = store.count()
    return Trained(backend, protocol, seed, redact(path), len(episodes), ran, total)
