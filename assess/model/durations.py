"""Durations per outcome: the observed values, their back-off, and resampling for the posterior."""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

# The durations of an outcome not observed: the empty sample.
_NONE = np.zeros(0)


@dataclass
class _Counts:
    """One key's counts: observations, successes per group, failure modes per group, and
    the durations (observed order) per outcome label and of all outcomes."""

    n: int = 0
    success: Counter[int] = field(default_factory=Counter)
    modes: dict[int, Counter[str | None]] = field(default_factory=lambda: defaultdict(Counter))
    durations: dict[str, np.ndarray] = field(default_factory=dict)
    all_durations: np.ndarray = field(default_factory=lambda: _NONE)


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
    """A duration distribution: resampled observations (each equally likely, or with the
    probabilities ``weights`` where partial pooling mixed in the parent's), or the prior's
    gamma."""

    samples: np.ndarray | None
    mean: float
    std: float
    weights: np.ndarray | None = None

    @cached_property
    def cumulative(self) -> np.ndarray:
        """The cumulative sum of ``weights``, for drawing by inversion."""
        assert self.weights is not None
        return np.cumsum(self.weights)

    def pick(self, u: np.ndarray | float) -> np.ndarray:
        """The samples' indices that uniform numbers ``u`` select under ``weights``."""
        assert self.samples is not None
        idx = np.searchsorted(self.cumulative, u, side="right")
        return np.minimum(idx, len(self.samples) - 1)

    @cached_property
    def _buckets(self) -> tuple[np.ndarray, np.ndarray, int]:
        """For :meth:`sample`: ``k`` equal buckets of [0, 1) (and one for a ``u·k`` that
        rounds up to ``k``), the sample every ``u`` in a bucket selects, or NaN where a
        cumulative weight falls inside the bucket (durations are never NaN), and for those
        the index of the first weight above the bucket's start, or -1 where more than one
        falls inside (there ``u`` must be searched). The bounds are widened by more than
        the rounding of ``u·k`` can err."""
        assert self.samples is not None
        c = self.cumulative
        k = self._bucket_count
        edges = np.arange(k + 1) / k
        below = np.searchsorted(c, edges * (1 - 2.0 ** -50), side="right")
        above = np.searchsorted(c, (edges + 1 / k) * (1 + 2.0 ** -50), side="right")
        table = self.samples[np.minimum(below, len(c) - 1)].astype(float)
        table[above != below] = np.nan
        # With one cumulative weight c[lo] inside the bucket, every u there selects lo or
        # lo + 1, as u < c[lo] or not: one comparison instead of a binary search.
        first = np.where(above == below + 1, below, -1)
        return table, first, k

    @property
    def _bucket_count(self) -> int:
        assert self.samples is not None
        return min(max(32 * len(self.samples), 1024), 1 << 20)

    def sample(self, u: np.ndarray) -> np.ndarray:
        """``samples[pick(u)]``, to the value. Many at once go through buckets of [0, 1):
        most ``u`` fall in a bucket no cumulative weight crosses, whose sample is known;
        most of the rest in a bucket one weight crosses, settled by one comparison; only
        what is left is searched (the binary search of every draw was most of a
        partial-pooling draw's time). The buckets are made once this distribution has
        been asked for as many draws as there are buckets: a posterior draw's 4,096 from a
        key of 10^5 observations would otherwise build a table of 2^20 buckets to use
        4,096 of them."""
        assert self.samples is not None
        if len(u) < 4096:
            return np.take(self.samples, self.pick(u))
        if "_buckets" not in self.__dict__:
            asked = self.__dict__.get("_asked", 0) + len(u)
            self.__dict__["_asked"] = asked  # a count, not a parameter: frozen regardless
            if asked < self._bucket_count:
                return np.take(self.samples, self.pick(u))
        table, first, k = self._buckets
        b = np.empty(len(u), dtype=np.intp)
        np.multiply(u, float(k), out=b, casting="unsafe")  # floor(u·k): u·k ≥ 0
        out: np.ndarray = np.take(table, b)
        look = np.flatnonzero(np.isnan(out))
        if look.size:
            ul = u[look]
            lo = np.take(first, np.take(b, look))
            one = lo >= 0
            idx = np.where(one, lo, 0)
            idx += one & (ul >= np.take(self.cumulative, idx))
            many = np.flatnonzero(~one)
            if many.size:
                idx[many] = self.pick(ul[many])
            out[look] = np.take(self.samples, np.minimum(idx, len(self.samples) - 1))
        return out

    def draw(self, rng: np.random.Generator) -> float:
        """One duration in seconds."""
        if self.samples is not None:
            if self.weights is not None:
                return float(self.samples[int(self.pick(rng.random()))])
            return float(self.samples[rng.integers(len(self.samples))])
        if self.std <= 0:
            return self.mean
        shape = (self.mean / self.std) ** 2
        return float(rng.gamma(shape, self.mean / shape))


# A posterior draw resamples at most this many of a key's durations: beyond it a resample
# is of RESAMPLE draws (an m-out-of-n bootstrap, whose spread is that of RESAMPLE
# observations: wider than the key's own, and already a few percent of its mean), so that
# a draw costs the same from 10^4 observations as from 10^6. The shipped experience's keys
# hold at most 1,140 durations: their draws are the full bootstrap.
RESAMPLE = 4096


def _resampled(d: Durations, rng: np.random.Generator | None) -> Durations:
    """With ``rng``, a bootstrap resample of an empirical duration distribution (the
    uncertainty of what was observed); otherwise ``d`` itself."""
    if rng is None or d.samples is None:
        return d
    m = min(len(d.samples), RESAMPLE)
    if d.weights is not None:
        arr = d.sample(rng.random(m))
    else:
        arr = d.samples[rng.integers(len(d.samples), size=m)]
    return Durations(arr, *_moments(arr))


def _moments(arr: np.ndarray) -> tuple[float, float]:
    """``arr.mean()`` and ``arr.std()``, to the last bit (the same reductions in the same
    order), without numpy's dispatch around them: a posterior draw resamples every
    duration distribution it reaches, and the dispatch was most of that time."""
    n = len(arr)
    mean = arr.sum() / n
    d = arr - mean
    return float(mean), math.sqrt((d * d).sum() / n)


def _empirical(values: np.ndarray | list[float]) -> Durations:
    arr = np.asarray(values, dtype=float)
    return Durations(arr, *_moments(arr))
