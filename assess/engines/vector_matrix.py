"""The per-rollout matrix layout of the vectorized engine.

Each rollout has its row: a boolean matrix of rollouts × the task's relevant ground atoms
(column-major: conditions read a few columns of many rollouts), a program counter per
rollout in each script, and under the monitor semantics the culprit table as two arrays per
blameable literal (who was blamed, and when). Every step is array operations over the
rollouts that reach it, so its work does not grow with how many configurations there are;
the tests hold it against the grouped layout (:mod:`selfassess.assess.engines.vector_grouped`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from selfassess.assess.engines.interpreter import END, Target, call_label, step_label, task_label
from selfassess.assess.engines.vector_task import (
    NONE,
    CompiledTask,
    ConditionColumns,
    Rows,
    draw_durations,
)
from selfassess.domains.model import (
    Action,
    Call,
    Conj,
    Goto,
    Literal,
    Script,
    binding_of,
    ground_conj,
    ground_dnf,
)


@dataclass
class FrameArrays:
    """What a script's body updates, per rollout of the script, as its steps end."""

    last_root: np.ndarray
    active: np.ndarray
    fails: Fails


@dataclass
class Fails:
    """How a call ended for each of its rollouts (aligned with its rows)."""

    failed: np.ndarray
    started: np.ndarray
    fatal: np.ndarray
    stop: np.ndarray
    root: np.ndarray
    reason: np.ndarray

    @classmethod
    def none(cls, n: int) -> Fails:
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


