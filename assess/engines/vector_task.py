"""What both layouts of the vectorized engine share: the task compiled once.

A :class:`CompiledTask` gives every ground atom the call tree of ``target(args)`` can touch
a column (the per-rollout matrix's, and the bit of a packed failure state), every location
(a path in the trace tree) and every failure reason an id (what :class:`~selfassess.assess.
vector.VectorRuns` holds per rollout), and every ground action's learned branches their
arrays (:class:`BranchArrays`: cumulative probabilities, what each branch does to the
state, its duration distribution, success and reason). It keeps the learned models it asked
for and the log of every bulk draw (:func:`draw_durations`, :func:`replay_draws`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from selfassess.assess.engines.interpreter import Mode, Target, failure_text, loop_atoms
from selfassess.assess.model.action import ActionModel
from selfassess.assess.model.durations import Backoff, Durations
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import Borrow
from selfassess.assess.model.posterior import PosteriorModel
from selfassess.domains.model import Action, Atom, Call, Conj, Dnf, Grounded, Script, ground_dnf

NONE = -1  # no id: no failure, no root cause
CONDITIONS = ("pre-condition", "operating condition")

Rows = np.ndarray  # int64 indices of rollouts within the chunk
# Every bulk draw, (kind, size, parameter): what a benchmark replays as its floor.
DrawLog = list[tuple[str, int, float]]
ActionKey = tuple[str, tuple[str, ...], frozenset[int]]  # action, arguments, Π disjuncts
T = TypeVar("T")


@dataclass
class Numbering(Generic[T]):
    """Values numbered in the order first asked for: :meth:`of` is a value's id, and
    ``values[id]`` the value (locations, failure reasons, blamed literals)."""

    values: list[T] = field(default_factory=list)
    _ids: dict[T, int] = field(default_factory=dict)

    def of(self, value: T) -> int:
        """The id of ``value`` (the next one, if it has none yet)."""
        i = self._ids.get(value)
        if i is None:
            i = self._ids[value] = len(self.values)
            self.values.append(value)
        return i


@dataclass
class ConditionColumns:
    """A ground DNF compiled to the state matrix's column indices and polarities, one pair
    per disjunct (the matrix layout evaluates conditions on them)."""

    conjs: list[tuple[np.ndarray, np.ndarray, Conj]]

    def holds(self, S: np.ndarray, rows: Rows) -> np.ndarray:
        """Whether the DNF holds, for each of ``rows``."""
        out = np.zeros(len(rows), dtype=bool)
        for k in range(len(self.conjs)):
            out |= self.conj(S, rows, k)
        return out

    def conj(self, S: np.ndarray, rows: Rows, k: int) -> np.ndarray:
        """Whether disjunct ``k`` holds, for each of ``rows``: one column gather a literal
        (the state is column-major), never a copy of whole rows."""
        cols, pols, _ = self.conjs[k]
        out = np.ones(len(rows), dtype=bool)
        for c, p in zip(cols.tolist(), pols.tolist(), strict=True):
            col = S[:, c][rows]
            out &= col if p else ~col
        return out

    def missing(self, S: np.ndarray, rows: Rows, k: int) -> np.ndarray:
        """Which literals of disjunct ``k`` are unmet: rows × literals."""
        cols, pols, _ = self.conjs[k]
        out = np.empty((len(rows), len(cols)), dtype=bool)
        for j, (c, p) in enumerate(zip(cols.tolist(), pols.tolist(), strict=True)):
            col = S[:, c][rows]
            out[:, j] = ~col if p else col
        return out


@dataclass(frozen=True)
class BranchArrays:
    """One ground action's learned branches as arrays: cumulative probabilities, the
    columns their updates touch with what each branch does there (``S = S & keep | put``),
    each branch's duration distribution, success and failure reason."""

    cum: np.ndarray
    cols: np.ndarray
    keep: np.ndarray
    put: np.ndarray
    label: np.ndarray
    durations: list[Durations]
    ok: np.ndarray
    reason: np.ndarray
    # Per branch, an id of what it does (its STRIPS updates and failure reason), whatever
    # its probability: where it takes a configuration depends on nothing else, so the
    # transitions remembered hold across models (a posterior draw re-learns only the
    # probabilities and durations).
    sig: tuple[int, ...] = ()


