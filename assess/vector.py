"""The vectorized Monte-Carlo engine: many rollouts of one task at once, in numpy.

It has exactly the semantics of the reference interpreter (:mod:`selfassess.assess.
interpreter`, docs/semantics.md), strict and monitor, over the learned-model world; the
tests hold the two to the same distributions and both to the exact evaluator. What differs
is how the work is laid out. By default (``grouped=True``):

- **Groups**: rollouts in the same *configuration* (state, culprit table, and place in the
  program: program counter, step count and last failure of each script frame) are one
  group. Conditions, GOTOs, culprits and Σ are the interpreter's own, evaluated once a
  group on its frozenset state (and remembered per configuration); only the branch each
  rollout draws and its duration are arrays.
- **Sampling**: a primitive draws the learned outcome branches for a group's rollouts with
  one comparison (the all-succeed branch) or one ``searchsorted``, and splits the group by
  branch; the many small groups of one call (the few rollouts of each failure history,
  under the monitor semantics) share one draw. Durations are drawn in bulk.
- **Merging**: groups that reach the same configuration at the same program counter become
  one again. Under the strict semantics the live rollouts are always one group.

``grouped=False`` is the other layout: a boolean matrix of rollouts × the task's relevant
ground atoms, a program counter per rollout in each script, and the culprit table as two
arrays per blameable literal. It is held against the grouped one in the tests, and it does
not slow down where configurations are many.

Rollouts run in chunks of :data:`CHUNK` (:data:`MATRIX_CHUNK` for the matrix), each with its
own generator seeded by
``(seed, chunk)``, so memory is bounded and the same seed gives the same numbers whatever
the machine. The random streams are not those of the reference interpreter (which draws one
rollout at a time): the two agree in distribution, not draw for draw.
"""

from __future__ import annotations

import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from selfassess.assess.interpreter import (
    END,
    Mode,
    Target,
    call_label,
    failure_text,
    loop_atoms,
    step_label,
    task_label,
    unmet,
)
from selfassess.assess.learning import (
    ActionModel,
    Backoff,
    Durations,
    LearnedModel,
    PosteriorModel,
    pre_set,
)
from selfassess.assess.pooling import Borrow
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Dnf,
    Goto,
    Grounded,
    Literal,
    Script,
    apply,
    binding_of,
    dnf_holds,
    ground_conj,
    ground_dnf,
)

# Rollouts per chunk: fixed, so that results do not depend on the machine. The grouped
# engine's work per chunk grows with its configurations, not its rollouts, so it takes large
# chunks (about 60 MB of arrays each); the per-rollout matrix keeps runs × atoms and
# runs × culprits, so it takes smaller ones.
CHUNK = 524288
MATRIX_CHUNK = 65536
BATCH = 1024  # groups smaller than this share their draws (see _g_primitive)
NONE = -1
_CONDITIONS = ("pre-condition", "operating condition")

Rows = np.ndarray  # int64 indices of rollouts within the chunk


@dataclass
class _Cond:
    """A ground DNF compiled to column indices and polarities, one pair per disjunct."""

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
class _Plan:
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


@dataclass
class _FrameArrays:
    """What a script's body updates, per rollout of the script, as its steps end."""

    last_root: np.ndarray
    active: np.ndarray
    fails: _Fails


@dataclass
class _Fails:
    """How a call ended for each of its rollouts (aligned with its rows)."""

    failed: np.ndarray
    started: np.ndarray
    fatal: np.ndarray
    stop: np.ndarray
    root: np.ndarray
    reason: np.ndarray

    @classmethod
    def none(cls, n: int) -> _Fails:
        z = np.zeros(n, dtype=bool)
        m = np.full(n, NONE, dtype=np.int64)
        return cls(z, z.copy(), z.copy(), m, m.copy(), m.copy())

    def set(self, mask: np.ndarray, *, started: bool | np.ndarray, stop: int | np.ndarray,
            root: int | np.ndarray, reason: int | np.ndarray, fatal: bool = False) -> None:
        self.failed[mask] = True
        self.started[mask] = started if isinstance(started, bool) else started[mask]
        self.fatal[mask] = fatal
        for arr, v in ((self.stop, stop), (self.root, root), (self.reason, reason)):
            arr[mask] = v if isinstance(v, int) else v[mask]


# How a call ended for a group: (stop, root cause, reason, started, fatal), ids as in
# :class:`VectorRuns`.
_Fail = tuple[int, int, int, bool, bool]
# The interpreter's culprit table: (literal id, who was blamed), in the order blamed.
_Culprits = tuple[tuple[int, int], ...]
# A script frame's place in the program (see VectorEngine._cx).
_Frame = tuple[int, int, int, int, tuple[int, ...]]


@dataclass(eq=False, slots=True)
class _Group:
    """Rollouts in one configuration (state, culprits, context) and their durations so far.
    ``ctx`` is where they are in the program: an id of :meth:`VectorEngine._cx`, 0 at the
    top. The rollouts are kept in parts, (rows, durations) each, so that merging groups
    costs no copy: the parts are joined only where one draw needs them whole."""

    parts: list[tuple[np.ndarray, np.ndarray]]
    n: int
    state: frozenset[Atom]
    cul: _Culprits
    ctx: int

    @classmethod
    def of(cls, rows: np.ndarray, d: np.ndarray, state: frozenset[Atom], cul: _Culprits,
           ctx: int) -> _Group:
        """A group of one part."""
        return cls([(rows, d)], len(rows), state, cul, ctx)

    @classmethod
    def join(cls, groups: list[_Group]) -> _Group:
        """One group of the rollouts of ``groups`` (all of one configuration)."""
        g = groups[0]  # consumed, as are the others: their parts move into the join
        for x in groups[1:]:
            g.parts.extend(x.parts)
            g.n += x.n
        if len(g.parts) > 64:
            g.whole()  # bounded: a group that keeps absorbing small ones stays few parts
        return g

    def whole(self) -> tuple[np.ndarray, np.ndarray]:
        """The rollouts and their durations as one part (owned by the group)."""
        if len(self.parts) > 1:
            self.parts = [(np.concatenate([r for r, _ in self.parts]),
                           np.concatenate([d for _, d in self.parts]))]
        return self.parts[0]


