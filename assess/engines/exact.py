"""The exact evaluator: forward propagation of the distribution over states.

Instead of sampling, every joint outcome of every primitive is followed with its
probability; identical configurations are merged, so loops with a step bound stay finite.
It gives the success probability, the distribution of failure locations (where execution
stopped) and of root causes, and the expected duration, in both semantics. It is written
independently of the interpreter so that each checks the other.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

from selfassess.assess.engines.interpreter import (
    END,
    Mode,
    Path,
    Target,
    call_label,
    location,
    loop_atoms,
    step_label,
    task_label,
    unmet,
)
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Goto,
    Grounded,
    Literal,
    Script,
    apply,
    dnf_holds,
)

Culprits = tuple[tuple[Literal, Path], ...]


@dataclass(frozen=True)
class _Fail:
    stop: Path
    root: Path
    started: bool
    fatal: bool = False


# A configuration after a call: the state, who is to blame for unmet literals, and the
# failure (None for success). Probability and mean duration are kept beside it.
Config = tuple[frozenset[Atom], Culprits, _Fail | None]
Dist = dict[Config, tuple[float, float]]


def _add(dist: Dist, key: Config, p: float, d: float) -> None:
    if p <= 0:
        return
    q, e = dist.get(key, (0.0, 0.0))
    dist[key] = (q + p, (q * e + p * d) / (q + p))


def _heal(state: frozenset[Atom], culprits: Culprits) -> Culprits:
    return tuple((lit, r) for lit, r in culprits if not lit.holds(state))


def _blame(state: frozenset[Atom], culprits: Culprits, intended: Conj, root: Path) -> Culprits:
    have = {lit for lit, _ in culprits}
    extra = tuple((lit, root) for lit in intended if not lit.holds(state) and lit not in have)
    return culprits + extra


def _root(culprits: Culprits, missing: Conj, here: Path) -> Path:
    for lit, r in culprits:
        if lit in missing:
            return r
    return here


@dataclass(frozen=True)
class ExactResult:
    """Exact success probability, failure distributions and expected duration."""

    success_probability: float
    expected_duration: float
    failure_locations: dict[str, float]
    root_causes: dict[str, float]


class ExactEvaluator:
    """Propagates state distributions through a task under the learned model."""

    def __init__(self, model: LearnedModel, mode: Mode) -> None:
        self.model = model
        self.mode = mode
        self.domain = model.domain
        # A call's distribution is a function of where it is (its path and the scripts
        # above it), the state and the culprits: configurations of a caller that differ
        # only in their step count or last failure reach the same calls, computed once.
        self._memo: dict[tuple[Path, tuple[str, ...], frozenset[Atom], Culprits], Dist] = {}
        self.ground = Grounded()

    def evaluate(self, target: Target, args: tuple[str, ...],
                 state: frozenset[Atom]) -> ExactResult:
        """Evaluate ``target(args)`` from ``state``."""
        label = task_label(target.name, args)
        dist = self._call(target, args, (label,), [], state, ())
        p_ok = exp_d = 0.0
        stops: dict[str, float] = defaultdict(float)
        roots: dict[str, float] = defaultdict(float)
        for (_, _, fail), (p, d) in dist.items():
            exp_d += p * d
            if fail is None:
                p_ok += p
            else:
                stops[location(fail.stop)] += p
                roots[location(fail.root)] += p
        return ExactResult(p_ok, exp_d, dict(stops), dict(roots))

    def _call(self, target: Target, args: tuple[str, ...], path: Path, stack: list[str],
              state: frozenset[Atom], culprits: Culprits) -> Dist:
        key = (path, tuple(stack), state, culprits)
        dist = self._memo.get(key)
        if dist is None:
            dist = self._memo[key] = self._compute(target, args, path, stack, state,
                                                   culprits)
        return dist  # shared: callers read it, never change it

    def _compute(self, target: Target, args: tuple[str, ...], path: Path, stack: list[str],
                 state: frozenset[Atom], culprits: Culprits) -> Dist:
        for g in self.ground.conditions(target, args):
            if not dnf_holds(g, state):
                root = _root(culprits, unmet(g, state), path)
                return {(state, culprits, _Fail(path, root, started=False)): (1.0, 0.0)}
        if isinstance(target, Action):
            return self._primitive(target, args, path, state, culprits)
        return self._script(target, args, path, stack, state, culprits)

    def _primitive(self, action: Action, args: tuple[str, ...], path: Path,
                   state: frozenset[Atom], culprits: Culprits) -> Dist:
        m = self.model.model(action, args, state)
        effects = self.ground.effect(action, args)
        out: Dist = {}
        for br in m.branches:
            s = state
            for lits in br.updates:
                s = apply(s, lits)
            c = _heal(s, culprits)
            fail = None
            if not all(br.groups_ok):
                c = _blame(s, c, effects, path)
                fail = _Fail(path, path, started=True)
            _add(out, (s, c, fail), br.prob, m.durations[br.label].mean)
        return out

    def _script(self, script: Script, args: tuple[str, ...], path: Path, stack: list[str],
                state: frozenset[Atom], culprits: Culprits) -> Dist:
        out: Dist = {}
        if script.max_depth is not None and stack.count(script.name) >= script.max_depth:
            _add(out, (state, culprits, _Fail(path, path, True, True)), 1.0, 0.0)
            return out
        b = self.ground.binding(script, args)
        inner = [*stack, script.name]
        tested = loop_atoms(script, b)
        # Running configurations: (pc, steps, executions of each body entry so far, state,
        # culprits, last failure).
        Run = tuple[int, int, tuple[int, ...], frozenset[Atom], Culprits, _Fail | None]
        frontier: dict[Run, tuple[float, float]] = {
            (0, 0, (0,) * len(script.body), state, culprits, None): (1.0, 0.0)}
        while frontier:
            nxt: dict[Run, tuple[float, float]] = {}
            for (pc, steps, tries, s, c, last), (p, d) in frontier.items():
                if pc >= len(script.body):
                    self._finish(script, args, path, s, c, last, p, d, out)
                    continue
                if steps + 1 > script.max_steps:
                    # The loop went on because of a failure never healed: the earliest
                    # culprit of what its GOTOs test, else the last failure, else the script.
                    fallback = last.root if last else path
                    root = next((r for lit, r in c if lit.atom in tested), fallback)
                    _add(out, (s, c, _Fail(path, root, True, True)), p, d)
                    continue
                step = script.body[pc]
                if isinstance(step, Goto):
                    jump = dnf_holds(self.ground.goto(script, args, pc), s)
                    _merge(nxt, (step.target - 1 if jump else pc + 1, steps + 1, tries, s, c,
                                 last), p, d)
                    continue
                tries2 = (*tries[:pc], tries[pc] + 1, *tries[pc + 1:])
                for (s2, c2, fail), (q, e) in self._step(step, b, path, pc, tries2[pc], inner,
                                                         s, c).items():
                    if fail is None:
                        _merge(nxt, (pc + 1, steps + 1, tries2, s2, c2, last), p * q, d + e)
                    elif self.mode == "strict" or fail.fatal or not fail.started:
                        # This script did start: to its caller it failed while running. A
                        # step that could not start ends the whole run: fatal from here up.
                        _add(out, (s2, c2, _Fail(fail.stop, fail.root, True,
                                                 fail.fatal or not fail.started)),
                             p * q, d + e)
                    else:
                        _merge(nxt, (pc + 1, steps + 1, tries2, s2, c2, fail), p * q, d + e)
            frontier = nxt
        return out

    def _step(self, step: Call, b: dict[str, str], path: Path, pc: int, attempt: int,
              stack: list[str], state: frozenset[Atom], culprits: Culprits) -> Dist:
        args = tuple(b.get(a, a) for a in step.args)
        target: Target = self.domain.actions.get(step.name) or self.domain.scripts[step.name]
        child = (*path, step_label(pc, call_label(step.name, args), attempt))
        dist = self._call(target, args, child, stack, state, culprits)
        if not isinstance(target, Script):
            return dist
        effect = self.ground.effect(target, args)
        out: Dist = {}
        for (s, c, fail), (p, d) in dist.items():
            if fail is not None and fail.started and not fail.fatal:
                c = _blame(s, c, effect, fail.root)
            _add(out, (s, c, fail), p, d)
        return out

    def _finish(self, script: Script, args: tuple[str, ...], path: Path, s: frozenset[Atom],
                c: Culprits, last: _Fail | None, p: float, d: float, out: Dist) -> None:
        effect = self.ground.effect(script, args)
        if self.mode == "strict":
            s = apply(s, effect)
            c = _heal(s, c)
        missing = tuple(lit for lit in effect if not lit.holds(s))
        if not missing and script.goal is not None and not dnf_holds(script.goal, s):
            missing = unmet(script.goal, s)
        if not missing:
            _add(out, (s, c, None), p, d)
            return
        end = (*path, END)
        root = _root(c, missing, last.root if last else end)
        _add(out, (s, c, _Fail(end, root, started=True)), p, d)


def _merge(dist: dict[tuple, tuple[float, float]], key: tuple, p: float,  # type: ignore[type-arg]
           d: float) -> None:
    q, e = dist.get(key, (0.0, 0.0))
    dist[key] = (q + p, (q * e + p * d) / (q + p))
