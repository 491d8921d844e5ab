"""The learned model: what the robot's experience says each action will do.

Statistics are derived from observations (docs/semantics.md): conditioned on the action, its
ground arguments and the *set of pre-condition disjuncts that held* (not on the whole state).
Each success group is a Beta–Binomial count, failure modes are frequencies over the observed
post-states, and durations are kept per outcome. Where the robot has no data the estimate
backs off, ground → typed (same action, arguments of the same types) → the prior the domain
declares, and every back-off is reported; with nothing left, a :class:`ModelError`.
"""

from __future__ import annotations

import copy
import itertools
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from selfassess.assess.experience import Observation
from selfassess.domains.errors import ModelError
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Domain,
    Script,
    binding_of,
    conj_holds,
    ground_conj,
)

Key = tuple[str, tuple[str, ...], frozenset[int]]


def pre_set(action: Action, args: tuple[str, ...], state: frozenset[Atom]) -> frozenset[int]:
    """Indices of the pre-condition disjuncts Π_i that hold in ``state``."""
    b = binding_of(action.params, args)
    return frozenset(i for i, c in enumerate(action.pre) if conj_holds(ground_conj(c, b), state))


def pre_set_text(action: Action, piset: frozenset[int]) -> str:
    """``Π_1`` or ``Π_1+Π_2``: which disjuncts held (1-based, as in the paper)."""
    if len(action.pre) <= 1:
        return "Π"
    return "+".join(f"Π_{i + 1}" for i in sorted(piset)) or "none"


@dataclass(frozen=True)
class Classified:
    """What an observation says happened: each group's result and the failure mode seen."""

    groups_ok: tuple[bool, ...]
    modes: tuple[str | None, ...]


def outcome_label(ok: tuple[bool, ...], modes: tuple[str | None, ...],
                  names: tuple[str, ...]) -> str:
    """The outcome durations are kept for: ``success`` when every group succeeded, else the
    failure mode of the first failed group, or ``GROUP-failed`` where no mode was seen."""
    for g_ok, mode, name in zip(ok, modes, names, strict=True):
        if not g_ok:
            return mode or ("failed" if name == "success" else f"{name}-failed")
    return "success"


def classify(action: Action, args: tuple[str, ...], after: frozenset[Atom]) -> Classified:
    """Read each group's success and the failure mode off the state after the action."""
    b = binding_of(action.params, args)
    ok: list[bool] = []
    modes: list[str | None] = []
    for g in action.groups:
        good = conj_holds(ground_conj(g.literals, b), after)
        ok.append(good)
        mode = None
        if not good:
            for f in action.failures_of(g.name):
                if conj_holds(ground_conj(f.literals, b), after):
                    mode = f.name
                    break
        modes.append(mode)
    return Classified(tuple(ok), tuple(modes))


@dataclass
class _Counts:
    n: int = 0
    success: Counter[int] = field(default_factory=Counter)
    modes: dict[int, Counter[str | None]] = field(default_factory=lambda: defaultdict(Counter))
    durations: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    all_durations: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Backoff:
    """One estimate that was not learned from data of its own key."""

    call: str
    pre: str
    what: str
    level: str

    def __str__(self) -> str:
        return f"{self.call} [{self.pre}] {self.what}: backed off to {self.level}"


@dataclass(frozen=True)
class Durations:
    """A duration distribution: resampled observations, or the prior's gamma."""

    samples: np.ndarray | None
    mean: float
    std: float

    def draw(self, rng: np.random.Generator) -> float:
        """One duration in seconds."""
        if self.samples is not None:
            return float(self.samples[rng.integers(len(self.samples))])
        if self.std <= 0:
            return self.mean
        shape = (self.mean / self.std) ** 2
        return float(rng.gamma(shape, self.mean / shape))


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

    @property
    def success_probability(self) -> float:
        """Probability that every group succeeds."""
        return float(np.prod(self.group_p))


