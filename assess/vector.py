"""The vectorized Monte-Carlo engine: many rollouts of one task at once, in numpy.

It has exactly the semantics of the reference interpreter (:mod:`selfassess.assess.
interpreter`, docs/semantics.md), strict and monitor, over the learned-model world; the
tests hold the two to the same distributions and both to the exact evaluator. What differs
is how the work is laid out:

- **State**: a boolean matrix, rollouts × the task's relevant ground atoms (every atom a
  condition, effect or failure mode of a call the task can reach mentions, and the initial
  state's).
- **Control**: the interpreter's recursion over the (static) call tree, each call executed
  for the subset of rollouts that reach it, with a program counter per rollout inside each
  script so that ``IF φ GOTO n`` loops run rollout by rollout.
- **Sampling**: for each ground primitive and each set of pre-condition disjuncts that holds,
  the learned outcome branches are drawn for all rollouts there with one ``searchsorted``,
  their STRIPS updates applied column-wise, and durations drawn in bulk.
- **Root causes** (monitor semantics): the interpreter's culprit table, literal → who was
  blamed first, becomes two arrays per blameable literal (who, and when, per rollout).

Rollouts run in chunks of :data:`CHUNK`, each with its own generator seeded by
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

from selfassess.assess.interpreter import END, Mode, Target, call_label, failure_text, unmet
from selfassess.assess.learning import (
    ActionModel,
    Backoff,
    Durations,
    LearnedModel,
    PosteriorModel,
    pre_set,
)
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Dnf,
    Goto,
    Script,
    apply,
    binding_of,
    dnf_holds,
    ground_conj,
    ground_dnf,
)

CHUNK = 65536  # rollouts per chunk: fixed, so that results do not depend on the machine
NONE = -1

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

    def __len__(self) -> int:
        return len(self.success)


class VectorEngine:
    """Rollouts of ``target(args)`` from ``init`` under ``model``, many at a time."""

    def __init__(self, model: LearnedModel | PosteriorModel, target: Target,
                 args: tuple[str, ...], init: frozenset[Atom], mode: Mode = "strict", *,
                 shared_strict: bool = True, common_random_numbers: bool = False) -> None:
        if mode not in ("strict", "monitor"):
            raise ValueError(f"unknown mode {mode!r}; valid: strict, monitor")
        self.model, self.target, self.args, self.init, self.mode = model, target, args, \
            init, mode
        # The strict semantics runs on one shared state (see _chunk_strict); False runs it
        # on the general per-rollout state instead, which the tests use to check one
        # against the other.
        self.shared_strict = shared_strict
        # With common random numbers, strict semantics on the shared state keys its random
        # numbers by ground action (so the plans of one ranking are paired); without, it
        # draws them in sequence, as the general engine does.
        self.crn = common_random_numbers and shared_strict
        self.domain = model.domain
        self.col: dict[Atom, int] = {}
        for a in sorted(init, key=str):
            self._column(a)
        self._blameable: dict[tuple[int, bool], int] = {}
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
        self._ground: dict[tuple[str, tuple[str, ...]],
                           tuple[dict[str, str], tuple[tuple[str, Dnf], ...]]] = {}
        self.backoffs: set[Backoff] = set()
        # Every bulk draw, (kind, size, parameter): what a benchmark replays as its floor.
        self.draws: list[tuple[str, int, float]] = []

    def use_model(self, model: LearnedModel | PosteriorModel) -> None:
        """Simulate under another model of the same domain from now on (a posterior draw):
        the compiled task is kept, the learned branches are not."""
        self.model = model
        self._models.clear()
        self._plans.clear()
        self.backoffs = set()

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
        b = binding_of(target.params, args)
        for dnf in (target.pre, target.operating):
            for c in ground_dnf(dnf, b):
                self._lits(c)
        if isinstance(target, Action):
            for g in target.groups:
                self._lits(ground_conj(g.literals, b))
            for f in target.failures:
                self._lits(ground_conj(f.literals, b))
            self._blame_lits(ground_conj(target.effects, b))
            return
        self._lits(ground_conj(target.effect, b))
        self._blame_lits(ground_conj(target.effect, b))
        for f in target.failures:
            self._lits(ground_conj(f.literals, b))
        if target.goal is not None:
            for c in target.goal:
                self._lits(c)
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
        for chunk, start in enumerate(range(0, runs, CHUNK)):
            n = min(CHUNK, runs - start)
            rng = np.random.default_rng([seed, chunk])
            self._seed, self._chunk_i = seed, chunk
            shared = self.mode == "strict" and self.shared_strict
            parts.append(self._chunk_strict(n, rng, states) if shared
                         else self._chunk(n, rng, states))
            done += n
            if progress is not None:
                progress(done)
        cat = [np.concatenate(x) for x in zip(*parts, strict=True)]
        return VectorRuns(cat[0], cat[1], cat[2], cat[3], cat[4], self.paths, self.reasons,
                          self.atoms, states, tuple(sorted(self.backoffs, key=str)))

    # --- strict semantics: one shared state ---------------------------------------------
    # Under the strict semantics a failed step ends the run, and every action has exactly
    # one branch in which all its groups succeed. So the rollouts still running have all
    # seen the same branches and are in one and the same state: the state, the program
    # counters and every condition are computed once, and only what differs between the
    # rollouts (which branch each one drew, its duration) is an array.

    def _chunk_strict(self, n: int, rng: np.random.Generator, states: Counter[bytes]
                      ) -> tuple[np.ndarray, ...]:
        self.rng = rng
        self._n = n
        self._occ: dict[tuple[str, tuple[str, ...]], int] = {}
        self.D = np.zeros(n)
        self.stop_a = np.full(n, NONE, dtype=np.int64)
        self.root_a = self.stop_a.copy()
        self.reason_a = self.stop_a.copy()
        self.states = states
        label = call_label(self.target.name, self.args) \
            if not self.target.name.startswith("plan:") else self.target.name
        # The rollouts still running and their durations so far, aligned: a run's total is
        # written to D when it fails or finishes, never scattered step by step.
        alive, d, _ = self._s_call(self.target, self.args, (label,), np.arange(n),
                                   np.zeros(n), self.init, [])
        self.D[alive] = d
        success = np.zeros(n, dtype=bool)
        success[alive] = True
        return success, self.D, self.stop_a, self.root_a, self.reason_a

    def _grounded(self, target: Target, args: tuple[str, ...]
                  ) -> tuple[dict[str, str], tuple[tuple[str, Dnf], ...]]:
        """The call's binding and its ground Π and Ω, made once per engine."""
        key = (target.name, args)
        g = self._ground.get(key)
        if g is None:
            b = binding_of(target.params, args)
            g = self._ground[key] = (b, (("pre-condition", ground_dnf(target.pre, b)),
                                         ("operating condition",
                                          ground_dnf(target.operating, b))))
        return g

    def _s_fail(self, rows: Rows, d: np.ndarray, stop: int, reason: int,
                state: frozenset[Atom]) -> None:
        # Strict semantics has no culprits to consult: the root cause is where it stopped.
        self.D[rows] = d
        self.stop_a[rows] = stop
        self.root_a[rows] = stop
        self.reason_a[rows] = reason
        row = np.zeros(len(self.atoms), dtype=bool)
        for a in state:
            row[self.col[a]] = True
        self.states[np.packbits(row).tobytes()] += len(rows)

    def _s_call(self, target: Target, args: tuple[str, ...], path: tuple[str, ...],
                alive: Rows, d: np.ndarray, state: frozenset[Atom], stack: list[str]
                ) -> tuple[Rows, np.ndarray, frozenset[Atom]]:
        b, conds = self._grounded(target, args)
        here = self._pid(path)
        for what, g in conds:
            if not dnf_holds(g, state):
                text = ", ".join(map(str, unmet(g, state)))
                self._s_fail(alive, d, here, self._rid(f"{what} not met: {text}"), state)
                return alive[:0], d[:0], state
        if isinstance(target, Action):
            return self._s_primitive(target, args, here, alive, d, state)
        return self._s_script(target, args, b, path, here, alive, d, state, stack)

    def _s_primitive(self, action: Action, args: tuple[str, ...], here: int, alive: Rows,
                     d: np.ndarray, state: frozenset[Atom]
                     ) -> tuple[Rows, np.ndarray, frozenset[Atom]]:
        piset = pre_set(action, args, state)
        m = self._model(action, args, piset)
        plan = self._branch_plan(action, args, piset)
        n = len(alive)
        rng = self.rng
        if self.crn:
            # Common random numbers: the k-th execution of this ground action in rollout i
            # draws from a stream of its own, keyed by (seed, chunk, action, k), so that
            # another plan executing it too sees the same outcome in rollout i.
            key = (action.name, args)
            occ = self._occ.get(key, 0)
            self._occ[key] = occ + 1
            tag = zlib.crc32(call_label(action.name, args).encode())
            g = np.random.default_rng([self._seed, self._chunk_i, tag, occ, 0])
            self.draws.append(("random", self._n, 0.0))
            u = g.random(self._n)[alive]
            rng = np.random.default_rng([self._seed, self._chunk_i, tag, occ, 1])
        else:
            self.draws.append(("random", n, 0.0))
            u = rng.random(n)
        # Branch 0 is the one where every group succeeds (each group lists success first),
        # so one comparison tells the survivors; only the few that failed need their branch.
        # Durations are drawn label by label in the same order as the general engine.
        if plan.ok[0]:
            failed = np.flatnonzero(u >= plan.cum[0])
            n_ok = n - len(failed)
            dur_ok: np.ndarray | None = None
            if self.crn and n_ok:
                # The successful ones' durations are paired across plans too: drawn for the
                # whole chunk, then taken for the rollouts still running.
                keep0 = np.ones(n, dtype=bool)
                keep0[failed] = False
                dur_ok = _draw(plan.durations[0], rng, self._n, self.draws,
                               rows=alive[keep0])
            elif n_ok:
                dur_ok = _draw(plan.durations[0], rng, n_ok, self.draws)
            if len(failed):
                pick = np.minimum(np.searchsorted(plan.cum, u[failed], side="right"),
                                  len(plan.cum) - 1)
                df = d[failed]
                label = plan.label[pick]
                for li in np.flatnonzero(np.bincount(label)):
                    sel = label == li
                    df[sel] += _draw(plan.durations[li], rng, int(sel.sum()), self.draws)
                rows = alive[failed]
                for bi in np.flatnonzero(np.bincount(pick)):
                    sel = pick == bi
                    self._s_fail(rows[sel], df[sel], here, int(plan.reason[bi]),
                                 self._after(m, int(bi), state))
                keep = np.ones(n, dtype=bool)
                keep[failed] = False
                alive, d = alive[keep], d[keep]
                if dur_ok is not None:
                    d += dur_ok
            elif dur_ok is not None:
                d = d + dur_ok  # a new array: the caller's is not ours to change
            return alive, d, self._after(m, 0, state)
        # No branch where everything succeeds (a group learned to always fail): all fail.
        pick = np.minimum(np.searchsorted(plan.cum, u, side="right"), len(plan.cum) - 1)
        d = d.copy()
        label = plan.label[pick]
        for li in np.flatnonzero(np.bincount(label)):
            sel = label == li
            d[sel] += _draw(plan.durations[li], rng, int(sel.sum()), self.draws)
        for bi in np.flatnonzero(np.bincount(pick)):
            sel = pick == bi
            self._s_fail(alive[sel], d[sel], here, int(plan.reason[bi]),
                         self._after(m, int(bi), state))
        return alive[:0], d[:0], state

    @staticmethod
    def _after(m: ActionModel, bi: int, state: frozenset[Atom]) -> frozenset[Atom]:
        for lits in m.branches[bi].updates:
            state = apply(state, lits)
        return state

    def _s_script(self, script: Script, args: tuple[str, ...], b: dict[str, str],
                  path: tuple[str, ...], here: int, alive: Rows, d: np.ndarray,
                  state: frozenset[Atom], stack: list[str]
                  ) -> tuple[Rows, np.ndarray, frozenset[Atom]]:
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            self._s_fail(alive, d, here,
                         self._rid(f"depth bound ({script.max_depth}) reached"), state)
            return alive[:0], d[:0], state
        inner = [*stack, script.name]
        pc = steps = 0
        while pc < len(script.body):
            if not len(alive):
                return alive, d, state
            steps += 1
            if steps > script.max_steps:
                self._s_fail(alive, d, here,
                             self._rid(f"step bound ({script.max_steps}) reached"), state)
                return alive[:0], d[:0], state
            step = script.body[pc]
            if isinstance(step, Goto):
                jump = dnf_holds(ground_dnf(step.condition, b), state)
                pc = step.target - 1 if jump else pc + 1
                continue
            sub_args = tuple(b.get(a, a) for a in step.args)
            target: Target = self.domain.actions.get(step.name) or \
                self.domain.scripts[step.name]
            child = (*path, f"{pc + 1}:{call_label(step.name, sub_args)}")
            alive, d, state = self._s_call(target, sub_args, child, alive, d, state, inner)
            pc += 1
        if not len(alive):
            return alive, d, state
        effect = ground_conj(script.effect, b)
        state = apply(state, effect)  # Algorithm 1, line 29
        missing = tuple(lit for lit in effect if not lit.holds(state))
        what = "success condition"
        if not missing and script.goal is not None and not dnf_holds(script.goal, state):
            missing, what = unmet(script.goal, state), "goal"
        if missing:
            self._s_fail(alive, d, self._pid((*path, END)),
                         self._rid(f"{what} not met at the end: "
                                   f"{', '.join(map(str, missing))}"), state)
            return alive[:0], d[:0], state
        return alive, d, state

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
        label = call_label(self.target.name, self.args) \
            if not self.target.name.startswith("plan:") else self.target.name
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
        plan = _Plan(np.cumsum([br.prob for br in m.branches]),
                     np.array(list(touched), dtype=np.int64), keep, put,
                     np.array([labels.index(br.label) for br in m.branches], dtype=np.int64),
                     [m.durations[lb] for lb in labels],
                     np.array([all(br.groups_ok) for br in m.branches], dtype=bool),
                     np.array(reason, dtype=np.int64))
        self._plans[key] = plan
        return plan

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
                    fails.set(mask, started=True, stop=here, root=here,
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
                sub_args = tuple(b.get(a, a) for a in step.args)
                target: Target = self.domain.actions.get(step.name) or \
                    self.domain.scripts[step.name]
                child = (*path, f"{p + 1}:{call_label(step.name, sub_args)}")
                f = self._call(target, sub_args, child, rows[at], inner)
                pc[at] = p + 1
                if not f.failed.any():
                    continue
                fi = np.flatnonzero(f.failed)
                fr = at[fi]
                if isinstance(target, Script):
                    st = f.started[fi]
                    if st.any():
                        self._blame(rows[fr[st]], ground_conj(target.effect,
                                                              binding_of(target.params,
                                                                         sub_args)),
                                    f.root[fi][st])
                last_root[fr] = f.root[fi]
                end_now = np.ones(len(fi), dtype=bool) if self.mode == "strict" else \
                    f.fatal[fi] | ~f.started[fi]
                if end_now.any():
                    e = fr[end_now]
                    mask = np.zeros(n, dtype=bool)
                    mask[e] = True
                    full = {k: np.full(n, NONE, dtype=np.int64) for k in ("stop", "root",
                                                                          "reason")}
                    full["stop"][e] = f.stop[fi][end_now]
                    full["root"][e] = f.root[fi][end_now]
                    full["reason"][e] = f.reason[fi][end_now]
                    fatal = np.zeros(n, dtype=bool)
                    fatal[e] = f.fatal[fi][end_now]
                    fails.set(mask, started=True, stop=full["stop"], root=full["root"],
                              reason=full["reason"])
                    fails.fatal[e] = fatal[e]
                    active[e] = False
        done = np.flatnonzero(active)
        if len(done):
            self._finish(script, b, path, rows, done, last_root, fails)
        return fails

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
    if d.samples is not None:
        log.append(("integers", n, float(len(d.samples))))
        idx = rng.integers(len(d.samples), size=n)
        out: np.ndarray = d.samples[idx if rows is None else idx[rows]]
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


