"""The grouped layout of the vectorized engine: rollouts that share a configuration share
its work.

Rollouts only differ by the branches they drew, and most draw the same ones, so at any
point they fall into few *configurations*: the same state, the same culprit table and the
same place in the program (program counter, step count and last failure of every script
frame). A :class:`Group` is one configuration and the rollouts in it: conditions, program
counters, GOTOs and culprits are the interpreter's own, computed once a group on its
frozenset state (and remembered per configuration); only the branch each rollout draws and
its duration are arrays. A primitive splits a group by branch; groups that come to the same
configuration merge again. Under the strict semantics a failed step ends its run, and every
action has exactly one branch in which all groups succeed, so the rollouts still running
are always one group.

A group's place in the program is a *context* id (:meth:`GroupedLayout.context_id`): 0 at
the top, else a frame (the caller's context, program counter, steps taken, the last
failure's root cause, executions of each body entry). A culprit table is the interpreter's
as a tuple of (literal id, blamed location id), in the order blamed.
"""

from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass

import numpy as np

from selfassess.assess.engines.interpreter import (
    END,
    Target,
    call_label,
    step_label,
    task_label,
    unmet,
)
from selfassess.assess.engines.vector_task import (
    CONDITIONS,
    NONE,
    ActionKey,
    BranchArrays,
    CompiledTask,
    Numbering,
    draw_durations,
)
from selfassess.assess.model.action import ActionModel
from selfassess.domains.ground import pre_set
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Dnf,
    Goto,
    Literal,
    Script,
    apply,
    dnf_holds,
)

BATCH = 1024  # groups smaller than this share their draws (see GroupedLayout.primitive)

# How a call ended for a group: (stop, root cause, reason, started, fatal), ids as in
# :class:`~selfassess.assess.engines.vector.VectorRuns`.
Failure = tuple[int, int, int, bool, bool]
# The interpreter's culprit table: (literal id, who was blamed), in the order blamed.
Culprits = tuple[tuple[int, int], ...]
# A script frame's place in the program (see GroupedLayout.context_id).
Frame = tuple[int, int, int, int, tuple[int, ...]]


@dataclass(eq=False, slots=True)
class Group:
    """Rollouts in one configuration (state, culprits, context) and their durations so far.
    ``ctx`` is where they are in the program: an id of :meth:`GroupedLayout.context_id`, 0 at the
    top. The rollouts are kept in parts, (rows, durations) each, so that merging groups
    costs no copy: the parts are joined only where one draw needs them whole."""

    parts: list[tuple[np.ndarray, np.ndarray]]
    n: int
    state: frozenset[Atom]
    cul: Culprits
    ctx: int

    @classmethod
    def of(cls, rows: np.ndarray, d: np.ndarray, state: frozenset[Atom], cul: Culprits,
           ctx: int) -> Group:
        """A group of one part."""
        return cls([(rows, d)], len(rows), state, cul, ctx)

    @classmethod
    def join(cls, groups: list[Group]) -> Group:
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


