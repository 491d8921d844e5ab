"""Monte-Carlo assessment with the reference interpreter over the learned-model world."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from selfassess.assess.interpreter import Interpreter, Mode, Outcome, Run, Target
from selfassess.assess.learning import Backoff, LearnedModel
from selfassess.domains.model import Action, Atom, apply


class ModelWorld:
    """A world that samples each primitive's outcome and duration from the learned model."""

    def __init__(self, model: LearnedModel, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self.backoffs: set[Backoff] = set()

    def execute(self, action: Action, args: tuple[str, ...], state: frozenset[Atom],
                path: str) -> Outcome:
        """Sample one joint outcome of the groups, apply it STRIPS-style, sample a duration."""
        m = self.model.model(action, args, state)
        self.backoffs.update(m.backoffs)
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
    """The runs of one Monte-Carlo assessment and the back-offs they used."""

    runs: tuple[Run, ...]
    backoffs: tuple[Backoff, ...]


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
    return Simulation(tuple(out), tuple(sorted(world.backoffs, key=str)))
