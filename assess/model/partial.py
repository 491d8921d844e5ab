"""Partial pooling in the learned model: a key's estimate shrinks toward its parent's,
ground → typed → the action's, by a spread estimated over the action's keys
(:mod:`selfassess.assess.model.pooling` finds the spreads; docs/reference/semantics.md).

:class:`PartialPooling` holds the pooled estimators; the learned model
(:class:`~selfassess.assess.model.learned.LearnedModel`) is one, with the counts they read
and the per-key estimators they share with the unpooled model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Iterator, Mapping
from typing import Any, cast

import numpy as np

from selfassess.assess.model.action import ActionModel, Branch, Key, PoolKey
from selfassess.assess.model.durations import (
    _NONE,
    Backoff,
    Durations,
    _Counts,
    _empirical,
    _resampled,
)
from selfassess.assess.model.pooling import (
    Borrow,
    beta_binomial_kappa,
    dirichlet_multinomial_lambda,
    duration_kappa,
    mixture,
)
from selfassess.domains.errors import ModelError
from selfassess.domains.ground import pre_set_text
from selfassess.domains.model import (
    Action,
    Domain,
)


class PartialPooling(ABC):
    """The pooled estimates of a learned model (its counts and caches are the model's)."""

    domain: Domain
    _ground: dict[Key, _Counts]
    _typed: dict[Key, _Counts]
    _action: dict[tuple[str, frozenset[int]], _Counts]
    _spread: dict[tuple[str, str, str, object], float | None]
    _rates: dict[tuple[object, ...], float]
    _nchildren: Counter[tuple[str, PoolKey]] | None
    _freqs: dict[tuple[object, ...], tuple[dict[str | None, float] | None, float | None]]
    _durs: dict[tuple[object, ...], tuple[Durations | None, str | None, float | None]]

    @abstractmethod
    def _types(self, args: tuple[str, ...]) -> tuple[str, ...]:
        """The types of ``args``."""

    @abstractmethod
    def _branches(self, action: Action, args: tuple[str, ...], group_p: list[float],
                  modes: list[list[tuple[str | None, float]]]) -> list[Branch]:
        """The joint outcomes of the groups' results and modes."""

    @abstractmethod
    def _durations(self, action: Action, label: str, counts: _Counts | None,
                   typed: _Counts | None, call: str, pre: str,
                   backoffs: list[Backoff]) -> Durations:
        """An outcome's durations, backed off where the key has none."""

    @abstractmethod
    def _group_p(self, action: Action, counts: _Counts | None,
                 rng: np.random.Generator | None = None) -> list[float]:
        """Each success group's probability."""

    @abstractmethod
    def _modes(self, action: Action, gi: int, counts: _Counts | None, call: str, pre: str,
               backoffs: list[Backoff], rng: np.random.Generator | None = None
               ) -> list[tuple[str | None, float]]:
        """A group's failure modes and their probabilities."""

    # Partial pooling (selfassess.assess.model.pooling): a key's estimate shrinks toward its
    # parent's, ground → typed → the action's, by a spread estimated over the action's keys.

    def _counts_at(self, level: str, key: PoolKey) -> _Counts | None:
        table: Mapping[Any, _Counts] = self._ground if level == "ground" else \
            self._typed if level == "typed" else self._action
        c = table.get(key)
        return c if c is not None and c.n else None

    def _parent(self, level: str, key: PoolKey) -> tuple[str, PoolKey] | None:
        if level == "ground":
            return "typed", (key[0], self._types(cast(tuple[str, ...], key[1])), key[2])
        if level == "typed":
            return "action", (key[0], key[2])
        return None

    def _child_count(self, level: str, key: PoolKey) -> int:
        """How many keys one level down have data under ``key``."""
        if self._nchildren is None:
            n: Counter[tuple[str, PoolKey]] = Counter()
            for lv, table in (("ground", self._ground), ("typed", self._typed)):
                for k, c in table.items():
                    up = self._parent(lv, k)
                    if c.n and up is not None:
                        n[up] += 1
            self._nchildren = n
        return self._nchildren[(level, key)]

    def _effective(self, level: str, key: PoolKey) -> tuple[str, PoolKey]:
        """The level whose estimate ``key`` takes: a key that is its parent's only key with
        data holds exactly the parent's data, so it has nothing to borrow at that level and
        takes the parent's (pooled) estimate; else itself."""
        while (up := self._parent(level, key)) is not None and self._child_count(*up) == 1:
            level, key = up
        return level, key

    @staticmethod
    def _parent_text(level: str, key: PoolKey) -> str:
        if level == "typed":
            return f"typed {key[0]} on {', '.join(cast(tuple[str, ...], key[1]))}"
        return f"{key[0]} on any arguments"

    def _children(self, action: Action, level: str) -> Iterator[tuple[PoolKey, _Counts]]:
        # The keys of ``action`` at ``level`` that share their parent with another key: the
        # ones the spread between keys is estimated from.
        table: Mapping[Any, _Counts] = self._ground if level == "ground" else self._typed
        for key, c in table.items():
            if key[0] == action.name and c.n and \
                    self._child_count(*cast(tuple[str, PoolKey], self._parent(level, key))) > 1:
                yield key, c

    @staticmethod
    def _prior_ab(action: Action) -> tuple[float, float]:
        if action.prior is not None:
            return (action.prior.success * action.prior.weight,
                    (1 - action.prior.success) * action.prior.weight)
        return 1.0, 1.0

    def _rate(self, action: Action, gi: int, level: str, key: PoolKey) -> float:
        """The pooled posterior mean of group ``gi``'s success at ``level``'s ``key``."""
        level, key = self._effective(level, key)
        memo = (gi, level, key)
        r = self._rates.get(memo)
        if r is None:
            a, b, _ = self._group_prior(action, gi, level, key)
            c = self._counts_at(level, key)
            n, k = (c.n, c.success[gi]) if c else (0, 0)
            r = (k + a) / (n + a + b) if n + a + b > 0 else \
                (action.prior.success if action.prior else 0.0)
            self._rates[memo] = r
        return r

    def _group_prior(self, action: Action, gi: int, level: str, key: PoolKey
                     ) -> tuple[float, float, float | None]:
        """The Beta prior of group ``gi`` at ``key``: κ around the parent's rate where κ
        could be estimated, else the declared prior's pseudo-counts (or Beta(1, 1))."""
        a0, b0 = self._prior_ab(action)
        up = self._parent(level, key)
        kappa = self._kappa(action, gi, level) if up is not None else None
        if up is None or kappa is None:
            return a0, b0, None
        m = self._rate(action, gi, *up)
        return kappa * m, kappa * (1 - m), kappa

    def _kappa(self, action: Action, gi: int, level: str) -> float | None:
        memo = (action.name, level, "group", gi)
        if memo not in self._spread:
            rows = [(c.success[gi], c.n, self._rate(action, gi, *cast(
                tuple[str, PoolKey], self._parent(level, key))))
                for key, c in self._children(action, level)]
            a0, b0 = self._prior_ab(action)
            self._spread[memo] = beta_binomial_kappa(
                [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows],
                max(a0 + b0, 1.0))
        return self._spread[memo]

    def _mode_freqs(self, action: Action, gi: int, level: str, key: PoolKey
                    ) -> tuple[dict[str | None, float] | None, float | None]:
        """Group ``gi``'s pooled failure-mode frequencies at ``key`` (None where neither
        it nor a level above saw a failure), and the λ it was pooled with."""
        level, key = self._effective(level, key)
        memo = (gi, level, key)
        if memo not in self._freqs:
            c = self._counts_at(level, key)
            seen: dict[str | None, int] = dict(c.modes.get(gi) or {}) if c else {}
            f = sum(seen.values())
            up = self._parent(level, key)
            parent = self._mode_freqs(action, gi, *up)[0] if up is not None else None
            lam = self._lambda(action, gi, level) if up is not None else None
            out: tuple[dict[str | None, float] | None, float | None]
            if not f:
                out = (parent, None)
            elif parent is None or lam is None:
                out = ({m: k / f for m, k in seen.items()}, None)
            else:
                # In a fixed order (the key's own modes as seen, then the parent's): a set's
                # order of strings changes with the process's hash seed, and with it the
                # sums that place the draws and the likelihood that λ is searched on.
                modes = list(dict.fromkeys([*seen, *parent]))
                out = ({m: (seen.get(m, 0) + lam * parent.get(m, 0.0)) / (f + lam)
                        for m in modes}, lam)
            self._freqs[memo] = out
        return self._freqs[memo]

    def _lambda(self, action: Action, gi: int, level: str) -> float | None:
        memo = (action.name, level, "modes", gi)
        if memo not in self._spread:
            counts: list[dict[str | None, int]] = []
            means: list[dict[str | None, float]] = []
            for key, c in self._children(action, level):
                seen = c.modes.get(gi)
                up = self._parent(level, key)
                q = self._mode_freqs(action, gi, *up)[0] if seen and up is not None else None
                if seen and q is not None:
                    counts.append(dict(seen))
                    means.append(q)
            self._spread[memo] = dirichlet_multinomial_lambda(counts, means, 1.0)
        return self._spread[memo]

    def _pooled_durations(self, action: Action, label: str, level: str, key: PoolKey
                          ) -> tuple[Durations | None, str | None, float | None]:
        """Outcome ``label``'s pooled durations at ``key``: the distribution, the level it
        came from when the key has none of its own, and the κ its own were mixed with."""
        level, key = self._effective(level, key)
        memo = (label, level, key)
        if memo not in self._durs:
            c = self._counts_at(level, key)
            own = c.durations.get(label, _NONE) if c else _NONE
            up = self._parent(level, key)
            parent = self._pooled_durations(action, label, *up) if up is not None else None
            out: tuple[Durations | None, str | None, float | None]
            if not len(own):
                out = (parent[0], parent[1] or (up[0] if up else None), None) \
                    if parent is not None and parent[0] is not None else (None, None, None)
            elif parent is None or parent[0] is None or parent[0].samples is None:
                out = (_empirical(own), None, None)
            else:
                kd = self._duration_kappa(action, label, level)
                if kd is None:
                    out = (_empirical(own), None, None)
                else:
                    samples, weights = mixture(np.asarray(own, dtype=float),
                                               parent[0].samples, parent[0].weights,
                                               len(own) / (len(own) + kd))
                    mean = float((weights * samples).sum())
                    std = float(np.sqrt((weights * (samples - mean) ** 2).sum()))
                    out = (Durations(samples, mean, std, weights), None, kd)
            self._durs[memo] = out
        return self._durs[memo]

    def _duration_kappa(self, action: Action, label: str, level: str) -> float | None:
        memo = (action.name, level, "duration", label)
        if memo not in self._spread:
            self._spread[memo] = duration_kappa(
                [c.durations[label] for _, c in self._children(action, level)
                 if len(c.durations.get(label, _NONE))])
        return self._spread[memo]

    def _build_pooled(self, action: Action, args: tuple[str, ...], piset: frozenset[int],
                      rng: np.random.Generator | None) -> ActionModel:
        call = f"{action.name}({', '.join(args)})"
        pre = pre_set_text(action, piset)
        keys: dict[str, PoolKey] = {"ground": (action.name, args, piset),
                                    "typed": (action.name, self._types(args), piset),
                                    "action": (action.name, piset)}
        level = next((lv for lv in ("ground", "typed", "action")
                      if self._counts_at(lv, keys[lv])), "prior")
        backoffs: list[Backoff] = []
        borrows: list[Borrow] = []
        counts = self._counts_at(level, keys[level]) if level != "prior" else None
        if level == "typed" and counts is not None:
            backoffs.append(Backoff(call, pre, "outcomes",
                                    f"typed ({counts.n} observations of {action.name} on "
                                    f"{', '.join(self._types(args))})"))
        elif level == "action" and counts is not None:
            backoffs.append(Backoff(call, pre, "outcomes",
                                    f"the action ({counts.n} observations of {action.name} "
                                    "on arguments of other types)"))
        elif level == "prior":
            if action.prior is None:
                raise ModelError(
                    f"no experience of {call} with pre-condition {pre} (nor of "
                    f"'{action.name}' on any arguments) and no ':prior' for '{action.name}' "
                    "in the domain's companion file; record executions of it or declare a "
                    "prior")
            backoffs.append(Backoff(call, pre, "outcomes", "the prior declared in the domain"))
        reported = level  # the level of the key's own data, as the report names it
        if level != "prior":  # the level whose estimate the key takes (see _effective)
            level = self._effective(level, keys[level])[0]
            counts = self._counts_at(level, keys[level])
        up = self._parent(level, keys[level]) if level != "prior" else None
        parent_text = self._parent_text(*up) if up is not None else ""
        if counts is None:
            group_p = self._group_p(action, None, rng)
        else:
            group_p = []
            for gi, g in enumerate(action.groups):
                a, b, kappa = self._group_prior(action, gi, level, keys[level])
                k, n = counts.success[gi], counts.n
                group_p.append(float(rng.beta(max(k + a, 1e-12), max(n - k + b, 1e-12)))
                               if rng is not None else (k + a) / (n + a + b))
                if kappa is not None:
                    borrows.append(Borrow(call, pre, f"success of group '{g.name}'",
                                          parent_text, n, kappa))
        modes = [self._pooled_modes(action, gi, level, keys, counts, call, pre, backoffs,
                                    borrows, parent_text, rng)
                 for gi in range(len(action.groups))]
        branches = self._branches(action, args, group_p, modes)
        durations: dict[str, Durations] = {}
        typed = self._counts_at("typed", keys["typed"])
        for br in branches:
            if br.label in durations:
                continue
            d, source, kd = self._pooled_durations(action, br.label, level, keys[level]) \
                if counts is not None else (None, None, None)
            what = f"duration of outcome '{br.label}'"
            if d is None:
                d = self._durations(action, br.label, counts, typed, call, pre, backoffs)
            elif source is not None:
                backoffs.append(Backoff(call, pre, what, "typed" if source == "typed" else
                                        "the action's (any arguments)"))
            if kd is not None and counts is not None:
                borrows.append(Borrow(call, pre, what, parent_text,
                                      len(counts.durations.get(br.label, _NONE)), kd))
            durations[br.label] = _resampled(d, rng)
        return ActionModel(call, pre, reported, counts.n if counts else 0, tuple(group_p),
                           tuple(branches), durations, tuple(backoffs), tuple(borrows))

    def _pooled_modes(self, action: Action, gi: int, level: str, keys: Mapping[str, PoolKey],
                      counts: _Counts | None, call: str, pre: str, backoffs: list[Backoff],
                      borrows: list[Borrow], parent_text: str,
                      rng: np.random.Generator | None) -> list[tuple[str | None, float]]:
        freqs, lam = self._mode_freqs(action, gi, level, keys[level]) \
            if counts is not None else (None, None)
        if freqs is None:
            return self._modes(action, gi, None, call, pre, backoffs, rng)
        group = action.groups[gi].name
        seen = counts.modes.get(gi) if counts is not None else None
        if not seen:
            backoffs.append(Backoff(call, pre, f"failure modes of group '{group}'",
                                    "the failures seen at the level above (none of its own)"))
        elif lam is not None:
            borrows.append(Borrow(call, pre, f"failure modes of group '{group}'", parent_text,
                                  sum(seen.values()), lam))
        items = sorted(freqs.items(), key=lambda kv: str(kv[0]))
        if rng is None:
            return items
        if seen and lam is not None:
            # The pooled posterior Dirichlet(m_k + λ·q_parent,k) = (f + λ)·q_pooled,k.
            f = sum(seen.values())
            w = rng.dirichlet([max(q * (f + lam), 1e-12) for _, q in items])
        elif seen:
            w = rng.dirichlet([c + 1.0 for _, c in sorted(seen.items(),
                                                          key=lambda kv: str(kv[0]))])
        else:
            return items
        return [(m, float(q)) for (m, _), q in zip(items, w, strict=True)]
