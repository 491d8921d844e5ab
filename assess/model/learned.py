"""The learned model: what the robot's experience says each action will do.

Statistics are derived from observations (docs/reference/semantics.md): conditioned on the
action, its ground arguments and the *set of pre-condition disjuncts that held* (not on the
whole state). Each success group is a Beta–Binomial count, failure modes are frequencies
over the observed post-states, and durations are kept per outcome. Where the robot has no
data the estimate backs off, ground → typed (same action, arguments of the same types) →
the prior the domain declares, and every back-off is reported; with nothing left, a
:class:`ModelError`. Under partial pooling (:mod:`selfassess.assess.model.pooling`) an
estimate with few observations borrows from its parents as far as the data say they differ."""

from __future__ import annotations

import copy
import itertools
import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.statistics import Statistics, group
from selfassess.assess.model.action import ActionModel, Branch, Key, PoolKey
from selfassess.assess.model.durations import (
    _NONE,
    Backoff,
    Durations,
    _Counts,
    _empirical,
    _resampled,
)
from selfassess.assess.model.outcomes import classify, outcome_label
from selfassess.assess.model.partial import PartialPooling
from selfassess.assess.model.pooling import (
    DEFAULT_POOLING,
    POOLINGS,
    Pooling,
)
from selfassess.domains.errors import ModelError
from selfassess.domains.ground import pre_set, pre_set_text
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Conj,
    Domain,
    Script,
    binding_of,
    ground_conj,
)


