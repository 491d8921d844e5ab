"""The worlds episodes run in, by backend name: the Drake arena or the stand-in model.

:class:`Worlds` names them only (a backend and two files), so it can be sent to a worker
process, which builds what its worlds need once (a Drake arena's stations), not once an
episode; it is the :class:`~selfassess.assess.training.protocol.WorldSource` training takes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from selfassess.assess.engines.interpreter import World
from selfassess.domains.model import Problem
from selfassess.domains.tasks import Task


@dataclass(frozen=True)
class Worlds:
    """How a process makes the worlds of its episodes, by name only (so that it can be sent
    to a worker process): ``backend`` 'drake' (the arena) or 'standin', and the domain and
    problem files (None: the bundled FetchIt! domain and its default problem). A process
    builds what its worlds need once (:meth:`maker`), not once an episode."""

    backend: str
    domain_path: str | None = None
    problem_path: str | None = None

    def load(self) -> Problem:
        """The problem (and through it the domain) the episodes run on."""
        from selfassess.domains import bundled_domain_dir, load_domain, load_problem

        domain = load_domain(self.domain_path or bundled_domain_dir())
        path = self.problem_path or domain.default_problem
        if path is None:
            raise ValueError("the domain names no default problem; give a problem file")
        return load_problem(domain, path)

    def maker(self, problem: Problem | None = None
              ) -> Callable[[np.random.Generator, Task], World]:
        """``make_world(rng, task)`` for this process: a Drake arena's stations are built
        on first use and reused for every later episode."""
        problem = problem or self.load()
        domain = problem.domain
        if self.backend == "drake":
            from selfassess.drake_arena.world import Arenas

            arenas = Arenas(domain)
            init = problem.init

            def drake_world(rng: np.random.Generator, task: Task) -> World:
                return cast(World, arenas.episode(task.target, task.call.args, init,
                                                  rng).world)
            return drake_world
        from selfassess.assess.training.standin import StandinWorld

        def standin_world(rng: np.random.Generator, _task: Task) -> World:
            return StandinWorld(domain, rng)
        return standin_world