class MatrixLayout:
    """Rollouts of a compiled task, a row each (the module docstring)."""

    def __init__(self, task: CompiledTask) -> None:
        self.task = task
        self.ground, self.domain, self.mode, self.draws = task.ground, task.domain, \
            task.mode, task.draws
        self.col = task.col

    def chunk(self, n: int, rng: np.random.Generator, seed: int, index: int,
              states: Counter[bytes]) -> tuple[np.ndarray, ...]:
        """``n`` rollouts drawing from ``rng``, as :meth:`GroupedLayout.chunk` (the seed
        and the chunk's index are the grouped layout's, for common random numbers)."""
        t = self.task
        self.rng = rng
        # Column-major: conditions read a few columns of many rollouts.
        self.S = np.asfortranarray(np.tile(t.init_row, (n, 1)))
        self.D = np.zeros(n)
        self.clock = 0
        if self.mode == "monitor":
            nb = len(t.blameable)
            self.cul = np.full((n, nb), NONE, dtype=np.int64)
            self.cul_t = np.zeros((n, nb), dtype=np.int64)
            self._blame_of_col: dict[int, list[tuple[int, bool]]] = {}
            for (c, pol), j in t.blameable.items():
                self._blame_of_col.setdefault(c, []).append((j, pol))
        label = task_label(t.target.name, t.args)
        rows = np.arange(n)
        f = self.call(t.target, t.args, (label,), rows, [])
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
    def heal_column(self, rows: Rows, col: int, value: np.ndarray) -> None:
        """Forget the culprits of column ``col``'s literals that ``value`` now makes hold."""
        for j, pol in self._blame_of_col.get(col, ()):
            held = value == pol
            if held.any():
                self.cul[rows[held], j] = NONE

    def blame(self, rows: Rows, conj: Conj, root: np.ndarray) -> None:
        """setdefault(lit, root) for each literal of ``conj`` not holding, in order."""
        if self.mode != "monitor" or not len(rows):
            return
        for lit in conj:
            j = self.task.blameable[(self.col[lit.atom], lit.positive)]
            col = self.col[lit.atom]
            unmet = self.S[rows, col] != lit.positive
            fresh = unmet & (self.cul[rows, j] == NONE)
            if fresh.any():
                r = rows[fresh]
                self.clock += 1
                self.cul[r, j] = root[fresh]
                self.cul_t[r, j] = self.clock

    def root_of(self, rows: Rows, missing: list[Conj], which: np.ndarray,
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
            idx = [self.task.blameable[(self.col[lit.atom], lit.positive)] for lit in conj
                   if (self.col[lit.atom], lit.positive) in self.task.blameable]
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
    def unmet(self, cond: ConditionColumns, rows: Rows) -> tuple[list[Conj], np.ndarray]:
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

    def call(self, target: Target, args: tuple[str, ...], path: tuple[str, ...],
              rows: Rows, stack: list[str]) -> Fails:
        fails = Fails.none(len(rows))
        b = binding_of(target.params, args)
        here = self.task.path_id(path)
        alive = np.ones(len(rows), dtype=bool)
        for what, dnf in (("pre-condition", target.pre), ("operating condition",
                                                          target.operating)):
            cond = self.task.condition(ground_dnf(dnf, b))
            ok = cond.holds(self.S, rows[alive])
            if ok.all():
                continue
            bad_rows = rows[alive][~ok]
            missing, which = self.unmet(cond, bad_rows)
            reason = np.array([self.task.reason_id(f"{what} not met: {', '.join(map(str, m))}")
                               for m in missing], dtype=np.int64)[which]
            root = self.root_of(bad_rows, missing, which,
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
                sub = self.primitive(target, args, b, path, here, rows[go])
            else:
                sub = self.script(target, args, b, path, here, rows[go], stack)
            for name in ("failed", "started", "fatal", "stop", "root", "reason"):
                getattr(fails, name)[go] = getattr(sub, name)
        return fails

    def primitive(self, action: Action, args: tuple[str, ...], b: dict[str, str],
                   path: tuple[str, ...], here: int, rows: Rows) -> Fails:
        fails = Fails.none(len(rows))
        pre = self.task.condition(ground_dnf(action.pre, b))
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
            arrays = self.task.branch_arrays(action, args, piset)
            self.draws.append(("random", len(r), 0.0))
            u = self.rng.random(len(r))
            pick = np.minimum(np.searchsorted(arrays.cum, u, side="right"), len(arrays.cum) - 1)
            # Every branch's STRIPS updates at once: per touched column, keep, clear or set.
            for j, col in enumerate(arrays.cols.tolist()):
                cur = self.S[:, col][r]
                new = (cur & arrays.keep[pick, j]) | arrays.put[pick, j]
                self.S[r, col] = new
                if self.mode == "monitor":
                    # A culprit is forgotten when its literal holds again: only where this
                    # column just changed can that happen.
                    changed = cur != new
                    if changed.any():
                        self.heal_column(r[changed], col, new[changed])
            label = arrays.label[pick]
            for li in np.flatnonzero(np.bincount(label)):
                s = label == li
                self.D[r[s]] += draw_durations(arrays.durations[li], self.rng, int(s.sum()),
                                               self.draws)
            bad = ~arrays.ok[pick]
            if bad.any():
                mask = np.zeros(len(rows), dtype=bool)
                mask[sel[bad]] = True
                reason = np.full(len(rows), NONE, dtype=np.int64)
                reason[sel[bad]] = arrays.reason[pick[bad]]
                fails.set(mask, started=True, stop=here, root=here, reason=reason)
                self.blame(r[bad], effects, np.full(int(bad.sum()), here, dtype=np.int64))
        return fails

    def script(self, script: Script, args: tuple[str, ...], b: dict[str, str],
                path: tuple[str, ...], here: int, rows: Rows, stack: list[str]) -> Fails:
        fails = Fails.none(len(rows))
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            fails.set(np.ones(len(rows), dtype=bool), started=True, stop=here, root=here,
                      reason=self.task.reason_id(f"depth bound ({script.max_depth}) reached"),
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
                    root[over] = self.loop_root(script, args, rows[over], last_root[over],
                                                 here)
                    fails.set(mask, started=True, stop=here, root=root,
                              reason=self.task.reason_id(
                                  f"step bound ({script.max_steps}) reached"),
                              fatal=True)
                    active[over] = False
                    at = at[steps[at] <= script.max_steps]
                    if not len(at):
                        continue
                step = body[p]
                if isinstance(step, Goto):
                    jump = self.task.condition(ground_dnf(step.condition, b)).holds(
                        self.S, rows[at])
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
                    self.step(step, b, path, int(p), attempt, rows, sub, inner,
                               FrameArrays(last_root, active, fails))
        done = np.flatnonzero(active)
        if len(done):
            self.finish(script, b, path, rows, done, last_root, fails)
        return fails

    def step(self, step: Call, b: dict[str, str], path: tuple[str, ...], p: int,
              attempt: int, rows: Rows, at: np.ndarray, inner: list[str],
              frame: FrameArrays) -> None:
        """Body entry ``p`` (a call, its ``attempt``-th execution) for the rollouts ``at``
        of the script's ``rows``: the failed ones recorded in ``frame``, those whose
        failure leaves the script made inactive."""
        sub_args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = (*path, step_label(p, call_label(step.name, sub_args), attempt))
        f = self.call(target, sub_args, child, rows[at], inner)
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
            self.blame(rows[fr[go]], ground_conj(target.effect,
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

    def loop_root(self, script: Script, args: tuple[str, ...], rows: Rows,
                   last: np.ndarray, here: int) -> np.ndarray:
        """Per rollout that reached the step bound: the earliest-blamed unmet literal the
        script's GOTOs test (interpreter._loop_root), else its last failure, else the
        script."""
        fallback = np.where(last != NONE, last, here)
        tested = sorted(self.task.tested_atoms(script, args), key=str)
        conj = tuple(Literal(a, pol) for a in tested for pol in (True, False))
        return self.root_of(rows, [conj], np.zeros(len(rows), dtype=np.int64), fallback)

    def finish(self, script: Script, b: dict[str, str], path: tuple[str, ...], rows: Rows,
                done: np.ndarray, last_root: np.ndarray, fails: Fails) -> None:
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
        eff = self.task.condition((effect,))
        ok = eff.holds(self.S, r) if effect else np.ones(len(r), dtype=bool)
        end = self.task.path_id((*path, END))
        n = len(rows)
        # Unmet Σ literals first; only where Σ holds does the goal (of a plan) count.
        if not ok.all():
            bad = np.flatnonzero(~ok)
            missing, which = self.unmet(eff, r[bad])
            self.fail_end(rows, done[bad], missing, which, "success condition", last_root,
                           end, fails, n)
        if script.goal is not None and ok.any():
            good = np.flatnonzero(ok)
            goal = self.task.condition(script.goal)
            reached = goal.holds(self.S, r[good])
            if not reached.all():
                g = good[~reached]
                missing, which = self.unmet(goal, r[g])
                self.fail_end(rows, done[g], missing, which, "goal", last_root, end, fails, n)

    def fail_end(self, rows: Rows, where: np.ndarray, missing: list[Conj], which: np.ndarray,
                  what: str, last_root: np.ndarray, end: int, fails: Fails, n: int) -> None:
        here = np.where(last_root[where] != NONE, last_root[where], end)
        root = self.root_of(rows[where], missing, which, here)
        reason = np.array([self.task.reason_id(
            f"{what} not met at the end: {', '.join(map(str, m))}")
                           for m in missing], dtype=np.int64)[which]
        mask = np.zeros(n, dtype=bool)
        mask[where] = True
        full_root = np.full(n, NONE, dtype=np.int64)
        full_reason = full_root.copy()
        full_root[where], full_reason[where] = root, reason
        fails.set(mask, started=True, stop=end, root=full_root, reason=full_reason)
