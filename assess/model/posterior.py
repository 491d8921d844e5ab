"""The posterior model: the learned model with its estimates drawn from what the experience allows
(the interval an assessment reports with ``posterior_draws``)."""

from __future__ import annotations

import numpy as np

from selfassess.assess.model.action import ActionModel, Key
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.ground import pre_set
from selfassess.domains.model import (
    Action,
    Atom,
)


class PosteriorModel:
    """One draw of every learned parameter from its posterior given the experience: a
    model the engines simulate with like a :class:`LearnedModel`.

    Success groups are drawn from their Beta posteriors, failure modes from Dirichlet
    posteriors over the counts seen, durations are bootstrap resamples of those observed.
    Each ground action's draw is made once, when first needed, so one draw is one
    consistent world.
    """

    def __init__(self, base: LearnedModel, rng: np.random.Generator) -> None:
        self.base = base
        self.domain = base.domain
        self.objects = base.objects
        self.rng = rng
        self._cache: dict[Key, ActionModel] = {}

    def model(self, action: Action, args: tuple[str, ...], state: frozenset[Atom]) -> ActionModel:
        """As :meth:`LearnedModel.model`, under this draw."""
        return self.model_of(action, args, pre_set(action, args, state))

    def model_of(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
                 ) -> ActionModel:
        """As :meth:`LearnedModel.model_of`, under this draw."""
        key = (action.name, args, piset)
        m = self._cache.get(key)
        if m is None:
            m = self._cache[key] = self.base._build(action, args, piset, self.rng)
        return m

    def drawn(self) -> dict[Key, ActionModel]:
        """The ground actions drawn so far under this draw, by (action, args, disjuncts)."""
        return dict(self._cache)
