"""Monte-Carlo assessment over the learned-model world: the reference interpreter one run at a
time (:func:`simulate`), or the vectorized engine many at once (:func:`simulate_vector`).

Both give a simulation with the same reading: each run's outcome and duration as arrays,
each run as a :class:`~selfassess.assess.engines.interpreter.RunRecord`, and the back-offs used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from selfassess.assess.engines.interpreter import Interpreter, Mode, Outcome, Run, Target, location
from selfassess.assess.engines.vector import VectorEngine, VectorRuns
from selfassess.assess.model.durations import Backoff
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import Borrow
from selfassess.domains.model import Action, Atom, Grounded, apply

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import RunRecord


class ModelWorld:
    """A world that samples each primitive's outcome and duration from the learned model."""

    def __init__(self, model: LearnedModel, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self.backoffs: set[Backoff] = set()
        self.borrowed: set[Borrow] = set()

    def execute(self, action: Action, args: tuple[str, ...], state: frozenset[Atom],
                path: str) -> Outcome:
        """Sample one joint outcome of the groups, apply it STRIPS-style, sample a duration."""
        m = self.model.model(action, args, state)
        self.backoffs.update(m.backoffs)
        self.borrowed.update(m.borrowed)
        u = self.rng.random()
        acc = 0.0
        branch = m.branches[-1]
        for br in m.branches:
            acc += br.prob
            if u < acc:
                branch = br
                break
        for lits in branch.updates:
            state = apply(state, lits)
        return Outcome(state, m.durations[branch.label].draw(self.rng), branch.groups_ok,
                       branch.modes)


@dataclass(frozen=True)
class Simulation:
    """The runs of one Monte-Carlo assessment by the reference interpreter (each with its
    trace) and the back-offs they used."""

    runs: tuple[Run, ...]
    backoffs: tuple[Backoff, ...]
    borrowed: tuple[Borrow, ...] = ()

    def outcomes(self) -> tuple[np.ndarray, np.ndarray]:
        """Each run's success (bool) and duration (s)."""
        return (np.array([r.success for r in self.runs], dtype=bool),
                np.array([r.duration for r in self.runs], dtype=float))

    def records(self, task: str) -> list[RunRecord]:
        """Each run as a runs-file record."""
        from selfassess.assess.engines.interpreter import RunRecord

        return [RunRecord.of(task, r) for r in self.runs]


@dataclass(frozen=True)
class VectorSimulation:
    """The runs of one Monte-Carlo assessment by the vectorized engine, as arrays."""

    vector: VectorRuns
    backoffs: tuple[Backoff, ...]
    borrowed: tuple[Borrow, ...] = ()

    def outcomes(self) -> tuple[np.ndarray, np.ndarray]:
        """Each run's success (bool) and duration (s)."""
        return self.vector.success, self.vector.duration

    def records(self, task: str) -> list[RunRecord]:
        """Each run as a runs-file record."""
        from selfassess.assess.engines.interpreter import RunRecord

        v = self.vector
        where = [location(p) for p in v.paths]
        return [RunRecord(task, bool(ok), float(d), "success" if ok else where[s],
                          "success" if ok else where[r])
                for ok, d, s, r in zip(v.success.tolist(), v.duration.tolist(),
                                       v.stop.tolist(), v.root.tolist(), strict=True)]


def simulate_vector(model: LearnedModel, target: Target, args: tuple[str, ...],
                    state: frozenset[Atom], *, runs: int, seed: int, mode: Mode,
                    progress: Callable[[int], None] | None = None,
                    common_random_numbers: bool = False,
                    ground: Grounded | None = None) -> VectorSimulation:
    """Run the task ``runs`` times from ``state`` with the vectorized engine; same seed,
    same runs. ``common_random_numbers``: key the draws by ground action (strict), to pair
    the runs of plans compared with each other."""
    v = VectorEngine(model, target, args, state, mode,
                     common_random_numbers=common_random_numbers,
                     ground=ground).run(runs, seed, progress)
    return VectorSimulation(v, v.backoffs, v.borrowed)


def simulate(model: LearnedModel, target: Target, args: tuple[str, ...],
             state: frozenset[Atom], *, runs: int, seed: int, mode: Mode,
             progress: Callable[[int], None] | None = None) -> Simulation:
    """Run the task ``runs`` times from ``state``; same seed, same runs."""
    if runs < 1:
        raise ValueError("runs must be at least 1")
    world = ModelWorld(model, np.random.default_rng(seed))
    interp = Interpreter(model.domain, world, mode=mode)
    out = []
    for i in range(runs):
        out.append(interp.run(target, args, state))
        if progress is not None:
            progress(i + 1)
    return Simulation(tuple(out), tuple(sorted(world.backoffs, key=str)),
                      tuple(sorted(world.borrowed, key=str)))