class LearnedModel:
    """Statistics of a domain's actions learned from observations.

    ``objects`` maps object names to types (a problem's objects); it decides which ground
    arguments are "of the same types" for the typed back-off.
    """

    def __init__(self, domain: Domain, observations: Iterable[Observation],
                 objects: Mapping[str, str]) -> None:
        self.domain = domain
        self.objects = dict(objects)
        self._ground: dict[Key, _Counts] = defaultdict(_Counts)
        self._typed: dict[Key, _Counts] = defaultdict(_Counts)
        self._cache: dict[Key, ActionModel] = {}
        self._lits: dict[tuple[str, tuple[str, ...]], tuple[tuple[Conj, ...], dict[str, Conj]]] = {}
        self._pisets: dict[tuple[str, tuple[str, ...], frozenset[Atom]], frozenset[int]] = {}
        self.ignored = 0
        self.used = 0
        self._observed: set[str] = set()
        for obs in observations:
            self._learn(obs)

    def _types(self, args: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(self.objects.get(a, "?") for a in args)

    def _learn(self, obs: Observation) -> None:
        action = self.domain.actions.get(obs.action)
        if action is None or len(obs.args) != len(action.params):
            self.ignored += 1  # another domain's action: kept in the store, unused here
            return
        self.used += 1
        self._observed.add(action.name)
        piset = pre_set(action, obs.args, obs.before)
        cls = classify(action, obs.args, obs.after)
        label = outcome_label(cls.groups_ok, cls.modes, tuple(g.name for g in action.groups))
        for counts in (self._ground[(action.name, obs.args, piset)],
                       self._typed[(action.name, self._types(obs.args), piset)]):
            counts.n += 1
            for gi, ok in enumerate(cls.groups_ok):
                if ok:
                    counts.success[gi] += 1
                else:
                    counts.modes[gi][cls.modes[gi]] += 1
            counts.durations[label].append(obs.duration)
            counts.all_durations.append(obs.duration)

    def for_domain(self, domain: Domain) -> LearnedModel:
        """This model, sharing everything it learned, for a domain with the same actions and
        more scripts (a task's continuation scripts, :mod:`selfassess.assess.continuation`)."""
        if domain.actions is not self.domain.actions and \
                dict(domain.actions) != dict(self.domain.actions):
            raise ValueError("for_domain needs the same actions")
        view = copy.copy(self)
        view.domain = domain
        return view

    def lacking(self, target: Action | Script) -> list[str]:
        """The primitive actions ``target`` may run (itself, or every action its script
        calls, however deep) of which there is no observation at all and no declared
        prior: what must be recorded or declared before it can be assessed."""
        seen: set[str] = set()
        todo: list[Action | Script] = [target]
        out: set[str] = set()
        while todo:
            t = todo.pop()
            if t.name in seen:
                continue
            seen.add(t.name)
            if isinstance(t, Action):
                if t.prior is None and t.name not in self._observed:
                    out.add(t.name)
                continue
            for step in t.body:
                if isinstance(step, Call):
                    todo.append(self.domain.actions.get(step.name)
                                or self.domain.scripts[step.name])
        return sorted(out)

    def counts(self, action: Action, args: tuple[str, ...], piset: frozenset[int]) -> int:
        """How many observations the ground key has."""
        key = (action.name, args, piset)
        return self._ground[key].n if key in self._ground else 0

    def model(self, action: Action, args: tuple[str, ...], state: frozenset[Atom]) -> ActionModel:
        """The distribution of ``action(args)`` started in ``state`` (whose Π must hold)."""
        key = (action.name, args, state)
        piset = self._pisets.get(key)
        if piset is None:
            piset = self._pisets[key] = pre_set(action, args, state)
        return self.model_of(action, args, piset)

    def model_of(self, action: Action, args: tuple[str, ...], piset: frozenset[int]
                 ) -> ActionModel:
        """The distribution of ``action(args)`` when exactly the disjuncts ``piset`` of its
        pre-condition hold."""
        key = (action.name, args, piset)
        cached = self._cache.get(key)
        if cached is None:
            cached = self._build(action, args, piset)
            self._cache[key] = cached
        return cached

    def _build(self, action: Action, args: tuple[str, ...], piset: frozenset[int],
               rng: np.random.Generator | None = None) -> ActionModel:
        if rng is not None:
            return self._drawn(action, args, piset, rng)
        call = f"{action.name}({', '.join(args)})"
        pre = pre_set_text(action, piset)
        ground = self._ground.get((action.name, args, piset))
        typed = self._typed.get((action.name, self._types(args), piset))
        backoffs: list[Backoff] = []
        counts: _Counts | None
        if ground is not None and ground.n:
            level, counts = "ground", ground
        elif typed is not None and typed.n:
            level, counts = "typed", typed
            backoffs.append(Backoff(call, pre, "outcomes",
                                    f"typed ({typed.n} observations of {action.name} on "
                                    f"{', '.join(self._types(args))})"))
        elif action.prior is not None:
            level, counts = "prior", None
            backoffs.append(Backoff(call, pre, "outcomes", "the prior declared in the domain"))
        else:
            raise ModelError(
                f"no experience of {call} with pre-condition {pre} (nor of '{action.name}' "
                f"on arguments of the same types) and no ':prior' for '{action.name}' in the "
                "domain's companion file; record executions of it or declare a prior")
        group_p = self._group_p(action, counts, rng)
        modes = [self._modes(action, gi, counts, call, pre, backoffs, rng)
                 for gi in range(len(action.groups))]
        branches = self._branches(action, args, group_p, modes)
        durations: dict[str, Durations] = {}
        for br in branches:
            if br.label not in durations:
                durations[br.label] = _resampled(
                    self._durations(action, br.label, counts, typed, call, pre, backoffs), rng)
        return ActionModel(call, pre, level, counts.n if counts else 0, tuple(group_p),
                           tuple(branches), durations, tuple(backoffs))

    def _drawn(self, action: Action, args: tuple[str, ...], piset: frozenset[int],
               rng: np.random.Generator) -> ActionModel:
        """One posterior draw of the model of ``action(args)`` under ``piset``: what the
        experience gives (counts, back-offs, the durations observed) is the learned model's,
        only the parameters are drawn, in the order the learned model would draw them."""
        base = self.model_of(action, args, piset)
        typed = self._typed.get((action.name, self._types(args), piset))
        counts = {"ground": self._ground.get((action.name, args, piset)),
                  "typed": typed}.get(base.level)  # the counts the learned model used
        group_p = self._group_p(action, counts, rng)
        modes = [self._modes(action, gi, counts, base.call, base.pre, [], rng)
                 for gi in range(len(action.groups))]
        branches = self._branches(action, args, group_p, modes)
        durations: dict[str, Durations] = {}
        for br in branches:
            if br.label not in durations:
                durations[br.label] = _resampled(base.durations[br.label], rng) \
                    if br.label in base.durations else \
                    _resampled(self._durations(action, br.label, counts, typed, base.call,
                                               base.pre, []), rng)
        return ActionModel(base.call, base.pre, base.level, base.n, tuple(group_p),
                           tuple(branches), durations, base.backoffs)

    def _group_p(self, action: Action, counts: _Counts | None,
                 rng: np.random.Generator | None = None) -> list[float]:
        # Posterior mean of a Beta prior: the declared prior's pseudo-counts, else Beta(1, 1),
        # so that 25 successes in 25 tries never become "always succeeds". With ``rng``, a
        # draw from that posterior instead of its mean.
        if action.prior is not None:
            a0 = action.prior.success * action.prior.weight
            b0 = (1 - action.prior.success) * action.prior.weight
        else:
            a0 = b0 = 1.0
        out = []
        for gi in range(len(action.groups)):
            if counts is None:
                if rng is not None and action.prior is not None and a0 > 0 and b0 > 0:
                    out.append(float(rng.beta(a0, b0)))
                else:
                    out.append(action.prior.success if action.prior else 0.0)
            elif rng is not None:
                out.append(float(rng.beta(counts.success[gi] + a0,
                                          counts.n - counts.success[gi] + b0)))
            else:
                out.append((counts.success[gi] + a0) / (counts.n + a0 + b0))
        return out

    def _modes(self, action: Action, gi: int, counts: _Counts | None, call: str, pre: str,
               backoffs: list[Backoff], rng: np.random.Generator | None = None
               ) -> list[tuple[str | None, float]]:
        # Frequencies of the modes seen; with ``rng``, a draw from the Dirichlet posterior
        # of those counts (under a uniform prior) instead.
        seen = counts.modes.get(gi) if counts is not None else None
        if seen:
            items = sorted(seen.items(), key=lambda kv: str(kv[0]))
            if rng is not None:
                w = rng.dirichlet([c + 1.0 for _, c in items])
                return [(m, float(q)) for (m, _), q in zip(items, w, strict=True)]
            total = sum(seen.values())
            return [(m, c / total) for m, c in items]
        declared = action.failures_of(action.groups[gi].name)
        if not declared:
            return [(None, 1.0)]
        backoffs.append(Backoff(call, pre, f"failure modes of group '{action.groups[gi].name}'",
                                "uniform over the declared modes (no failure observed)"))
        if rng is not None:
            w = rng.dirichlet(np.ones(len(declared)))
            return [(f.name, float(q)) for f, q in zip(declared, w, strict=True)]
        return [(f.name, 1.0 / len(declared)) for f in declared]

    def _branches(self, action: Action, args: tuple[str, ...], group_p: list[float],
                  modes: list[list[tuple[str | None, float]]]) -> list[Branch]:
        grounded = self._lits.get((action.name, args))
        if grounded is None:  # the same for every draw: ground once
            b = binding_of(action.params, args)
            first: dict[str, Conj] = {}
            for f in action.failures:
                first.setdefault(f.name, ground_conj(f.literals, b))
            grounded = self._lits[(action.name, args)] = (
                tuple(ground_conj(g.literals, b) for g in action.groups), first)
        group_lits, mode_lits = grounded
        names = tuple(g.name for g in action.groups)
        per_group: list[list[tuple[bool, str | None, float, Conj]]] = []
        for gi in range(len(action.groups)):
            opts: list[tuple[bool, str | None, float, Conj]] = []
            if group_p[gi] > 0:
                opts.append((True, None, group_p[gi], group_lits[gi]))
            if group_p[gi] < 1:
                for mode, q in modes[gi]:
                    lits: Conj = () if mode is None else mode_lits[mode]
                    opts.append((False, mode, (1 - group_p[gi]) * q, lits))
            per_group.append(opts)
        out = []
        for combo in itertools.product(*per_group):
            ok = tuple(c[0] for c in combo)
            ms = tuple(c[1] for c in combo)
            prob = float(np.prod([c[2] for c in combo]))
            out.append(Branch(prob, ok, ms, outcome_label(ok, ms, names),
                              tuple(c[3] for c in combo)))
        return out

    def _durations(self, action: Action, label: str, counts: _Counts | None,
                   typed: _Counts | None, call: str, pre: str,
                   backoffs: list[Backoff]) -> Durations:
        if counts is not None and counts.durations.get(label):
            return _empirical(counts.durations[label])
        if counts is not None and typed is not None and typed is not counts \
                and typed.durations.get(label):
            backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'", "typed"))
            return _empirical(typed.durations[label])
        if counts is not None and counts.all_durations and label != "success":
            backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'",
                                    "the durations of all its outcomes"))
            return _empirical(counts.all_durations)
        if action.prior is not None:
            if counts is not None:
                backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'",
                                        "the prior declared in the domain"))
            return Durations(None, action.prior.duration_mean, action.prior.duration_std)
        if counts is not None and counts.all_durations:
            return _empirical(counts.all_durations)
        raise ModelError(f"no duration observed for {call} and no ':prior' for "
                         f"'{action.name}' in the domain's companion file")


def _resampled(d: Durations, rng: np.random.Generator | None) -> Durations:
    """With ``rng``, a bootstrap resample of an empirical duration distribution (the
    uncertainty of what was observed); otherwise ``d`` itself."""
    if rng is None or d.samples is None:
        return d
    arr = d.samples[rng.integers(len(d.samples), size=len(d.samples))]
    return Durations(arr, float(arr.mean()), float(arr.std()))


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


def _empirical(values: list[float]) -> Durations:
    arr = np.asarray(values, dtype=float)
    return Durations(arr, float(arr.mean()), float(arr.std()))
