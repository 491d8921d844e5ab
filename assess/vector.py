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

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from selfassess.assess.interpreter import END, Mode, Target, call_label, failure_text
from selfassess.assess.learning import ActionModel, Backoff, LearnedModel
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Dnf,
    Goto,
    Script,
    binding_of,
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

    def holds(self, S: np.ndarray) -> np.ndarray:
        out = np.zeros(len(S), dtype=bool)
        for cols, pols, _ in self.conjs:
            out |= np.all(S[:, cols] == pols, axis=1) if len(cols) else True
        return out

    def each(self, S: np.ndarray) -> np.ndarray:
        """Which disjuncts hold: rollouts × disjuncts."""
        out = np.empty((len(S), len(self.conjs)), dtype=bool)
        for k, (cols, pols, _) in enumerate(self.conjs):
            out[:, k] = np.all(S[:, cols] == pols, axis=1) if len(cols) else True
        return out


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

    def __init__(self, model: LearnedModel, target: Target, args: tuple[str, ...],
                 init: frozenset[Atom], mode: Mode = "strict") -> None:
        if mode not in ("strict", "monitor"):
            raise ValueError(f"unknown mode {mode!r}; valid: strict, monitor")
        self.model, self.target, self.args, self.init, self.mode = model, target, args, \
            init, mode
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
        self.backoffs: set[Backoff] = set()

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
            parts.append(self._chunk(n, np.random.default_rng([seed, chunk]), states))
            done += n
            if progress is not None:
                progress(done)
        cat = [np.concatenate(x) for x in zip(*parts, strict=True)]
        return VectorRuns(cat[0], cat[1], cat[2], cat[3], cat[4], self.paths, self.reasons,
                          self.atoms, states, tuple(sorted(self.backoffs, key=str)))

    def _chunk(self, n: int, rng: np.random.Generator, states: Counter[bytes]
               ) -> tuple[np.ndarray, ...]:
        self.rng = rng
        self.S = np.tile(self.init_row, (n, 1))
        self.D = np.zeros(n)
        self.clock = 0
        if self.mode == "monitor":
            nb = len(self._blameable)
            self.cul = np.full((n, nb), NONE, dtype=np.int64)
            self.cul_t = np.zeros((n, nb), dtype=np.int64)
            self.bcols = np.array([c for c, _ in self._blameable], dtype=np.int64)
            self.bpols = np.array([p for _, p in self._blameable], dtype=bool)
        label = call_label(self.target.name, self.args) \
            if not self.target.name.startswith("plan:") else self.target.name
        rows = np.arange(n)
        f = self._call(self.target, self.args, (label,), rows, [])
        failed = f.failed
        if failed.any():
            packed = np.packbits(self.S[failed], axis=1)
            keys, counts = np.unique(packed, axis=0, return_counts=True)
            for k, c in zip(keys, counts, strict=True):
                states[k.tobytes()] += int(c)
        return ~failed, self.D.copy(), f.stop, f.root, f.reason

    # --- the culprit table (monitor) ----------------------------------------------------
    def _heal(self, rows: Rows) -> None:
        if self.mode != "monitor" or not len(self.bcols):
            return
        holds = self.S[np.ix_(rows, self.bcols)] == self.bpols
        sub = self.cul[rows]
        sub[holds] = NONE
        self.cul[rows] = sub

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
    def _unmet(self, cond: _Cond, S: np.ndarray) -> tuple[list[Conj], np.ndarray]:
        """Per rollout, the unmet literals of the disjunct closest to holding (fewest
        unmet, then first), as an index into the returned list of literal tuples."""
        if not cond.conjs:
            return [()], np.zeros(len(S), dtype=np.int64)
        miss = [S[:, cols] != pols for cols, pols, _ in cond.conjs]
        counts = np.stack([m.sum(axis=1) for m in miss], axis=1)
        best = np.argmin(counts, axis=1)
        out: list[Conj] = []
        which = np.empty(len(S), dtype=np.int64)
        for k in np.unique(best):
            sel = best == k
            pats, inv = np.unique(miss[k][sel], axis=0, return_inverse=True)
            conj = cond.conjs[k][2]
            base = len(out)
            for p in pats:
                out.append(tuple(lit for lit, m in zip(conj, p, strict=True) if m))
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
            S = self.S[rows[alive]]
            ok = cond.holds(S)
            if ok.all():
                continue
            bad_rows = rows[alive][~ok]
            missing, which = self._unmet(cond, self.S[bad_rows])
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
        each = pre.each(self.S[rows])
        code = each @ (1 << np.arange(each.shape[1], dtype=np.int64))
        effects = ground_conj(action.effects, b)
        for c in np.unique(code):
            sel = np.flatnonzero(code == c)
            r = rows[sel]
            piset = frozenset(i for i in range(each.shape[1]) if int(c) >> i & 1)
            m = self._model(action, args, piset)
            cum = np.cumsum([br.prob for br in m.branches])
            u = self.rng.random(len(r))
            pick = np.minimum(np.searchsorted(cum, u, side="right"), len(m.branches) - 1)
            for bi in np.unique(pick):
                br = m.branches[bi]
                s = pick == bi
                rr = r[s]
                for lits in br.updates:
                    neg = [self.col[lit.atom] for lit in lits if not lit.positive]
                    pos = [self.col[lit.atom] for lit in lits if lit.positive]
                    if neg:
                        self.S[np.ix_(rr, neg)] = False
                    if pos:
                        self.S[np.ix_(rr, pos)] = True
                self.D[rr] += _draw(m.durations[br.label], self.rng, len(rr))
                self._heal(rr)
                if all(br.groups_ok):
                    continue
                text = ", ".join(failure_text(action, br.groups_ok, br.modes))
                mask = np.zeros(len(rows), dtype=bool)
                mask[sel[s]] = True
                fails.set(mask, started=True, stop=here, root=here,
                          reason=self._rid(f"success condition not met: {text}"))
                self._blame(rr, effects, np.full(len(rr), here, dtype=np.int64))
        return fails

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
            for p in np.unique(pc[live]):
                at = live[pc[live] == p]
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
                    jump = self._cond(ground_dnf(step.condition, b)).holds(self.S[rows[at]])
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
            self._heal(r)
        eff = self._cond((effect,))
        ok = eff.holds(self.S[r]) if effect else np.ones(len(r), dtype=bool)
        end = self._pid((*path, END))
        n = len(rows)
        # Unmet Σ literals first; only where Σ holds does the goal (of a plan) count.
        if not ok.all():
            bad = np.flatnonzero(~ok)
            missing, which = self._unmet(eff, self.S[r[bad]])
            self._fail_end(rows, done[bad], missing, which, "success condition", last_root,
                           end, fails, n)
        if script.goal is not None and ok.any():
            good = np.flatnonzero(ok)
            goal = self._cond(script.goal)
            reached = goal.holds(self.S[r[good]])
            if not reached.all():
                g = good[~reached]
                missing, which = self._unmet(goal, self.S[r[g]])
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


def _draw(d: object, rng: np.random.Generator, n: int) -> np.ndarray:
    samples = getattr(d, "samples")
    if samples is not None:
        return samples[rng.integers(len(samples), size=n)]
    mean, std = getattr(d, "mean"), getattr(d, "std")
    if std <= 0:
        return np.full(n, mean)
    shape = (mean / std) ** 2
    return rng.gamma(shape, mean / shape, size=n)


