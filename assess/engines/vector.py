"""The vectorized Monte-Carlo engine: many rollouts of one task at once, in numpy.

It has exactly the semantics of the reference interpreter (:mod:`selfassess.assess.
interpreter`, docs/reference/semantics.md), strict and monitor, over the learned-model world; the
tests hold the two to the same distributions and both to the exact evaluator. What differs
is how the work is laid out, in one of two layouts over one compiled task:

- :mod:`selfassess.assess.engines.vector_task` (what both share): the task compiled once: a column
  for every ground atom the call tree can touch, an id for every location and failure
  reason, every ground action's learned branches as arrays, and the log of the draws.
- :mod:`selfassess.assess.engines.vector_grouped` (the default, ``grouped=True``): rollouts in the
  same *configuration* (state, culprit table, place in the program) are one group; the
  interpreter's own conditions, GOTOs, culprits and Σ are evaluated once a group on its
  frozenset state; only the branch each rollout draws and its duration are arrays. A
  primitive draws the branches of a group with one comparison (the all-succeed branch) or
  one ``searchsorted`` and splits it by branch; the many small groups of one call (the few
  rollouts of each failure history, under the monitor semantics) share one draw; groups
  that reach one configuration at one program counter become one again. Under the strict
  semantics the live rollouts are always one group.
- :mod:`selfassess.assess.engines.vector_matrix` (``grouped=False``): a boolean matrix of rollouts ×
  atoms, a program counter per rollout in each script, and the culprit table as two arrays
  per blameable literal. It is held against the grouped one in the tests, and it does not
  slow down where configurations are many.

Rollouts run in chunks of :data:`CHUNK` (:data:`MATRIX_CHUNK` for the matrix), each with its
own generator seeded by ``(seed, chunk)``, so memory is bounded and the same seed gives the
same numbers whatever the machine. The random streams are not those of the reference
interpreter (which draws one rollout at a time): the two agree in distribution, not draw for
draw. :class:`VectorRuns` holds the rollouts' outcomes and counts them into what an
assessment reports.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from selfassess.assess.engines.interpreter import Mode, Target
from selfassess.assess.engines.vector_grouped import BATCH, GroupedLayout
from selfassess.assess.engines.vector_matrix import MatrixLayout
from selfassess.assess.engines.vector_task import NONE, CompiledTask, DrawLog, replay_draws
from selfassess.assess.model.durations import Backoff
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import Borrow
from selfassess.assess.model.posterior import PosteriorModel
from selfassess.domains.model import Atom, Grounded

__all__ = ["BATCH", "CHUNK", "MATRIX_CHUNK", "NONE", "VectorEngine", "VectorRuns",
           "replay_draws"]

# Rollouts per chunk: fixed, so that results do not depend on the machine. The grouped
# engine's work per chunk grows with its configurations, not its rollouts, so it takes large
# chunks (about 60 MB of arrays each); the per-rollout matrix keeps runs × atoms and
# runs × culprits, so it takes smaller ones.
CHUNK = 524288
MATRIX_CHUNK = 65536


@dataclass
class VectorRuns:
    """The rollouts of one task, as arrays (ids index :attr:`paths` and :attr:`reasons`)."""

    success: np.ndarray
    duration: np.ndarray
    stop: np.ndarray
    root: np.ndarray
    reason: np.ndarray
    paths: list[tuple[str, ...]]
    reasons: list[str]
    atoms: list[Atom]
    failure_states: Counter[bytes] = field(default_factory=Counter)
    backoffs: tuple[Backoff, ...] = ()
    borrowed: tuple[Borrow, ...] = ()

    def __len__(self) -> int:
        return len(self.success)

    def located(self, where: np.ndarray) -> Counter[tuple[tuple[str, ...], str | None]]:
        """How many failed rollouts ended at each (path, reason): ``where`` is
        :attr:`stop` (where they stopped) or :attr:`root` (their root causes). Counted,
        not sorted: a code a pair, and one ``bincount`` over the failed rollouts."""
        failed = ~self.success
        width = max(1, len(self.reasons))
        codes = where[failed] * width + self.reason[failed]
        out: Counter[tuple[tuple[str, ...], str | None]] = Counter()
        if not len(codes):
            return out
        if len(self.paths) * width <= 4 * len(codes) + 65536:
            counts = np.bincount(codes, minlength=0)
            found = np.flatnonzero(counts)
            pairs = zip(found.tolist(), counts[found].tolist(), strict=True)
        else:  # too many possible pairs for a table: the few there are, sorted
            keys, n = np.unique(codes, return_counts=True)
            pairs = zip(keys.tolist(), n.tolist(), strict=True)
        for code, c in pairs:
            out[(self.paths[code // width], self.reasons[code % width])] += c
        return out

    def states(self) -> Counter[frozenset[Atom]]:
        """How many failed rollouts ended in each state."""
        width = len(self.atoms)
        out: Counter[frozenset[Atom]] = Counter()
        for key, c in self.failure_states.items():
            bits = np.unpackbits(np.frombuffer(key, dtype=np.uint8))[:width].astype(bool)
            out[frozenset(a for a, on in zip(self.atoms, bits, strict=True) if on)] += c
        return out


class VectorEngine:
    """Rollouts of ``target(args)`` from ``init`` under ``model``, many at a time."""

    def __init__(self, model: LearnedModel | PosteriorModel, target: Target,
                 args: tuple[str, ...], init: frozenset[Atom], mode: Mode = "strict", *,
                 grouped: bool = True, common_random_numbers: bool = False,
                 ground: Grounded | None = None) -> None:
        if mode not in ("strict", "monitor"):
            raise ValueError(f"unknown mode {mode!r}; valid: strict, monitor")
        self.mode = mode
        self.task = CompiledTask(model, target, args, init, mode, ground)
        # Rollouts run in groups of one configuration (vector_grouped); False runs them on
        # a per-rollout state matrix instead (vector_matrix), which the tests hold against
        # the grouped runs, and which stays fast where configurations are many.
        self.grouped = grouped
        # With common random numbers, the strict semantics (whose live rollouts are one
        # group) keys its random numbers by ground action, so that the plans of one ranking
        # are paired; without, they are drawn in sequence.
        self.crn = common_random_numbers and grouped and mode == "strict"
        self.layout: GroupedLayout | MatrixLayout = \
            GroupedLayout(self.task, self.crn) if grouped else MatrixLayout(self.task)

    @property
    def chunk(self) -> int:
        """Rollouts per chunk (:data:`CHUNK`, or :data:`MATRIX_CHUNK` when not grouped)."""
        return CHUNK if self.grouped else MATRIX_CHUNK

    @property
    def draws(self) -> DrawLog:
        """Every bulk draw so far, (kind, size, parameter): what a benchmark replays as the
        floor (:func:`replay_draws`)."""
        return self.task.draws

    @property
    def atoms(self) -> list[Atom]:
        """The ground atoms the task can touch, by column."""
        return self.task.atoms

    def use_model(self, model: LearnedModel | PosteriorModel) -> None:
        """Simulate under another model of the same domain from now on (a posterior draw):
        the compiled task is kept, the learned branches are not."""
        self.task.use_model(model)

    def run(self, runs: int, seed: int,
            progress: Callable[[int], None] | None = None) -> VectorRuns:
        """``runs`` rollouts; same seed, same arrays."""
        if runs < 1:
            raise ValueError("runs must be at least 1")
        parts = []
        states: Counter[bytes] = Counter()
        done = 0
        for chunk, start in enumerate(range(0, runs, self.chunk)):
            n = min(self.chunk, runs - start)
            rng = np.random.default_rng([seed, chunk])
            parts.append(self.layout.chunk(n, rng, seed, chunk, states))
            done += n
            if progress is not None:
                progress(done)
        cat = [np.concatenate(x) for x in zip(*parts, strict=True)]
        t = self.task
        return VectorRuns(cat[0], cat[1], cat[2], cat[3], cat[4], t.paths, t.reasons,
                          t.atoms, states, tuple(sorted(t.backoffs, key=str)),
                          tuple(sorted(t.borrowed, key=str)))