class CompiledTask:
    """``target(args)`` from ``init`` under ``model``, compiled for the vectorized engine
    (see the module docstring); shared by the layout that runs it across its chunks and
    posterior draws."""

    def __init__(self, model: LearnedModel | PosteriorModel, target: Target,
                 args: tuple[str, ...], init: frozenset[Atom], mode: Mode,
                 ground: Grounded | None = None) -> None:
        self.model, self.target, self.args, self.init, self.mode = model, target, args, \
            init, mode
        self.domain = model.domain
        self.col: dict[Atom, int] = {}
        for a in sorted(init, key=str):
            self.column(a)
        # (column, polarity) of every literal the monitor semantics may blame (an effect or
        # a script's Σ not achieved), numbered: the matrix layout's culprit columns.
        self.blameable: dict[tuple[int, bool], int] = {}
        # Shared where the caller keeps one across engines (a monitor re-assessing often).
        self.ground = ground if ground is not None else Grounded()
        self._walk(target, args, set())
        self.atoms = sorted(self.col, key=self.col.__getitem__)
        self.init_row = np.zeros(len(self.atoms), dtype=bool)
        for a in init:
            self.init_row[self.col[a]] = True
        self._paths: Numbering[tuple[str, ...]] = Numbering()
        self._reasons: Numbering[str] = Numbering()
        self.paths, self.reasons = self._paths.values, self._reasons.values
        self._conditions: dict[Dnf, ConditionColumns] = {}
        self._models: dict[ActionKey, ActionModel] = {}
        self._branches: dict[ActionKey, BranchArrays] = {}
        self._shapes: dict[tuple[object, ...], tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
            tuple[int, ...], list[str]]] = {}
        self._signatures: dict[tuple[tuple[Conj, ...], int], int] = {}
        self._tested: dict[tuple[str, tuple[str, ...]], frozenset[Atom]] = {}
        self.backoffs: set[Backoff] = set()
        self.borrowed: set[Borrow] = set()
        self.draws: DrawLog = []

    def use_model(self, model: LearnedModel | PosteriorModel) -> None:
        """Simulate under another model of the same domain from now on (a posterior draw):
        the compiled task is kept, the learned branches are not."""
        self.model = model
        self._models.clear()
        self._branches.clear()
        self.backoffs = set()
        self.borrowed = set()

    # --- columns ------------------------------------------------------------------------
    def column(self, atom: Atom) -> int:
        """The column of ``atom`` (given one now if it has none)."""
        if atom not in self.col:
            self.col[atom] = len(self.col)
        return self.col[atom]

    def _walk(self, target: Target, args: tuple[str, ...],
              seen: set[tuple[str, tuple[str, ...]]]) -> None:
        """Give a column to every atom the call tree can touch, and list the blameable
        literals (effects, which monitor semantics blames when they are not achieved)."""
        key = (target.name, args)
        if key in seen:
            return
        seen.add(key)
        b = self.ground.binding(target, args)
        # The same columns in the same order as grounding each formula here would give.
        for atom in self.ground.touched(target, args):
            self.column(atom)
        for lit in self.ground.effect(target, args):
            k = (self.col[lit.atom], lit.positive)
            if k not in self.blameable:
                self.blameable[k] = len(self.blameable)
        if isinstance(target, Action):
            return
        for step in target.body:
            if isinstance(step, Call):
                sub = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
                self._walk(sub, tuple(b.get(a, a) for a in step.args), seen)
            else:
                for c in ground_dnf(step.condition, b):
                    for lit in c:
                        self.column(lit.atom)

    def condition(self, dnf: Dnf) -> ConditionColumns:
        """A ground DNF compiled once (keyed by its value: ground formulas are built anew
        at every call)."""
        c = self._conditions.get(dnf)
        if c is None:
            c = ConditionColumns([(np.array([self.col[lit.atom] for lit in conj],
                                            dtype=np.int64),
                                   np.array([lit.positive for lit in conj], dtype=bool), conj)
                                  for conj in dnf])
            self._conditions[dnf] = c
        return c

    # --- ids ----------------------------------------------------------------------------
    def path_id(self, path: tuple[str, ...]) -> int:
        """The id of a location (an index of :attr:`paths`)."""
        return self._paths.of(path)

    def reason_id(self, text: str) -> int:
        """The id of a failure reason (an index of :attr:`reasons`)."""
        return self._reasons.of(text)

    def tested_atoms(self, script: Script, args: tuple[str, ...]) -> frozenset[Atom]:
        """The atoms the GOTOs of ``script(args)`` test (interpreter.loop_atoms)."""
        key = (script.name, args)
        t = self._tested.get(key)
        if t is None:
            t = self._tested[key] = loop_atoms(script, self.ground.binding(script, args))
        return t

    # --- learned branches ---------------------------------------------------------------
    def action_model(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
                     ) -> ActionModel:
        """The learned model of ``action(args)`` under ``piset``, its back-offs noted."""
        key = (action.name, args, piset)
        m = self._models.get(key)
        if m is None:
            m = self._models[key] = self.model.model_of(action, args, piset)
            self.backoffs.update(m.backoffs)
            self.borrowed.update(m.borrowed)
        return m

    def branch_arrays(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
                      ) -> BranchArrays:
        """The learned branches of ``action(args)`` under ``piset``, compiled to arrays."""
        key = (action.name, args, piset)
        arrays = self._branches.get(key)
        if arrays is not None:
            return arrays
        m = self.action_model(action, args, piset)
        # What the branches do is the same under every posterior draw (only probabilities
        # and durations differ): compiled once per shape.
        shape = (key, tuple((br.groups_ok, br.modes) for br in m.branches))
        s = self._shapes.get(shape)
        if s is None:
            s = self._shapes[shape] = self._compile(action, m)
        cols, keep, put, label, ok, reason, sig, labels = s
        arrays = BranchArrays(np.cumsum([br.prob for br in m.branches]), cols, keep, put,
                              label, [m.durations[lb] for lb in labels], ok, reason, sig)
        self._branches[key] = arrays
        return arrays

    def _compile(self, action: Action, m: ActionModel) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
            tuple[int, ...], list[str]]:
        """The arrays of what ``m``'s branches do: touched columns, keep and put masks,
        duration labels, success, failure reasons, signatures, and the labels in order."""
        touched: dict[int, int] = {}
        for br in m.branches:
            for lits in br.updates:
                for lit in lits:
                    touched.setdefault(self.col[lit.atom], len(touched))
        nb, nc = len(m.branches), len(touched)
        keep = np.ones((nb, nc), dtype=bool)
        put = np.zeros((nb, nc), dtype=bool)
        for bi, br in enumerate(m.branches):
            for lits in br.updates:  # in order; within one, deletions before additions
                for lit in lits:
                    if not lit.positive:
                        j = touched[self.col[lit.atom]]
                        keep[bi, j], put[bi, j] = False, False
                for lit in lits:
                    if lit.positive:
                        j = touched[self.col[lit.atom]]
                        keep[bi, j], put[bi, j] = False, True
        labels = list(dict.fromkeys(br.label for br in m.branches))
        reason = [self.reason_id("success condition not met: " + ", ".join(
            failure_text(action, br.groups_ok, br.modes))) if not all(br.groups_ok) else NONE
            for br in m.branches]
        sig = tuple(self._signatures.setdefault((br.updates, r), len(self._signatures))
                    for br, r in zip(m.branches, reason, strict=True))
        return (np.array(list(touched), dtype=np.int64), keep, put,
                np.array([labels.index(br.label) for br in m.branches], dtype=np.int64),
                np.array([all(br.groups_ok) for br in m.branches], dtype=bool),
                np.array(reason, dtype=np.int64), sig, labels)