def remove_positions(rows: np.ndarray, d: np.ndarray, out: np.ndarray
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


class GroupedLayout:
    """Rollouts of a compiled task in groups of one configuration (the module docstring).
    What it remembers per configuration (transitions, ends, starts, culprit tables) holds
    across chunks and posterior draws: it depends on the task, not on the probabilities."""

    def __init__(self, task: CompiledTask, common_random_numbers: bool = False) -> None:
        self.task = task
        self.ground, self.domain, self.mode, self.draws = task.ground, task.domain, \
            task.mode, task.draws
        # With common random numbers, the strict semantics (whose live rollouts are one
        # group) keys its random numbers by ground action, so that the plans of one ranking
        # are paired; without, they are drawn in sequence.
        self.crn = common_random_numbers
        self._holds_memo: dict[tuple[int, frozenset[Atom]], bool] = {}
        self._heal_memo: dict[tuple[Culprits, frozenset[Atom]], Culprits] = {}
        self._after_memo: dict[tuple[object, ...], frozenset[Atom]] = {}
        self._pisets: dict[tuple[str, tuple[str, ...], frozenset[Atom]], frozenset[int]] = {}
        self._literal_ids: Numbering[Literal] = Numbering()
        self._literals = self._literal_ids.values  # by id
        # Context ids: 0 is the top; the rest are (outer, pc, steps, last, tries).
        self._frames: list[Frame] = [(0, 0, 0, NONE, ())]
        self._frame_ids: dict[Frame, int] = {}
        self._blame_memo: dict[tuple[object, ...], Culprits] = {}
        self._to_memo: dict[tuple[object, ...],
                            tuple[frozenset[Atom], Culprits, Failure | None]] = {}
        self._end_memo: dict[tuple[object, ...],
                             tuple[frozenset[Atom], Culprits, Failure | None]] = {}
        self._start_memo: dict[tuple[int, frozenset[Atom], Culprits], Failure | None] = {}
        self._packed_memo: dict[frozenset[Atom], bytes] = {}

    def chunk(self, n: int, rng: np.random.Generator, seed: int, index: int,
              states: Counter[bytes]) -> tuple[np.ndarray, ...]:
        """Chunk ``index`` of the run seeded ``seed``: ``n`` rollouts drawing from ``rng``;
        each failed one's final state counted into ``states`` (packed). Returns success,
        duration, stop, root and reason per rollout."""
        t = self.task
        self.rng = rng
        self._n, self._seed, self._chunk = n, seed, index
        self._occ: dict[tuple[str, tuple[str, ...]], int] = {}
        label = task_label(t.target.name, t.args)
        start = Group.of(np.arange(n), np.zeros(n), t.init, (), 0)
        success = np.zeros(n, dtype=bool)
        duration = np.zeros(n)
        stop = np.full(n, NONE, dtype=np.int64)
        root, reason = stop.copy(), stop.copy()
        for g, f in self.call(t.target, t.args, (label,), [start], []):
            for rows, d in g.parts:
                duration[rows] = d
                if f is None:
                    success[rows] = True
                else:
                    stop[rows], root[rows], reason[rows] = f[0], f[1], f[2]
            if f is not None:
                states[self.packed(g.state)] += g.n
        return success, duration, stop, root, reason

    def packed(self, state: frozenset[Atom]) -> bytes:
        p = self._packed_memo.get(state)
        if p is None:
            row = np.zeros(len(self.task.atoms), dtype=bool)
            for a in state:
                row[self.task.col[a]] = True
            p = self._packed_memo[state] = np.packbits(row).tobytes()
        return p

    def holds(self, dnf: Dnf, state: frozenset[Atom]) -> bool:
        # Keyed by identity: every DNF asked about is one of the engine's cached ground
        # formulas, and frozensets cache their hash.
        key = (id(dnf), state)
        h = self._holds_memo.get(key)
        if h is None:
            h = self._holds_memo[key] = dnf_holds(dnf, state)
        return h

    def literal_id(self, lit: Literal) -> int:
        """The id of a literal a culprit table blames."""
        return self._literal_ids.of(lit)

    def root_cause(self, cul: Culprits, missing: Conj, here: int) -> int:
        # The earliest-blamed of the unmet literals: the first thing that went wrong.
        ids = {self.literal_id(lit) for lit in missing}
        for lit, root in cul:
            if lit in ids:
                return root
        return here

    def heal(self, cul: Culprits, state: frozenset[Atom]) -> Culprits:
        """The culprits whose literal still does not hold in ``state``."""
        if not cul:
            return cul
        key = (cul, state)
        h = self._heal_memo.get(key)
        if h is None:
            h = self._heal_memo[key] = tuple(
                c for c in cul if not self._literals[c[0]].holds(state))
        return h

    def blame(self, cul: Culprits, intended: Conj, state: frozenset[Atom], root: int
                 ) -> Culprits:
        """setdefault(lit, root) for each literal of ``intended`` not holding, in order."""
        key = (cul, id(intended), state, root)  # ``intended``: one of the cached effects
        out = self._blame_memo.get(key)
        if out is None:
            have = {lit for lit, _ in cul}
            add = []
            for lit in intended:
                i = self.literal_id(lit)
                if i not in have and not lit.holds(state):
                    have.add(i)
                    add.append((i, root))
            out = self._blame_memo[key] = cul + tuple(add) if add else cul
        return out

    def after(self, m: ActionModel, arrays: BranchArrays, bi: int, state: frozenset[Atom]
                 ) -> frozenset[Atom]:
        k = (arrays.sig[bi], state)
        s = self._after_memo.get(k)
        if s is None:
            s = self._after_memo[k] = self._apply_branch(m, bi, state)
        return s

    @staticmethod
    def _apply_branch(m: ActionModel, bi: int, state: frozenset[Atom]) -> frozenset[Atom]:
        for lits in m.branches[bi].updates:
            state = apply(state, lits)
        return state

    def call(self, target: Target, args: tuple[str, ...], path: tuple[str, ...],
                groups: list[Group], stack: list[str]) -> list[tuple[Group, Failure | None]]:
        b = self.ground.binding(target, args)
        conds = tuple(zip(CONDITIONS, self.ground.conditions(target, args), strict=True))
        here = self.task.path_id(path)
        out: list[tuple[Group, Failure | None]] = []
        go = []
        for g in groups:
            key = (here, g.state, g.cul)
            f = self._start_memo.get(key, 0)
            if f == 0:
                f = self._start_memo[key] = self.start_failure(conds, g, here)
            if f is None:
                go.append(g)
            else:
                out.append((g, f))  # type: ignore[arg-type]
        if go:
            if isinstance(target, Action):
                out += self.primitive(target, args, here, go)
            else:
                out += self.script(target, args, b, path, here, go, stack)
        return out

    def start_failure(self, conds: tuple[tuple[str, Dnf], ...], g: Group, here: int
                 ) -> Failure | None:
        """Why the call cannot start in ``g``'s configuration (Π or Ω unmet), or None."""
        for what, dnf in conds:
            if not dnf_holds(dnf, g.state):
                missing = unmet(dnf, g.state)
                text = ", ".join(map(str, missing))
                return (here, self.root_cause(g.cul, missing, here),
                        self.task.reason_id(f"{what} not met: {text}"), False, False)
        return None

    def primitive(self, action: Action, args: tuple[str, ...], here: int,
                     groups: list[Group]) -> list[tuple[Group, Failure | None]]:
        out: list[tuple[Group, Failure | None]] = []
        effects = self.ground.effect(action, args)
        # Groups under the same learned branches (the same Π disjuncts hold): the large
        # ones one by one, the small ones (most of them, in the monitor semantics: the few
        # rollouts of each failure history) with one draw for all.
        buckets: dict[frozenset[int], list[Group]] = {}
        for g in groups:
            pk = (action.name, args, g.state)
            piset = self._pisets.get(pk)
            if piset is None:
                piset = self._pisets[pk] = pre_set(action, args, g.state)
            buckets.setdefault(piset, []).append(g)
        for piset, gs in buckets.items():
            key = (action.name, args, piset)
            m = self.task.action_model(action, args, piset)
            arrays = self.task.branch_arrays(action, args, piset)
            small = [g for g in gs if g.n < BATCH and not self.crn]
            if len(small) > 1:
                out += self.small_groups(small, arrays, m, key, effects, here)
            else:
                small = []
            for g in gs:
                if not (small and g.n < BATCH):
                    out += self.one_group(g, action, args, arrays, m, key, effects, here)
        return out

    def small_groups(self, gs: list[Group], arrays: BranchArrays, m: ActionModel,
                 key: ActionKey, effects: Conj,
                 here: int) -> list[tuple[Group, Failure | None]]:
        """One primitive for several small groups at once: one draw of branches and one
        of durations a label for all, then a group per (group, branch) drawn."""
        sizes = [g.n for g in gs]
        rows = np.concatenate([r for g in gs for r, _ in g.parts])
        d = np.concatenate([x for g in gs for _, x in g.parts])
        self.draws.append(("random", len(rows), 0.0))
        u = self.rng.random(len(rows))
        nb = len(arrays.cum)
        pick = np.minimum(np.searchsorted(arrays.cum, u, side="right"), nb - 1)
        label = arrays.label[pick]
        for li in np.flatnonzero(np.bincount(label)):
            sel = label == li
            d[sel] += draw_durations(arrays.durations[li], self.rng, int(sel.sum()), self.draws)
        k = np.repeat(np.arange(len(gs)) * nb, sizes) + pick
        order = np.argsort(k, kind="stable")
        counts = np.bincount(k, minlength=len(gs) * nb)
        ends = np.cumsum(counts)
        rows, d = rows[order], d[order]
        out: list[tuple[Group, Failure | None]] = []
        cells = np.flatnonzero(counts)
        his = ends[cells].tolist()
        los = (ends[cells] - counts[cells]).tolist()
        memo, sig = self._to_memo, arrays.sig
        for c, lo, hi in zip(cells.tolist(), los, his, strict=True):
            i, bi = divmod(c, nb)
            g = gs[i]
            t = memo.get((sig[bi], g.state, g.cul, here))
            state, cul, f = t if t is not None else \
                self.transition(arrays, m, key, effects, here, bi, g)
            out.append((Group([(rows[lo:hi], d[lo:hi])], hi - lo, state, cul, g.ctx), f))
        return out

    def transition(self, arrays: BranchArrays, m: ActionModel,
              key: ActionKey, effects: Conj, here: int,
              bi: int, g: Group) -> tuple[frozenset[Atom], Culprits, Failure | None]:
        """Where branch ``bi`` of the primitive at ``here`` takes ``g``'s configuration:
        the state, the culprits (healed, and blamed on ``here`` if it failed), the fail."""
        k = (arrays.sig[bi], g.state, g.cul, here)
        t = self._to_memo.get(k)
        if t is None:
            state = self.after(m, arrays, bi, g.state)
            cul = self.heal(g.cul, state)
            f: Failure | None = None
            if not arrays.ok[bi]:
                cul = self.blame(cul, effects, state, here)
                f = (here, here, int(arrays.reason[bi]), True, False)
            t = self._to_memo[k] = (state, cul, f)
        return t

    def one_group(self, g: Group, action: Action, args: tuple[str, ...], arrays: BranchArrays,
               m: ActionModel, key: ActionKey,
               effects: Conj, here: int) -> list[tuple[Group, Failure | None]]:
        """One primitive for the rollouts of one group."""
        out: list[tuple[Group, Failure | None]] = []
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
            u = np.random.default_rng([self._seed, self._chunk, tag, occ, 0]
                                      ).random(self._n)[rows]
            rng = np.random.default_rng([self._seed, self._chunk, tag, occ, 1])
        else:
            self.draws.append(("random", n, 0.0))
            u = rng.random(n)
        if arrays.ok[0]:
            # Branch 0 is the one where every group succeeds (each group lists success
            # first), so one comparison tells the survivors; only the few that failed
            # need their branch. The survivors' durations are drawn first, so that with
            # common random numbers they are paired across plans.
            failed = np.flatnonzero(u >= arrays.cum[0])
            f_rows, f_d, f_u = rows[failed], d[failed], u[failed]
            if len(failed):
                rows, d = remove_positions(rows, d, failed)
                g.parts, g.n = [(rows, d)], len(rows)
            if len(rows):
                d += draw_durations(arrays.durations[0], rng, self._n, self.draws, rows=rows) \
                    if self.crn else draw_durations(arrays.durations[0], rng, len(rows), self.draws)
            if len(failed):
                out += self.by_branch(g, f_rows, f_d, f_u, arrays, m, key, effects,
                                        here, rng)
            if len(rows):
                state = self.after(m, arrays, 0, g.state)
                g.cul = self.heal(g.cul, state)
                g.state = state
                out.append((g, None))
        else:
            # No branch where everything succeeds (a group learned to always fail).
            out += self.by_branch(g, rows, d.copy(), u, arrays, m, key, effects, here, rng)
        return out

    def by_branch(self, g: Group, rows: np.ndarray, d: np.ndarray, u: np.ndarray,
                    arrays: BranchArrays, m: ActionModel,
                    key: ActionKey, effects: Conj,
                    here: int, rng: np.random.Generator
                    ) -> list[tuple[Group, Failure | None]]:
        """The groups of rollouts ``rows`` of ``g`` (durations so far ``d``, owned), which
        drew ``u``: one per branch."""
        pick = np.minimum(np.searchsorted(arrays.cum, u, side="right"), len(arrays.cum) - 1)
        label = arrays.label[pick]
        for li in np.flatnonzero(np.bincount(label)):
            sel = label == li
            d[sel] += draw_durations(arrays.durations[li], rng, int(sel.sum()), self.draws)
        out: list[tuple[Group, Failure | None]] = []
        for bi in np.flatnonzero(np.bincount(pick)).tolist():
            sel = pick == bi
            state, cul, f = self.transition(arrays, m, key, effects, here, bi, g)
            out.append((Group.of(rows[sel], d[sel], state, cul, g.ctx), f))
        return out

    def script(self, script: Script, args: tuple[str, ...], b: dict[str, str],
                  path: tuple[str, ...], here: int, groups: list[Group], stack: list[str]
                  ) -> list[tuple[Group, Failure | None]]:
        out: list[tuple[Group, Failure | None]] = []
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            f: Failure = (here, here, self.task.reason_id(
                f"depth bound ({script.max_depth}) reached"), True, True)
            return [(g, f) for g in groups]
        inner = [*stack, script.name]
        body = script.body
        looping = any(isinstance(s, Goto) for s in body)
        counted = len(body) > script.max_steps or looping
        frames = self._frames
        # The groups waiting at each program counter, by configuration: a group arriving
        # where one like it waits joins it. A frame's part of a group's context is (the
        # caller's context, pc, steps, last root, executions of each body entry).
        pending: dict[int, dict[tuple[int, frozenset[Atom], Culprits], Group]] = {}

        def put(g: Group, pc: int) -> None:
            at_pc = pending.setdefault(pc, {})
            k = (g.ctx, g.state, g.cul)
            have = at_pc.get(k)
            at_pc[k] = g if have is None else Group.join([have, g])

        # Without a GOTO every entry runs once: no executions to count, nothing kept apart.
        fresh = (0,) * len(body) if looping else ()
        for g in groups:
            g.ctx = self.context_id(g.ctx, 0, 0, NONE, fresh)
            put(g, 0)
        while pending:
            p = min(pending)
            waiting = list(pending.pop(p).values())
            if p >= len(body):
                out += self.finish(script, args, path, waiting)
                continue
            at = []
            for g in waiting:
                outer, _, steps, last, tries = frames[g.ctx]
                if steps + 1 > script.max_steps:
                    g.ctx = outer
                    out.append((g, (here, self.loop_root(script, args, g.cul, last, here),
                                    self.task.reason_id(f"step bound ({script.max_steps}) reached"),
                                    True, True)))
                    continue
                if looping and isinstance(body[p], Call):
                    tries = (*tries[:p], tries[p] + 1, *tries[p + 1:])
                # Without a GOTO a body runs each step once, so when it fits in the step
                # bound the count cannot matter: kept at 0, it does not keep apart
                # groups that are otherwise alike.
                g.ctx = self.context_id(outer, p, steps + 1 if counted else 0, last, tries)
                at.append(g)
            if not at:
                continue
            step = body[p]
            if isinstance(step, Goto):
                cond = self.ground.goto(script, args, p)
                for g in at:
                    outer, _, steps, last, tries = frames[g.ctx]
                    to = step.target - 1 if self.holds(cond, g.state) else p + 1
                    g.ctx = self.context_id(outer, to, steps, last, tries)
                    put(g, to)
                continue
            by_try: dict[int, list[Group]] = {}
            for g in at:
                by_try.setdefault(frames[g.ctx][4][p] if looping else 1, []).append(g)
            for attempt, gs in by_try.items():
                for g, fl in self.step(step, b, path, p, attempt, gs, inner):
                    if fl is None:
                        put(g, p + 1)
                    else:
                        out.append((g, fl))
        return out

    def step(self, step: Call, b: dict[str, str], path: tuple[str, ...], p: int,
                attempt: int, groups: list[Group], inner: list[str]
                ) -> list[tuple[Group, Failure | None]]:
        """Body entry ``p`` (a call, its ``attempt``-th execution) for ``groups``: each
        group with its failure if it leaves the script (its context then the caller's),
        else None (its context at ``p + 1``)."""
        frames = self._frames
        sub_args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = (*path, step_label(p, call_label(step.name, sub_args), attempt))
        out: list[tuple[Group, Failure | None]] = []
        for g, fl in self.call(target, sub_args, child, groups, inner):
            outer, _, steps, last, tries = frames[g.ctx]
            if fl is None:
                g.ctx = self.context_id(outer, p + 1, steps, last, tries)
                out.append((g, None))
                continue
            if self.mode == "strict" or fl[4] or not fl[3]:
                # This script did start: to its caller it failed while running. A step that
                # could not start ends the whole run, in both semantics: fatal from here up.
                g.ctx = outer
                out.append((g, (fl[0], fl[1], fl[2], True, fl[4] or not fl[3])))
                continue
            if isinstance(target, Script):
                g.cul = self.blame(g.cul, self.ground.effect(target, sub_args), g.state,
                                      fl[1])
            g.ctx = self.context_id(outer, p + 1, steps, fl[1], tries)
            out.append((g, None))
        return out

    def loop_root(self, script: Script, args: tuple[str, ...], cul: Culprits, last: int,
                     here: int) -> int:
        """The root cause of a run that reached the step bound: the earliest-blamed unmet
        literal the script's GOTOs test (interpreter._loop_root), else the last failure,
        else the script."""
        tested = self.task.tested_atoms(script, args)
        for lit, root in cul:
            if self._literals[lit].atom in tested:
                return root
        return last if last != NONE else here

    def context_id(self, outer: int, pc: int, steps: int, last: int, tries: tuple[int, ...]) -> int:
        """The id of a script frame's context: the caller's context id, the program
        counter, the steps taken, the last failure's root cause (an id, or NONE) and how
        often each body entry ran (empty for a body without GOTO)."""
        k = (outer, pc, steps, last, tries)
        i = self._frame_ids.get(k)
        if i is None:
            i = self._frame_ids[k] = len(self._frames)
            self._frames.append(k)
        return i

    def finish(self, script: Script, args: tuple[str, ...], path: tuple[str, ...],
                  groups: list[Group]) -> list[tuple[Group, Failure | None]]:
        end = self.task.path_id((*path, END))
        out: list[tuple[Group, Failure | None]] = []
        for g in groups:
            outer, _, _, last, _ = self._frames[g.ctx]
            k = (end, g.state, g.cul, last)
            t = self._end_memo.get(k)
            if t is None:
                t = self._end_memo[k] = self.end(script, args, end, g.state, g.cul, last)
            g.ctx = outer
            g.state, g.cul, f = t
            out.append((g, f))
        return out

    def end(self, script: Script, args: tuple[str, ...], end: int,
               state: frozenset[Atom], cul: Culprits, last: int
               ) -> tuple[frozenset[Atom], Culprits, Failure | None]:
        """A script that ran to its end, from one configuration: Σ (and a plan's goal)."""
        effect = self.ground.effect(script, args)
        if self.mode == "strict":
            # Algorithm 1, line 29: a script that ran to its end applies its Σ.
            state = apply(state, effect)
            cul = self.heal(cul, state)
        missing = tuple(lit for lit in effect if not lit.holds(state))
        what = "success condition"
        if not missing and script.goal is not None and not dnf_holds(script.goal, state):
            missing, what = unmet(script.goal, state), "goal"
        if not missing:
            return state, cul, None
        root = self.root_cause(cul, missing, last if last != NONE else end)
        return state, cul, (end, root, self.task.reason_id(f"{what} not met at the end: "
                                                 f"{', '.join(map(str, missing))}"),
                            True, False)