class LearnedModel(PartialPooling):
    """Statistics of a domain's actions learned from observations.

    ``objects`` maps object names to types (a problem's objects); it decides which ground
    arguments are "of the same types" for the typed back-off. ``pooling`` is ``"partial"``
    (estimates shrink toward the level above by as much as the data say the keys differ,
    :mod:`selfassess.assess.model.pooling`) or ``"none"`` (each key's own counts, the paper's
    estimator).
    """

    def __init__(self, domain: Domain, observations: Iterable[Observation] | Statistics,
                 objects: Mapping[str, str], pooling: Pooling = DEFAULT_POOLING) -> None:
        if pooling not in POOLINGS:
            raise ValueError(f"pooling must be one of {', '.join(POOLINGS)}, not {pooling!r}")
        self.domain = domain
        self.objects = dict(objects)
        self.pooling: Pooling = pooling
        self._ground: dict[Key, _Counts] = defaultdict(_Counts)
        self._typed: dict[Key, _Counts] = defaultdict(_Counts)
        self._action: dict[tuple[str, frozenset[int]], _Counts] = defaultdict(_Counts)
        self._spread: dict[tuple[str, str, str, object], float | None] = {}
        self._rates: dict[tuple[object, ...], float] = {}
        self._nchildren: Counter[tuple[str, PoolKey]] | None = None
        self._freqs: dict[tuple[object, ...], tuple[dict[str | None, float] | None,
                                                    float | None]] = {}
        self._durs: dict[tuple[object, ...], tuple[Durations | None, str | None,
                                                   float | None]] = {}
        self._cache: dict[Key, ActionModel] = {}
        self._lits: dict[tuple[str, tuple[str, ...]], tuple[tuple[Conj, ...], dict[str, Conj]]] = {}
        self._pisets: dict[tuple[str, tuple[str, ...], frozenset[Atom]], frozenset[int]] = {}
        self.ignored = 0
        self.used = 0
        self._observed: set[str] = set()
        self._learn(observations if isinstance(observations, Statistics)
                    else Statistics.of(observations))

    def _types(self, args: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(self.objects.get(a, "?") for a in args)

    def _learn(self, stats: Statistics) -> None:
        """Count every signature's records into its keys at the three levels (classifying
        each signature once), then give every key its durations in the records' order."""
        tables: tuple[dict[Any, _Counts], ...] = (self._ground, self._typed, self._action)
        # Per level, for each signature: the slot of its key, and of its key and outcome.
        slots: list[list[int]] = [[] for _ in tables]
        labelled: list[list[int]] = [[] for _ in tables]
        keys: list[list[_Counts]] = [[] for _ in tables]
        pairs: list[list[tuple[_Counts, str]]] = [[] for _ in tables]
        slot_of: list[dict[Any, int]] = [{} for _ in tables]
        pair_of: list[dict[tuple[int, str], int]] = [{} for _ in tables]
        for sg in stats.signatures:
            action = self.domain.actions.get(sg.action)
            if action is None or len(sg.args) != len(action.params):
                self.ignored += sg.n  # another domain's action: kept in the store, unused here
                for lv in range(len(tables)):
                    slots[lv].append(-1)
                    labelled[lv].append(-1)
                continue
            self.used += sg.n
            self._observed.add(action.name)
            piset = pre_set(action, sg.args, sg.before)
            cls = classify(action, sg.args, sg.after)
            label = outcome_label(cls.groups_ok, cls.modes, tuple(g.name for g in action.groups))
            for lv, key in enumerate(((action.name, sg.args, piset),
                                      (action.name, self._types(sg.args), piset),
                                      (action.name, piset))):
                counts = tables[lv][key]
                counts.n += sg.n
                for gi, ok in enumerate(cls.groups_ok):
                    if ok:
                        counts.success[gi] += sg.n
                    else:
                        counts.modes[gi][cls.modes[gi]] += sg.n
                slot = slot_of[lv].setdefault(key, len(keys[lv]))
                if slot == len(keys[lv]):
                    keys[lv].append(counts)
                pair = pair_of[lv].setdefault((slot, label), len(pairs[lv]))
                if pair == len(pairs[lv]):
                    pairs[lv].append((counts, label))
                    counts.durations[label] = _NONE  # its place: labels in observed order
                slots[lv].append(slot)
                labelled[lv].append(pair)
        for lv in range(len(tables)):
            if not keys[lv]:
                continue
            per_record = np.asarray(slots[lv], dtype=np.int64)[stats.sig]
            for counts, part in zip(keys[lv], group(per_record, stats.seconds,
                                                    len(keys[lv])), strict=True):
                counts.all_durations = part
            per_record = np.asarray(labelled[lv], dtype=np.int64)[stats.sig]
            for (counts, label), part in zip(pairs[lv], group(per_record, stats.seconds,
                                                              len(pairs[lv])), strict=True):
                counts.durations[label] = part

    def estimates(self) -> int:
        """How many estimates (and the quantities they are made from) the model has made so
        far: it makes each when first asked for."""
        tables: tuple[Mapping[Any, Any], ...] = (
            self._cache, self._spread, self._rates, self._freqs, self._durs, self._lits,
            self._pisets)
        return sum(len(t) for t in tables)

    def for_domain(self, domain: Domain) -> LearnedModel:
        """This model, sharing everything it learned, for a domain with the same actions and
        more scripts (a task's continuation scripts,
        :mod:`selfassess.assess.engines.continuation`)."""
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
        if self.pooling == "partial":
            return self._build_pooled(action, args, piset, rng)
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
            prob = math.prod(c[2] for c in combo)  # left to right, as np.prod of so few
            out.append(Branch(prob, ok, ms, outcome_label(ok, ms, names),
                              tuple(c[3] for c in combo)))
        return out

    def _durations(self, action: Action, label: str, counts: _Counts | None,
                   typed: _Counts | None, call: str, pre: str,
                   backoffs: list[Backoff]) -> Durations:
        if counts is not None and len(counts.durations.get(label, _NONE)):
            return _empirical(counts.durations[label])
        if counts is not None and typed is not None and typed is not counts \
                and len(typed.durations.get(label, _NONE)):
            backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'", "typed"))
            return _empirical(typed.durations[label])
        if counts is not None and len(counts.all_durations) and label != "success":
            backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'",
                                    "the durations of all its outcomes"))
            return _empirical(counts.all_durations)
        if action.prior is not None:
            if counts is not None:
                backoffs.append(Backoff(call, pre, f"duration of outcome '{label}'",
                                        "the prior declared in the domain"))
            return Durations(None, action.prior.duration_mean, action.prior.duration_std)
        if counts is not None and len(counts.all_durations):
            return _empirical(counts.all_durations)
        raise ModelError(f"no duration observed for {call} and no ':prior' for "
                         f"'{action.name}' in the domain's companion file")