def draw_durations(d: Durations, rng: np.random.Generator, n: int,
          log: DrawLog, rows: np.ndarray | None = None) -> np.ndarray:
    """``n`` draws of :meth:`Durations.draw`, at once; with ``rows``, only those of the
    ``n`` (the stream is the same, the work on the rest is skipped where it can be)."""
    if d.samples is not None and d.weights is not None:
        log.append(("random", n, 0.0))
        u = rng.random(n)
        return d.sample(u if rows is None else u[rows])
    if d.samples is not None:
        log.append(("integers", n, float(len(d.samples))))
        idx = rng.integers(len(d.samples), size=n)
        out: np.ndarray = np.take(d.samples, idx if rows is None else idx[rows])
        return out
    if d.std <= 0:
        return np.full(n if rows is None else len(rows), d.mean)
    shape = (d.mean / d.std) ** 2
    log.append(("gamma", n, shape))
    g = rng.gamma(shape, d.mean / shape, size=n)
    return g if rows is None else g[rows]


def replay_draws(draws: DrawLog, rng: np.random.Generator) -> None:
    """Draw the same random numbers as a run that logged ``draws``, and nothing else: the
    floor under any engine that consumes them."""
    for kind, n, x in draws:
        if kind == "random":
            rng.random(n)
        elif kind == "integers":
            rng.integers(int(x), size=n)
        else:
            rng.gamma(x, 1.0, size=n)


