"""What the learned model says one ground action will do: its joint outcomes (branches) with
their probabilities and state changes, their durations, and what was backed off or borrowed
to say it; and the keys the model's counts are kept under."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfassess.assess.model.durations import (
    Backoff,
    Durations,
)
from selfassess.assess.model.pooling import (
    Borrow,
)
from selfassess.domains.model import (
    Conj,
)

Key = tuple[str, tuple[str, ...], frozenset[int]]


# A key at one pooling level: (action, args, Π set), (action, types, Π set), (action, Π set).
PoolKey = tuple[Any, ...]


@dataclass(frozen=True)
class Branch:
    """One joint outcome of an action's groups, with its probability and state change."""

    prob: float
    groups_ok: tuple[bool, ...]
    modes: tuple[str | None, ...]
    label: str
    updates: tuple[Conj, ...]


@dataclass(frozen=True)
class ActionModel:
    """The learned distribution of one ground action under one set of holding disjuncts."""

    call: str
    pre: str
    level: str
    n: int
    group_p: tuple[float, ...]
    branches: tuple[Branch, ...]
    durations: Mapping[str, Durations]
    backoffs: tuple[Backoff, ...]
    borrowed: tuple[Borrow, ...] = ()

    @property
    def success_probability(self) -> float:
        """Probability that every group succeeds."""
        return float(np.prod(self.group_p))