def _remove(rows: np.ndarray, d: np.ndarray, out: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """``rows`` and ``d`` without the positions ``out`` (ascending), in O(len(out)): the
    last ones move into the holes. Rollouts are exchangeable, so their order is free, and
    an ordered compaction would cost a pass over all of them at every step."""
    n, k = len(rows), len(out)
    m = n - k
    cut = int(np.searchsorted(out, m))
    holes = out[:cut]  # the removed positions before the new end: to be filled
    tail = np.ones(k, dtype=bool)
    tail[out[cut:] - m] = False  # the last k positions that stay: they fill the holes
    src = np.flatnonzero(tail) + m
    rows[holes] = rows[src]
    d[holes] = d[src]
    return rows[:m], d[:m]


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
        self.model, self.target, self.args, self.init, self.mode = model, target, args, \
            init, mode
        # Rollouts run in groups of one configuration (see _chunk_grouped); False runs them
        # on a per-rollout state matrix instead, which the tests hold against the grouped
        # runs, and which stays fast where configurations are many.
        self.grouped = grouped
        # With common random numbers, the strict semantics (whose live rollouts are one
        # group) keys its random numbers by ground action, so that the plans of one ranking
        # are paired; without, they are drawn in sequence.
        self.crn = common_random_numbers and grouped and mode == "strict"
        self.domain = model.domain
        self.col: dict[Atom, int] = {}
        for a in sorted(init, key=str):
            self._column(a)
        self._blameable: dict[tuple[int, bool], int] = {}
        # Shared where the caller keeps one across engines (a monitor re-assessing often).
        self.ground = ground if ground is not None else Grounded()
        self._walk(target, args, [], set())
        self.atoms = sorted(self.col, key=self.col.__getitem__)
        self.init_row = np.zeros(len(self.atoms), dtype=bool)
        for a in init:
            self.init_row[self.col[a]] = True
        self.paths: list[tuple[str, ...]] = []
        self._path_id: dict[tuple[str, ...], int] = {}
        self.reasons: list[str] = []
        self._reason_id: dict[str, int] = {}
        self._conds: dict[Dnf, _Cond] = {}
        self._models: dict[tuple[str, tuple[str, ...], frozenset[int]], ActionModel] = {}
        self._plans: dict[tuple[str, tuple[str, ...], frozenset[int]], _Plan] = {}
        self.backoffs: set[Backoff] = set()
        self.borrowed: set[Borrow] = set()
        self._holds_memo: dict[tuple[int, frozenset[Atom]], bool] = {}
        self._heal_memo: dict[tuple[_Culprits, frozenset[Atom]], _Culprits] = {}
        self._after_memo: dict[tuple[object, ...], frozenset[Atom]] = {}
        self._pisets: dict[tuple[str, tuple[str, ...], frozenset[Atom]], frozenset[int]] = {}
        self._lit_id: dict[Literal, int] = {}
        self._sig_id: dict[tuple[tuple[Conj, ...], int], int] = {}
        self._shapes: dict[tuple[object, ...], tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
            tuple[int, ...], list[str]]] = {}
        # Context ids: 0 is the top; the rest are (outer, pc, steps, last, tries) of _cx.
        self._frames: list[_Frame] = [(0, 0, 0, NONE, ())]
        self._frame_id: dict[_Frame, int] = {}
        self._tested: dict[tuple[str, tuple[str, ...]], frozenset[Atom]] = {}
        self._blame_memo: dict[tuple[object, ...], _Culprits] = {}
        self._to_memo: dict[tuple[object, ...],
                            tuple[frozenset[Atom], _Culprits, _Fail | None]] = {}
        self._end_memo: dict[tuple[object, ...],
                             tuple[frozenset[Atom], _Culprits, _Fail | None]] = {}
        self._start_memo: dict[tuple[int, frozenset[Atom], _Culprits], _Fail | None] = {}
        self._packed_memo: dict[frozenset[Atom], bytes] = {}
        self._lit_of: list[Literal] = []
        # Every bulk draw, (kind, size, parameter): what a benchmark replays as its floor.
        self.draws: list[tuple[str, int, float]] = []

    @property
    def chunk(self) -> int:
        """Rollouts per chunk (:data:`CHUNK`, or :data:`MATRIX_CHUNK` when not grouped)."""
        return CHUNK if self.grouped else MATRIX_CHUNK

    def use_model(self, model: LearnedModel | PosteriorModel) -> None:
        """Simulate under another model of the same domain from now on (a posterior draw):
        the compiled task is kept, the learned branches are not."""
        self.model = model
        self._models.clear()
        self._plans.clear()
        self.backoffs = set()
        self.borrowed = set()

    # --- compilation --------------------------------------------------------------------
    def _column(self, atom: Atom) -> int:
        if atom not in self.col:
            self.col[atom] = len(self.col)
        return self.col[atom]

    def _lits(self, conj: Conj) -> None:
        for lit in conj:
            self._column(lit.atom)

    def _walk(self, target: Target, args: tuple[str, ...], stack: list[str],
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
            self._column(atom)
        self._blame_lits(self.ground.effect(target, args))
        if isinstance(target, Action):
            return
        for step in target.body:
            if isinstance(step, Call):
                sub = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
                self._walk(sub, tuple(b.get(a, a) for a in step.args), [*stack, target.name],
                           seen)
            else:
                for c in ground_dnf(step.condition, b):
                    self._lits(c)

    def _blame_lits(self, conj: Conj) -> None:
        for lit in conj:
            k = (self.col[lit.atom], lit.positive)
            if k not in self._blameable:
                self._blameable[k] = len(self._blameable)

    def _cond(self, dnf: Dnf) -> _Cond:
        """A ground DNF compiled once (keyed by its value: ground formulas are built anew
        at every call)."""
        c = self._conds.get(dnf)
        if c is None:
            c = _Cond([(np.array([self.col[lit.atom] for lit in conj], dtype=np.int64),
                        np.array([lit.positive for lit in conj], dtype=bool), conj)
                       for conj in dnf])
            self._conds[dnf] = c
        return c

    def _pid(self, path: tuple[str, ...]) -> int:
        i = self._path_id.get(path)
        if i is None:
            i = self._path_id[path] = len(self.paths)
            self.paths.append(path)
        return i

    def _rid(self, text: str) -> int:
        i = self._reason_id.get(text)
        if i is None:
            i = self._reason_id[text] = len(self.reasons)
            self.reasons.append(text)
        return i

    # --- running ------------------------------------------------------------------------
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
            self._seed, self._chunk_i = seed, chunk
            parts.append(self._chunk_grouped(n, rng, states) if self.grouped
                         else self._chunk(n, rng, states))
            done += n
            if progress is not None:
                progress(done)
        cat = [np.concatenate(x) for x in zip(*parts, strict=True)]
        return VectorRuns(cat[0], cat[1], cat[2], cat[3], cat[4], self.paths, self.reasons,
                          self.atoms, states, tuple(sorted(self.backoffs, key=str)),
                          tuple(sorted(self.borrowed, key=str)))

    # --- grouped: rollouts that share a configuration share its work --------------------
    # Rollouts only differ by the branches they drew, and most draw the same ones, so at any
    # point they fall into few *configurations*: the same state, the same culprit table and
    # the same place in the program (program counter, step count and last failure of every
    # script frame). A group is one configuration and the rollouts in it: conditions,
    # program counters, GOTOs and culprits are the interpreter's own, computed once a group
    # on its frozenset state; only the branch each rollout draws and its duration are
    # arrays. A primitive splits a group by branch; groups that come to the same
    # configuration merge again. Under the strict semantics a failed step ends its run, and
    # every action has exactly one branch in which all groups succeed, so the rollouts still
    # running are always one group.

    def _chunk_grouped(self, n: int, rng: np.random.Generator, states: Counter[bytes]
                       ) -> tuple[np.ndarray, ...]:
        self.rng = rng
        self._n = n
        self._occ: dict[tuple[str, tuple[str, ...]], int] = {}
        label = task_label(self.target.name, self.args)
        start = _Group.of(np.arange(n), np.zeros(n), self.init, (), 0)
        success = np.zeros(n, dtype=bool)
        duration = np.zeros(n)
        stop = np.full(n, NONE, dtype=np.int64)
        root, reason = stop.copy(), stop.copy()
        for g, f in self._g_call(self.target, self.args, (label,), [start], []):
            for rows, d in g.parts:
                duration[rows] = d
                if f is None:
                    success[rows] = True
                else:
                    stop[rows], root[rows], reason[rows] = f[0], f[1], f[2]
            if f is not None:
                states[self._packed(g.state)] += g.n
        return success, duration, stop, root, reason

    def _packed(self, state: frozenset[Atom]) -> bytes:
        p = self._packed_memo.get(state)
        if p is None:
            row = np.zeros(len(self.atoms), dtype=bool)
            for a in state:
                row[self.col[a]] = True
            p = self._packed_memo[state] = np.packbits(row).tobytes()
        return p

    def _holds(self, dnf: Dnf, state: frozenset[Atom]) -> bool:
        # Keyed by identity: every DNF asked about is one of the engine's cached ground
        # formulas, and frozensets cache their hash.
        key = (id(dnf), state)
        h = self._holds_memo.get(key)
        if h is None:
            h = self._holds_memo[key] = dnf_holds(dnf, state)
        return h

    def _lid(self, lit: Literal) -> int:
        i = self._lit_id.get(lit)
        if i is None:
            i = self._lit_id[lit] = len(self._lit_of)
            self._lit_of.append(lit)
        return i

    def _g_root(self, cul: _Culprits, missing: Conj, here: int) -> int:
        # The earliest-blamed of the unmet literals: the first thing that went wrong.
        ids = {self._lid(lit) for lit in missing}
        for lit, root in cul:
            if lit in ids:
                return root
        return here

    def _heal(self, cul: _Culprits, state: frozenset[Atom]) -> _Culprits:
        """The culprits whose literal still does not hold in ``state``."""
        if not cul:
            return cul
        key = (cul, state)
        h = self._heal_memo.get(key)
        if h is None:
            h = self._heal_memo[key] = tuple(
                c for c in cul if not self._lit_of[c[0]].holds(state))
        return h

    def _g_blame(self, cul: _Culprits, intended: Conj, state: frozenset[Atom], root: int
                 ) -> _Culprits:
        """setdefault(lit, root) for each literal of ``intended`` not holding, in order."""
        key = (cul, id(intended), state, root)  # ``intended``: one of the cached effects
        out = self._blame_memo.get(key)
        if out is None:
            have = {lit for lit, _ in cul}
            add = []
            for lit in intended:
                i = self._lid(lit)
                if i not in have and not lit.holds(state):
                    have.add(i)
                    add.append((i, root))
            out = self._blame_memo[key] = cul + tuple(add) if add else cul
        return out

    def _g_after(self, m: ActionModel, plan: _Plan, bi: int, state: frozenset[Atom]
                 ) -> frozenset[Atom]:
        k = (plan.sig[bi], state)
        s = self._after_memo.get(k)
        if s is None:
            s = self._after_memo[k] = self._after(m, bi, state)
        return s

    @staticmethod
    def _after(m: ActionModel, bi: int, state: frozenset[Atom]) -> frozenset[Atom]:
        for lits in m.branches[bi].updates:
            state = apply(state, lits)
        return state

    def _g_call(self, target: Target, args: tuple[str, ...], path: tuple[str, ...],
                groups: list[_Group], stack: list[str]) -> list[tuple[_Group, _Fail | None]]:
        b = self.ground.binding(target, args)
        conds = tuple(zip(_CONDITIONS, self.ground.conditions(target, args), strict=True))
        here = self._pid(path)
        out: list[tuple[_Group, _Fail | None]] = []
        go = []
        for g in groups:
            key = (here, g.state, g.cul)
            f = self._start_memo.get(key, 0)
            if f == 0:
                f = self._start_memo[key] = self._g_start(conds, g, here)
            if f is None:
                go.append(g)
            else:
                out.append((g, f))  # type: ignore[arg-type]
        if go:
            if isinstance(target, Action):
                out += self._g_primitive(target, args, here, go)
            else:
                out += self._g_script(target, args, b, path, here, go, stack)
        return out

    def _g_start(self, conds: tuple[tuple[str, Dnf], ...], g: _Group, here: int
                 ) -> _Fail | None:
        """Why the call cannot start in ``g``'s configuration (Π or Ω unmet), or None."""
        for what, dnf in conds:
            if not dnf_holds(dnf, g.state):
                missing = unmet(dnf, g.state)
                text = ", ".join(map(str, missing))
                return (here, self._g_root(g.cul, missing, here),
                        self._rid(f"{what} not met: {text}"), False, False)
        return None

    def _g_primitive(self, action: Action, args: tuple[str, ...], here: int,
                     groups: list[_Group]) -> list[tuple[_Group, _Fail | None]]:
        out: list[tuple[_Group, _Fail | None]] = []
        effects = self.ground.effect(action, args)
        # Groups under the same learned branches (the same Π disjuncts hold): the large
        # ones one by one, the small ones (most of them, in the monitor semantics: the few
        # rollouts of each failure history) with one draw for all.
        buckets: dict[frozenset[int], list[_Group]] = {}
        for g in groups:
            pk = (action.name, args, g.state)
            piset = self._pisets.get(pk)
            if piset is None:
                piset = self._pisets[pk] = pre_set(action, args, g.state)
            buckets.setdefault(piset, []).append(g)
        for piset, gs in buckets.items():
            key = (action.name, args, piset)
            m = self._model(action, args, piset)
            plan = self._branch_plan(action, args, piset)
            small = [g for g in gs if g.n < BATCH and not self.crn]
            if len(small) > 1:
                out += self._g_batch(small, plan, m, key, effects, here)
            else:
                small = []
            for g in gs:
                if not (small and g.n < BATCH):
                    out += self._g_one(g, action, args, plan, m, key, effects, here)
        return out

    def _g_batch(self, gs: list[_Group], plan: _Plan, m: ActionModel,
                 key: tuple[str, tuple[str, ...], frozenset[int]], effects: Conj,
                 here: int) -> list[tuple[_Group, _Fail | None]]:
        """One primitive for several small groups at once: one draw of branches and one
        of durations a label for all, then a group per (group, branch) drawn."""
        sizes = [g.n for g in gs]
        rows = np.concatenate([r for g in gs for r, _ in g.parts])
        d = np.concatenate([x for g in gs for _, x in g.parts])
        self.draws.append(("random", len(rows), 0.0))
        u = self.rng.random(len(rows))
        nb = len(plan.cum)
        pick = np.minimum(np.searchsorted(plan.cum, u, side="right"), nb - 1)
        label = plan.label[pick]
        for li in np.flatnonzero(np.bincount(label)):
            sel = label == li
            d[sel] += _draw(plan.durations[li], self.rng, int(sel.sum()), self.draws)
        k = np.repeat(np.arange(len(gs)) * nb, sizes) + pick
        order = np.argsort(k, kind="stable")
        counts = np.bincount(k, minlength=len(gs) * nb)
        ends = np.cumsum(counts)
        rows, d = rows[order], d[order]
        out: list[tuple[_Group, _Fail | None]] = []
        cells = np.flatnonzero(counts)
        his = ends[cells].tolist()
        los = (ends[cells] - counts[cells]).tolist()
        memo, sig = self._to_memo, plan.sig
        for c, lo, hi in zip(cells.tolist(), los, his, strict=True):
            i, bi = divmod(c, nb)
            g = gs[i]
            t = memo.get((sig[bi], g.state, g.cul, here))
            state, cul, f = t if t is not None else \
                self._g_to(plan, m, key, effects, here, bi, g)
            out.append((_Group([(rows[lo:hi], d[lo:hi])], hi - lo, state, cul, g.ctx), f))
        return out

    def _g_to(self, plan: _Plan, m: ActionModel,
              key: tuple[str, tuple[str, ...], frozenset[int]], effects: Conj, here: int,
              bi: int, g: _Group) -> tuple[frozenset[Atom], _Culprits, _Fail | None]:
        """Where branch ``bi`` of the primitive at ``here`` takes ``g``'s configuration:
        the state, the culprits (healed, and blamed on ``here`` if it failed), the fail."""
        k = (plan.sig[bi], g.state, g.cul, here)
        t = self._to_memo.get(k)
        if t is None:
            state = self._g_after(m, plan, bi, g.state)
            cul = self._heal(g.cul, state)
            f: _Fail | None = None
            if not plan.ok[bi]:
                cul = self._g_blame(cul, effects, state, here)
                f = (here, here, int(plan.reason[bi]), True, False)
            t = self._to_memo[k] = (state, cul, f)
        return t

    def _g_one(self, g: _Group, action: Action, args: tuple[str, ...], plan: _Plan,
               m: ActionModel, key: tuple[str, tuple[str, ...], frozenset[int]],
               effects: Conj, here: int) -> list[tuple[_Group, _Fail | None]]:
        """One primitive for the rollouts of one group."""
        out: list[tuple[_Group, _Fail | None]] = []
        rows, d = g.whole()
        n = len(rows)
        rng = self.rng
        if self.crn:
            # Common random numbers: the k-th execution of this ground action in rollout
            # i draws from a stream of its own, keyed by (seed, chunk, action, k), so
            # that another plan executing it too sees the same outcome in rollout i.
            occ = self._occ.get((action.name, args), 0)
            self._occ[(action.name, args)] = occ + 1
            tag = zlib.crc32(call_label(action.name, args).encode())
            self.draws.append(("random", self._n, 0.0))
            u = np.random.default_rng([self._seed, self._chunk_i, tag, occ, 0]
                                      ).random(self._n)[rows]
            rng = np.random.default_rng([self._seed, self._chunk_i, tag, occ, 1])
        else:
            self.draws.append(("random", n, 0.0))
            u = rng.random(n)
        if plan.ok[0]:
            # Branch 0 is the one where every group succeeds (each group lists success
            # first), so one comparison tells the survivors; only the few that failed
            # need their branch. The survivors' durations are drawn first, so that with
            # common random numbers they are paired across plans.
            failed = np.flatnonzero(u >= plan.cum[0])
            f_rows, f_d, f_u = rows[failed], d[failed], u[failed]
            if len(failed):
                rows, d = _remove(rows, d, failed)
                g.parts, g.n = [(rows, d)], len(rows)
            if len(rows):
                d += _draw(plan.durations[0], rng, self._n, self.draws, rows=rows) \
                    if self.crn else _draw(plan.durations[0], rng, len(rows), self.draws)
            if len(failed):
                out += self._g_branches(g, f_rows, f_d, f_u, plan, m, key, effects,
                                        here, rng)
            if len(rows):
                state = self._g_after(m, plan, 0, g.state)
                g.cul = self._heal(g.cul, state)
                g.state = state
                out.append((g, None))
        else:
            # No branch where everything succeeds (a group learned to always fail).
            out += self._g_branches(g, rows, d.copy(), u, plan, m, key, effects, here, rng)
        return out

    def _g_branches(self, g: _Group, rows: np.ndarray, d: np.ndarray, u: np.ndarray,
                    plan: _Plan, m: ActionModel,
                    key: tuple[str, tuple[str, ...], frozenset[int]], effects: Conj,
                    here: int, rng: np.random.Generator
                    ) -> list[tuple[_Group, _Fail | None]]:
        """The groups of rollouts ``rows`` of ``g`` (durations so far ``d``, owned), which
        drew ``u``: one per branch."""
        pick = np.minimum(np.searchsorted(plan.cum, u, side="right"), len(plan.cum) - 1)
        label = plan.label[pick]
        for li in np.flatnonzero(np.bincount(label)):
            sel = label == li
            d[sel] += _draw(plan.durations[li], rng, int(sel.sum()), self.draws)
        out: list[tuple[_Group, _Fail | None]] = []
        for bi in np.flatnonzero(np.bincount(pick)).tolist():
            sel = pick == bi
            state, cul, f = self._g_to(plan, m, key, effects, here, bi, g)
            out.append((_Group.of(rows[sel], d[sel], state, cul, g.ctx), f))
        return out

    def _g_script(self, script: Script, args: tuple[str, ...], b: dict[str, str],
                  path: tuple[str, ...], here: int, groups: list[_Group], stack: list[str]
                  ) -> list[tuple[_Group, _Fail | None]]:
        out: list[tuple[_Group, _Fail | None]] = []
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            f: _Fail = (here, here, self._rid(f"depth bound ({script.max_depth}) reached"),
                        True, True)
            return [(g, f) for g in groups]
        inner = [*stack, script.name]
        body = script.body
        looping = any(isinstance(s, Goto) for s in body)
        counted = len(body) > script.max_steps or looping
        frames = self._frames
        # The groups waiting at each program counter, by configuration: a group arriving
        # where one like it waits joins it. A frame's part of a group's context is (the
        # caller's context, pc, steps, last root, executions of each body entry).
        pending: dict[int, dict[tuple[int, frozenset[Atom], _Culprits], _Group]] = {}

        def put(g: _Group, pc: int) -> None:
            at_pc = pending.setdefault(pc, {})
            k = (g.ctx, g.state, g.cul)
            have = at_pc.get(k)
            at_pc[k] = g if have is None else _Group.join([have, g])

        # Without a GOTO every entry runs once: no executions to count, nothing kept apart.
        fresh = (0,) * len(body) if looping else ()
        for g in groups:
            g.ctx = self._cx(g.ctx, 0, 0, NONE, fresh)
            put(g, 0)
        while pending:
            p = min(pending)
            waiting = list(pending.pop(p).values())
            if p >= len(body):
                out += self._g_finish(script, args, path, waiting)
                continue
            at = []
            for g in waiting:
                outer, _, steps, last, tries = frames[g.ctx]
                if steps + 1 > script.max_steps:
                    g.ctx = outer
                    out.append((g, (here, self._g_loop_root(script, args, g.cul, last, here),
                                    self._rid(f"step bound ({script.max_steps}) reached"),
                                    True, True)))
                    continue
                if looping and isinstance(body[p], Call):
                    tries = (*tries[:p], tries[p] + 1, *tries[p + 1:])
                # Without a GOTO a body runs each step once, so when it fits in the step
                # bound the count cannot matter: kept at 0, it does not keep apart
                # groups that are otherwise alike.
                g.ctx = self._cx(outer, p, steps + 1 if counted else 0, last, tries)
                at.append(g)
            if not at:
                continue
            step = body[p]
            if isinstance(step, Goto):
                cond = self.ground.goto(script, args, p)
                for g in at:
                    outer, _, steps, last, tries = frames[g.ctx]
                    to = step.target - 1 if self._holds(cond, g.state) else p + 1
                    g.ctx = self._cx(outer, to, steps, last, tries)
                    put(g, to)
                continue
            by_try: dict[int, list[_Group]] = {}
            for g in at:
                by_try.setdefault(frames[g.ctx][4][p] if looping else 1, []).append(g)
            for attempt, gs in by_try.items():
                for g, fl in self._g_step(step, b, path, p, attempt, gs, inner):
                    if fl is None:
                        put(g, p + 1)
                    else:
                        out.append((g, fl))
        return out

    def _g_step(self, step: Call, b: dict[str, str], path: tuple[str, ...], p: int,
                attempt: int, groups: list[_Group], inner: list[str]
                ) -> list[tuple[_Group, _Fail | None]]:
        """Body entry ``p`` (a call, its ``attempt``-th execution) for ``groups``: each
        group with its failure if it leaves the script (its context then the caller's),
        else None (its context at ``p + 1``)."""
        frames = self._frames
        sub_args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = (*path, step_label(p, call_label(step.name, sub_args), attempt))
        out: list[tuple[_Group, _Fail | None]] = []
        for g, fl in self._g_call(target, sub_args, child, groups, inner):
            outer, _, steps, last, tries = frames[g.ctx]
            if fl is None:
                g.ctx = self._cx(outer, p + 1, steps, last, tries)
                out.append((g, None))
                continue
            if self.mode == "strict" or fl[4] or not fl[3]:
                # This script did start: to its caller it failed while running. A step that
                # could not start ends the whole run, in both semantics: fatal from here up.
                g.ctx = outer
                out.append((g, (fl[0], fl[1], fl[2], True, fl[4] or not fl[3])))
                continue
            if isinstance(target, Script):
                g.cul = self._g_blame(g.cul, self.ground.effect(target, sub_args), g.state,
                                      fl[1])
            g.ctx = self._cx(outer, p + 1, steps, fl[1], tries)
            out.append((g, None))
        return out

    def _g_loop_root(self, script: Script, args: tuple[str, ...], cul: _Culprits, last: int,
                     here: int) -> int:
        """The root cause of a run that reached the step bound: the earliest-blamed unmet
        literal the script's GOTOs test (interpreter._loop_root), else the last failure,
        else the script."""
        tested = self._tested_atoms(script, args)
        for lit, root in cul:
            if self._lit_of[lit].atom in tested:
                return root
        return last if last != NONE else here

    def _tested_atoms(self, script: Script, args: tuple[str, ...]) -> frozenset[Atom]:
        key = (script.name, args)
        t = self._tested.get(key)
        if t is None:
            t = self._tested[key] = loop_atoms(script, self.ground.binding(script, args))
        return t

    def _cx(self, outer: int, pc: int, steps: int, last: int, tries: tuple[int, ...]) -> int:
        """The id of a script frame's context: the caller's context id, the program
        counter, the steps taken, the last failure's root cause (an id, or NONE) and how
        often each body entry ran (empty for a body without GOTO)."""
        k = (outer, pc, steps, last, tries)
        i = self._frame_id.get(k)
        if i is None:
            i = self._frame_id[k] = len(self._frames)
            self._frames.append(k)
        return i

    def _g_finish(self, script: Script, args: tuple[str, ...], path: tuple[str, ...],
                  groups: list[_Group]) -> list[tuple[_Group, _Fail | None]]:
        end = self._pid((*path, END))
        out: list[tuple[_Group, _Fail | None]] = []
        for g in groups:
            outer, _, _, last, _ = self._frames[g.ctx]
            k = (end, g.state, g.cul, last)
            t = self._end_memo.get(k)
            if t is None:
                t = self._end_memo[k] = self._g_end(script, args, end, g.state, g.cul, last)
            g.ctx = outer
            g.state, g.cul, f = t
            out.append((g, f))
        return out

    def _g_end(self, script: Script, args: tuple[str, ...], end: int,
               state: frozenset[Atom], cul: _Culprits, last: int
               ) -> tuple[frozenset[Atom], _Culprits, _Fail | None]:
        """A script that ran to its end, from one configuration: Σ (and a plan's goal)."""
        effect = self.ground.effect(script, args)
        if self.mode == "strict":
            # Algorithm 1, line 29: a script that ran to its end applies its Σ.
            state = apply(state, effect)
            cul = self._heal(cul, state)
        missing = tuple(lit for lit in effect if not lit.holds(state))
        what = "success condition"
        if not missing and script.goal is not None and not dnf_holds(script.goal, state):
            missing, what = unmet(script.goal, state), "goal"
        if not missing:
            return state, cul, None
        root = self._g_root(cul, missing, last if last != NONE else end)
        return state, cul, (end, root, self._rid(f"{what} not met at the end: "
                                                 f"{', '.join(map(str, missing))}"),
                            True, False)

    def _chunk(self, n: int, rng: np.random.Generator, states: Counter[bytes]
               ) -> tuple[np.ndarray, ...]:
        self.rng = rng
        # Column-major: conditions read a few columns of many rollouts.
        self.S = np.asfortranarray(np.tile(self.init_row, (n, 1)))
        self.D = np.zeros(n)
        self.clock = 0
        if self.mode == "monitor":
            nb = len(self._blameable)
            self.cul = np.full((n, nb), NONE, dtype=np.int64)
            self.cul_t = np.zeros((n, nb), dtype=np.int64)
            self._blame_of_col: dict[int, list[tuple[int, bool]]] = {}
            for (c, pol), j in self._blameable.items():
                self._blame_of_col.setdefault(c, []).append((j, pol))
        label = task_label(self.target.name, self.args)
        rows = np.arange(n)
        f = self._call(self.target, self.args, (label,), rows, [])
        failed = f.failed
        if failed.any():
            packed = np.packbits(self.S[failed], axis=1)
            if packed.shape[1] <= 8:
                # Up to 64 atoms: each state is one integer, and a 1-D unique is quick.
                wide = np.zeros((len(packed), 8), dtype=np.uint8)
                wide[:, :packed.shape[1]] = packed
                keys1, counts = np.unique(wide.view(np.uint64).ravel(), return_counts=True)
                width = packed.shape[1]
                for k, c in zip(keys1.tolist(), counts.tolist(), strict=True):
                    states[np.array([k], dtype=np.uint64).view(np.uint8)[:width].tobytes()] \
                        += int(c)
            else:
                keys, counts = np.unique(packed, axis=0, return_counts=True)
                for k, c in zip(keys, counts, strict=True):
                    states[k.tobytes()] += int(c)
        return ~failed, self.D.copy(), f.stop, f.root, f.reason

    # --- the culprit table (monitor) ----------------------------------------------------
    def _heal_col(self, rows: Rows, col: int, value: np.ndarray) -> None:
        """Forget the culprits of column ``col``'s literals that ``value`` now makes hold."""
        for j, pol in self._blame_of_col.get(col, ()):
            held = value == pol
            if held.any():
                self.cul[rows[held], j] = NONE

    def _blame(self, rows: Rows, conj: Conj, root: np.ndarray) -> None:
        """setdefault(lit, root) for each literal of ``conj`` not holding, in order."""
        if self.mode != "monitor" or not len(rows):
            return
        for lit in conj:
            j = self._blameable[(self.col[lit.atom], lit.positive)]
            col = self.col[lit.atom]
            unmet = self.S[rows, col] != lit.positive
            fresh = unmet & (self.cul[rows, j] == NONE)
            if fresh.any():
                r = rows[fresh]
                self.clock += 1
                self.cul[r, j] = root[fresh]
                self.cul_t[r, j] = self.clock

    def _root_of(self, rows: Rows, missing: list[Conj], which: np.ndarray,
                 here: np.ndarray) -> np.ndarray:
        """Per rollout: the earliest-blamed culprit among its unmet literals (its
        ``missing[which[i]]``), else ``here[i]``."""
        out = here.copy()
        if self.mode != "monitor":
            return out
        for k, conj in enumerate(missing):
            sel = which == k
            if not sel.any():
                continue
            idx = [self._blameable[(self.col[lit.atom], lit.positive)] for lit in conj
                   if (self.col[lit.atom], lit.positive) in self._blameable]
            if not idx:
                continue
            r = rows[sel]
            loc = self.cul[np.ix_(r, idx)]
            t = np.where(loc != NONE, self.cul_t[np.ix_(r, idx)], np.iinfo(np.int64).max)
            best = np.argmin(t, axis=1)
            pick = loc[np.arange(len(r)), best]
            has = pick != NONE
            sub = out[sel]
            sub[has] = pick[has]
            out[sel] = sub
        return out

    # --- calls --------------------------------------------------------------------------
    def _unmet(self, cond: _Cond, rows: Rows) -> tuple[list[Conj], np.ndarray]:
        """Per rollout, the unmet literals of the disjunct closest to holding (fewest
        unmet, then first), as an index into the returned list of literal tuples."""
        if not cond.conjs:
            return [()], np.zeros(len(rows), dtype=np.int64)
        miss = [cond.missing(self.S, rows, k) for k in range(len(cond.conjs))]
        counts = np.stack([m.sum(axis=1) for m in miss], axis=1)
        best = np.argmin(counts, axis=1)
        out: list[Conj] = []
        which = np.empty(len(rows), dtype=np.int64)
        for k in np.flatnonzero(np.bincount(best)):
            sel = best == k
            conj = cond.conjs[k][2]
            m = miss[k][sel]
            base = len(out)
            if m.shape[1] <= 62:
                # Each row's pattern of unmet literals as one integer: a 1-D unique.
                code = m.astype(np.int64) @ (np.int64(1) << np.arange(m.shape[1],
                                                                       dtype=np.int64))
                codes, inv = np.unique(code, return_inverse=True)
                for c in codes.tolist():
                    out.append(tuple(lit for j, lit in enumerate(conj) if c >> j & 1))
            else:
                pats, inv = np.unique(m, axis=0, return_inverse=True)
                for p in pats:
                    out.append(tuple(lit for lit, bit in zip(conj, p, strict=True) if bit))
            which[sel] = base + inv.ravel()
        return out, which

    def _call(self, target: Target, args: tuple[str, ...], path: tuple[str, ...],
              rows: Rows, stack: list[str]) -> _Fails:
        fails = _Fails.none(len(rows))
        b = binding_of(target.params, args)
        here = self._pid(path)
        alive = np.ones(len(rows), dtype=bool)
        for what, dnf in (("pre-condition", target.pre), ("operating condition",
                                                          target.operating)):
            cond = self._cond(ground_dnf(dnf, b))
            ok = cond.holds(self.S, rows[alive])
            if ok.all():
                continue
            bad_rows = rows[alive][~ok]
            missing, which = self._unmet(cond, bad_rows)
            reason = np.array([self._rid(f"{what} not met: {', '.join(map(str, m))}")
                               for m in missing], dtype=np.int64)[which]
            root = self._root_of(bad_rows, missing, which,
                                 np.full(len(bad_rows), here, dtype=np.int64))
            mask = np.zeros(len(rows), dtype=bool)
            pos = np.flatnonzero(alive)[~ok]
            mask[pos] = True
            full_reason = np.full(len(rows), NONE, dtype=np.int64)
            full_root = full_reason.copy()
            full_reason[pos], full_root[pos] = reason, root
            fails.set(mask, started=False, stop=here, root=full_root, reason=full_reason)
            alive[pos] = False
        go = np.flatnonzero(alive)
        if len(go):
            if isinstance(target, Action):
                sub = self._primitive(target, args, b, path, here, rows[go])
            else:
                sub = self._script(target, args, b, path, here, rows[go], stack)
            for name in ("failed", "started", "fatal", "stop", "root", "reason"):
                getattr(fails, name)[go] = getattr(sub, name)
        return fails

    def _model(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
               ) -> ActionModel:
        key = (action.name, args, piset)
        m = self._models.get(key)
        if m is None:
            m = self._models[key] = self.model.model_of(action, args, piset)
            self.backoffs.update(m.backoffs)
            self.borrowed.update(m.borrowed)
        return m

    def _primitive(self, action: Action, args: tuple[str, ...], b: dict[str, str],
                   path: tuple[str, ...], here: int, rows: Rows) -> _Fails:
        fails = _Fails.none(len(rows))
        pre = self._cond(ground_dnf(action.pre, b))
        k = len(pre.conjs)
        code = np.zeros(len(rows), dtype=np.int64)
        if k > 1:  # with one disjunct, it holds wherever the action started
            for i in range(k):
                code |= pre.conj(self.S, rows, i).astype(np.int64) << i
        else:
            code[:] = 1 if k else 0
        effects = ground_conj(action.effects, b)
        for c in np.flatnonzero(np.bincount(code)):
            sel = np.flatnonzero(code == c) if k > 1 else np.arange(len(rows))
            r = rows[sel]
            piset = frozenset(i for i in range(k) if int(c) >> i & 1)
            plan = self._branch_plan(action, args, piset)
            self.draws.append(("random", len(r), 0.0))
            u = self.rng.random(len(r))
            pick = np.minimum(np.searchsorted(plan.cum, u, side="right"), len(plan.cum) - 1)
            # Every branch's STRIPS updates at once: per touched column, keep, clear or set.
            for j, col in enumerate(plan.cols.tolist()):
                cur = self.S[:, col][r]
                new = (cur & plan.keep[pick, j]) | plan.put[pick, j]
                self.S[r, col] = new
                if self.mode == "monitor":
                    # A culprit is forgotten when its literal holds again: only where this
                    # column just changed can that happen.
                    changed = cur != new
                    if changed.any():
                        self._heal_col(r[changed], col, new[changed])
            label = plan.label[pick]
            for li in np.flatnonzero(np.bincount(label)):
                s = label == li
                self.D[r[s]] += _draw(plan.durations[li], self.rng, int(s.sum()), self.draws)
            bad = ~plan.ok[pick]
            if bad.any():
                mask = np.zeros(len(rows), dtype=bool)
                mask[sel[bad]] = True
                reason = np.full(len(rows), NONE, dtype=np.int64)
                reason[sel[bad]] = plan.reason[pick[bad]]
                fails.set(mask, started=True, stop=here, root=here, reason=reason)
                self._blame(r[bad], effects, np.full(int(bad.sum()), here, dtype=np.int64))
        return fails

    def _branch_plan(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
                     ) -> _Plan:
        """The learned branches of ``action(args)`` under ``piset``, compiled to arrays."""
        key = (action.name, args, piset)
        plan = self._plans.get(key)
        if plan is not None:
            return plan
        m = self._model(action, args, piset)
        # What the branches do is the same under every posterior draw (only probabilities
        # and durations differ): compiled once per shape.
        shape = (key, tuple((br.groups_ok, br.modes) for br in m.branches))
        s = self._shapes.get(shape)
        if s is None:
            s = self._shapes[shape] = self._compile(action, m)
        cols, keep, put, label, ok, reason, sig, labels = s
        plan = _Plan(np.cumsum([br.prob for br in m.branches]), cols, keep, put, label,
                     [m.durations[lb] for lb in labels], ok, reason, sig)
        self._plans[key] = plan
        return plan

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
        reason = [self._rid("success condition not met: " + ", ".join(
            failure_text(action, br.groups_ok, br.modes))) if not all(br.groups_ok) else NONE
            for br in m.branches]
        sig = tuple(self._sig_id.setdefault((br.updates, r), len(self._sig_id))
                    for br, r in zip(m.branches, reason, strict=True))
        return (np.array(list(touched), dtype=np.int64), keep, put,
                np.array([labels.index(br.label) for br in m.branches], dtype=np.int64),
                np.array([all(br.groups_ok) for br in m.branches], dtype=bool),
                np.array(reason, dtype=np.int64), sig, labels)

    def _script(self, script: Script, args: tuple[str, ...], b: dict[str, str],
                path: tuple[str, ...], here: int, rows: Rows, stack: list[str]) -> _Fails:
        fails = _Fails.none(len(rows))
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            fails.set(np.ones(len(rows), dtype=bool), started=True, stop=here, root=here,
                      reason=self._rid(f"depth bound ({script.max_depth}) reached"),
                      fatal=True)
            return fails
        inner = [*stack, script.name]
        n = len(rows)
        pc = np.zeros(n, dtype=np.int64)
        steps = np.zeros(n, dtype=np.int64)
        last_root = np.full(n, NONE, dtype=np.int64)
        active = np.ones(n, dtype=bool)
        body = script.body
        # Executions of each body entry per rollout: only a GOTO makes an entry run again.
        tries = np.zeros((n, len(body)), dtype=np.int64) \
            if any(isinstance(s, Goto) for s in body) else None
        while True:
            live = np.flatnonzero(active & (pc < len(body)))
            if not len(live):
                break
            for p in np.flatnonzero(np.bincount(pc[live])):
                # pc moves as steps run: take the rollouts at p now, and still running.
                at = live[(pc[live] == p) & active[live]]
                if not len(at):
                    continue
                steps[at] += 1
                over = at[steps[at] > script.max_steps]
                if len(over):
                    mask = np.zeros(n, dtype=bool)
                    mask[over] = True
                    root = np.full(n, NONE, dtype=np.int64)
                    root[over] = self._loop_root(script, args, rows[over], last_root[over],
                                                 here)
                    fails.set(mask, started=True, stop=here, root=root,
                              reason=self._rid(f"step bound ({script.max_steps}) reached"),
                              fatal=True)
                    active[over] = False
                    at = at[steps[at] <= script.max_steps]
                    if not len(at):
                        continue
                step = body[p]
                if isinstance(step, Goto):
                    jump = self._cond(ground_dnf(step.condition, b)).holds(self.S, rows[at])
                    pc[at] = np.where(jump, step.target - 1, p + 1)
                    continue
                pc[at] = p + 1
                if tries is None:
                    by_try = [(1, at)]
                else:
                    tries[at, p] += 1
                    k_at = tries[at, p]
                    by_try = [(k, at[k_at == k]) for k in np.unique(k_at).tolist()]
                for attempt, sub in by_try:
                    self._step(step, b, path, int(p), attempt, rows, sub, inner,
                               _FrameArrays(last_root, active, fails))
        done = np.flatnonzero(active)
        if len(done):
            self._finish(script, b, path, rows, done, last_root, fails)
        return fails

    def _step(self, step: Call, b: dict[str, str], path: tuple[str, ...], p: int,
              attempt: int, rows: Rows, at: np.ndarray, inner: list[str],
              frame: _FrameArrays) -> None:
        """Body entry ``p`` (a call, its ``attempt``-th execution) for the rollouts ``at``
        of the script's ``rows``: the failed ones recorded in ``frame``, those whose
        failure leaves the script made inactive."""
        sub_args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = (*path, step_label(p, call_label(step.name, sub_args), attempt))
        f = self._call(target, sub_args, child, rows[at], inner)
        if not f.failed.any():
            return
        fi = np.flatnonzero(f.failed)
        fr = at[fi]
        frame.last_root[fr] = f.root[fi]
        # A step that could not start ends the whole run, in both semantics: fatal from
        # here up, as a bound is.
        fatal = f.fatal[fi] | ~f.started[fi]
        end_now = np.ones(len(fi), dtype=bool) if self.mode == "strict" else fatal
        if isinstance(target, Script) and not end_now.all():
            go = ~end_now
            self._blame(rows[fr[go]], ground_conj(target.effect,
                                                  binding_of(target.params, sub_args)),
                        f.root[fi][go])
        if not end_now.any():
            return
        n = len(rows)
        e = fr[end_now]
        mask = np.zeros(n, dtype=bool)
        mask[e] = True
        full = {k: np.full(n, NONE, dtype=np.int64) for k in ("stop", "root", "reason")}
        full["stop"][e] = f.stop[fi][end_now]
        full["root"][e] = f.root[fi][end_now]
        full["reason"][e] = f.reason[fi][end_now]
        frame.fails.set(mask, started=True, stop=full["stop"], root=full["root"],
                        reason=full["reason"])
        frame.fails.fatal[e] = fatal[end_now]
        frame.active[e] = False

    def _loop_root(self, script: Script, args: tuple[str, ...], rows: Rows,
                   last: np.ndarray, here: int) -> np.ndarray:
        """Per rollout that reached the step bound: the earliest-blamed unmet literal the
        script's GOTOs test (interpreter._loop_root), else its last failure, else the
        script."""
        fallback = np.where(last != NONE, last, here)
        tested = sorted(self._tested_atoms(script, args), key=str)
        conj = tuple(Literal(a, pol) for a in tested for pol in (True, False))
        return self._root_of(rows, [conj], np.zeros(len(rows), dtype=np.int64), fallback)

    def _finish(self, script: Script, b: dict[str, str], path: tuple[str, ...], rows: Rows,
                done: np.ndarray, last_root: np.ndarray, fails: _Fails) -> None:
        r = rows[done]
        effect = ground_conj(script.effect, b)
        if self.mode == "strict":
            neg = [self.col[lit.atom] for lit in effect if not lit.positive]
            pos = [self.col[lit.atom] for lit in effect if lit.positive]
            if neg:
                self.S[np.ix_(r, neg)] = False
            if pos:
                self.S[np.ix_(r, pos)] = True
            # Strict semantics keeps no culprits, so there is nothing to heal here.
        eff = self._cond((effect,))
        ok = eff.holds(self.S, r) if effect else np.ones(len(r), dtype=bool)
        end = self._pid((*path, END))
        n = len(rows)
        # Unmet Σ literals first; only where Σ holds does the goal (of a plan) count.
        if not ok.all():
            bad = np.flatnonzero(~ok)
            missing, which = self._unmet(eff, r[bad])
            self._fail_end(rows, done[bad], missing, which, "success condition", last_root,
                           end, fails, n)
        if script.goal is not None and ok.any():
            good = np.flatnonzero(ok)
            goal = self._cond(script.goal)
            reached = goal.holds(self.S, r[good])
            if not reached.all():
                g = good[~reached]
                missing, which = self._unmet(goal, r[g])
                self._fail_end(rows, done[g], missing, which, "goal", last_root, end, fails, n)

    def _fail_end(self, rows: Rows, where: np.ndarray, missing: list[Conj], which: np.ndarray,
                  what: str, last_root: np.ndarray, end: int, fails: _Fails, n: int) -> None:
        here = np.where(last_root[where] != NONE, last_root[where], end)
        root = self._root_of(rows[where], missing, which, here)
        reason = np.array([self._rid(f"{what} not met at the end: {', '.join(map(str, m))}")
                           for m in missing], dtype=np.int64)[which]
        mask = np.zeros(n, dtype=bool)
        mask[where] = True
        full_root = np.full(n, NONE, dtype=np.int64)
        full_reason = full_root.copy()
        full_root[where], full_reason[where] = root, reason
        fails.set(mask, started=True, stop=end, root=full_root, reason=full_reason)


def _draw(d: Durations, rng: np.random.Generator, n: int,
          log: list[tuple[str, int, float]], rows: np.ndarray | None = None) -> np.ndarray:
    """``n`` draws of :meth:`Durations.draw`, at once; with ``rows``, only those of the
    ``n`` (the stream is the same, the work on the rest is skipped where it can be)."""
    if d.samples is not None and d.weights is not None:
        log.append(("random", n, 0.0))
        u = rng.random(n)
        out_w: np.ndarray = np.take(d.samples, d.pick(u if rows is None else u[rows]))
        return out_w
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


def replay_draws(draws: list[tuple[str, int, float]], rng: np.random.Generator) -> None:
    """Draw the same random numbers as a run that logged ``draws``, and nothing else: the
    floor under any engine that consumes them."""
    for kind, n, x in draws:
        if kind == "random":
            rng.random(n)
        elif kind == "integers":
            rng.integers(int(x), size=n)
        else:
            rng.gamma(x, 1.0, size=n)


