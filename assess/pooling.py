"""Partial pooling: how much a ground estimate borrows from the estimate above it.

The learned model keys every estimate by action, ground arguments and the pre-condition
disjuncts that held (docs/semantics.md). Under ``pooling="partial"`` (the default) an
estimate of a key with few observations is shrunk toward its parent's (ground toward typed,
typed toward the action's), by as much as the data say the keys of one action differ:

- a success group: each key's rate is drawn from a Beta with the parent's mean and a
  concentration κ; κ is the marginal maximum-likelihood estimate of the Beta–Binomial over
  every key of the action at that level (:func:`beta_binomial_kappa`), and the key's
  estimate is the posterior mean ``(s + κ·p_parent) / (n + κ)``;
- failure modes: the same with a Dirichlet–multinomial (:func:`dirichlet_multinomial_lambda`);
- durations: the random-effects model of the keys' mean durations (DerSimonian–Laird's
  between-key variance τ² against the within-key variance σ², :func:`duration_kappa`); a
  key's durations are its own observations with weight ``n / (n + σ²/τ²)`` and its parent's
  distribution with the rest (:func:`mixture`).

Where a level has fewer than two keys with data there is nothing to estimate the spread
from, and that level keeps the unpooled estimator. κ is searched in ``[KAPPA_MIN, KAPPA_MAX]``:
the lower end keeps the prior's weight of pseudo-counts (so 25 successes in 25 tries never
become "always succeeds"), the upper end is complete pooling for practical purposes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:  # imported where used: the commands read --pooling before any numpy
    import numpy as np

Pooling = Literal["partial", "none"]
POOLINGS: tuple[Pooling, ...] = ("partial", "none")

_POOLING: list[Pooling] = ["partial"]


def default_pooling() -> Pooling:
    """The pooling a learned model uses when none is given: ``"partial"``, or what a
    command's ``--pooling`` set for the command's duration (:func:`use_pooling`)."""
    return _POOLING[0]


def use_pooling(pooling: Pooling) -> Pooling:
    """Make ``pooling`` the default of models built from now on; returns the previous one
    (the commands restore it when they finish)."""
    if pooling not in POOLINGS:
        raise ValueError(f"pooling must be one of {', '.join(POOLINGS)}, not {pooling!r}")
    previous, _POOLING[0] = _POOLING[0], pooling
    return previous

KAPPA_MAX = 1e6


@dataclass(frozen=True)
class Borrow:
    """How much one estimate borrowed from its parent: ``weight`` is the parent's share of
    the estimate, κ / (n + κ)."""

    call: str
    pre: str
    what: str
    parent: str
    n: int
    kappa: float

    @property
    def weight(self) -> float:
        """The parent's share of the estimate, in [0, 1]."""
        return self.kappa / (self.n + self.kappa)

    def __str__(self) -> str:
        # At the search's upper end the keys differ no more than noise: complete pooling.
        k = "∞" if self.kappa >= 0.99 * KAPPA_MAX else f"{self.kappa:.3g}"
        return (f"{self.call} [{self.pre}] {self.what}: {100 * self.weight:.0f}% from "
                f"{self.parent} (κ {k}, {self.n} observation(s) of its own)")


def _polya_score(terms: Sequence[tuple[float, float, int]]) -> Callable[[float], float]:
    """The derivative in κ of ``Σ sign · (log Γ(κu + c) − log Γ(κu))`` over ``terms``
    (sign, u, c), with c a whole count: ``Σ sign Σ_{j<c} 1/(κ + j/u)``, since
    ψ(x + c) − ψ(x) = Σ_{j<c} 1/(x + j).

    Every term is one IEEE-754 addition and one division, each correctly rounded, and the
    terms are summed by :func:`math.fsum` (the correctly rounded sum, whatever their
    order): the score of a κ is the same double on every machine, which the digamma and
    log-gamma functions of one build or processor against another's are not."""
    import numpy as np

    acc: dict[float, float] = {}
    for sign, u, c in terms:
        for j in range(int(c)):
            d = j / u
            acc[d] = acc.get(d, 0.0) + sign
    # Terms with the same offset share one division (weights are whole numbers, exact).
    offsets = np.array(sorted(d for d, w in acc.items() if w != 0.0), dtype=float)
    weights = np.array([acc[d] for d in offsets.tolist()], dtype=float)

    def score(k: float) -> float:
        return math.fsum((weights / (k + offsets)).tolist())

    return score


# Grid depth of the search for a sign change of the score: 2**5 + 1 points, each the
# geometric mean of its neighbours (about a factor 1.5 apart on [2, 10^6]).
_GRID_DEPTH = 5


def _maximise(score: Callable[[float], float], loglik: Callable[[float], float],
              lo: float, hi: float) -> float:
    """The maximiser of a smooth log-likelihood of κ on [lo, hi], from its score (its
    derivative): every local maximum is bracketed on a grid of geometric means between
    ``lo`` and ``hi`` (a sign change of the score from + to −, or an end the score points
    out of), and bisected, by geometric means, until its bracket is two adjacent doubles;
    where there are several, the log-likelihood chooses. Only additions, multiplications,
    divisions and square roots are used, each correctly rounded by IEEE-754, so the answer
    is the same double on every machine: the end of the bracket where the score is
    nearer zero."""
    grid = [lo, hi]
    for _ in range(_GRID_DEPTH):
        finer = [grid[0]]
        for a, b in itertools.pairwise(grid):
            finer += [math.sqrt(a * b), b]
        grid = finer
    s = [score(k) for k in grid]
    found: list[float] = []
    if s[0] <= 0:
        found.append(lo)
    for i in range(len(grid) - 1):
        if s[i] > 0 and s[i + 1] < 0:
            found.append(_bisect(score, grid[i], grid[i + 1], s[i], s[i + 1]))
        elif s[i + 1] == 0:
            found.append(grid[i + 1])
    if s[-1] > 0:
        found.append(hi)
    if len(found) == 1:
        return found[0]
    # Several local maxima (rare): the one of higher likelihood, the smaller on a tie.
    return max(found, key=lambda k: (loglik(k), -k))


def _bisect(score: Callable[[float], float], a: float, b: float, sa: float, sb: float
            ) -> float:
    """The root of ``score`` in [a, b] (score(a) > 0 > score(b)), bisected at geometric
    means until no double lies between the ends."""
    while True:
        m = math.sqrt(a * b)
        if m <= a or m >= b:
            return a if abs(sa) <= abs(sb) else b
        sm = score(m)
        if sm > 0:
            a, sa = m, sm
        elif sm < 0:
            b, sb = m, sm
        else:
            return m


def beta_binomial_kappa(successes: Sequence[int], trials: Sequence[int],
                        means: Sequence[float], kappa_min: float) -> float | None:
    """The concentration κ maximising the Beta–Binomial likelihood of the keys' counts,
    key i drawn from Beta(κ·m_i, κ·(1 − m_i)) around its parent's mean m_i; None with
    fewer than two keys with data. At the upper bound the keys are as alike as binomial
    noise allows (complete pooling)."""
    import numpy as np
    from scipy.special import betaln

    s = np.asarray(successes, dtype=float)
    n = np.asarray(trials, dtype=float)
    m = np.clip(np.asarray(means, dtype=float), 1e-9, 1 - 1e-9)
    keep = n > 0
    if int(keep.sum()) < 2:
        return None
    s, n, m = s[keep], n[keep], m[keep]

    def loglik(k: float) -> float:
        a, b = k * m, k * (1 - m)
        return math.fsum((betaln(s + a, n - s + b) - betaln(a, b)).tolist())

    score = _polya_score([(1.0, u, c) for u, c in zip(m.tolist(), s.tolist(), strict=True)]
                         + [(1.0, 1 - u, c) for u, c in zip(m.tolist(), (n - s).tolist(),
                                                            strict=True)]
                         + [(-1.0, 1.0, c) for c in n.tolist()])
    return _maximise(score, loglik, kappa_min, KAPPA_MAX)


def dirichlet_multinomial_lambda(counts: Sequence[dict[str | None, int]],
                                 means: Sequence[dict[str | None, float]],
                                 lambda_min: float) -> float | None:
    """The concentration λ maximising the Dirichlet–multinomial likelihood of the keys'
    failure-mode counts, key i around its parent's mode frequencies; None with fewer than
    two keys that saw a failure, or when no key saw more than one mode (λ is then idle)."""
    from scipy.special import gammaln

    rows = [(c, q) for c, q in zip(counts, means, strict=True) if sum(c.values()) > 0]
    if len(rows) < 2 or all(len([v for v in q.values() if v > 0]) < 2 for _, q in rows):
        return None

    def loglik(lam: float) -> float:
        total = 0.0
        for c, q in rows:
            f = sum(c.values())
            total += float(gammaln(lam) - gammaln(f + lam))
            for mode, qk in q.items():
                if qk > 0:
                    a = lam * qk
                    total += float(gammaln(c.get(mode, 0) + a) - gammaln(a))
        return total

    terms: list[tuple[float, float, int]] = []
    for c, q in rows:
        terms.append((-1.0, 1.0, sum(c.values())))
        terms += [(1.0, qk, c.get(mode, 0)) for mode, qk in q.items() if qk > 0]
    return _maximise(_polya_score(terms), loglik, lambda_min, KAPPA_MAX)


def duration_kappa(groups: Sequence[Sequence[float] | np.ndarray]) -> float | None:
    """σ²/τ² of the keys' durations: σ² the pooled within-key variance, τ² the between-key
    variance of the true means (DerSimonian–Laird's moment estimate); a key's own
    durations then weigh n / (n + σ²/τ²). None with fewer than two keys of two or more
    durations; KAPPA_MAX where the means differ no more than noise (τ² = 0)."""
    import numpy as np

    arrays = [np.asarray(g, dtype=float).tolist() for g in groups if len(g) >= 2]
    if len(arrays) < 2:
        return None
    # Every sum is math.fsum's, correctly rounded whatever the order of its terms: the
    # same κ on every machine and for every order the store hands the durations back in.
    fsum = math.fsum
    means = [fsum(a) / len(a) for a in arrays]
    dof = sum(len(a) - 1 for a in arrays)
    sigma2 = fsum((x - y) * (x - y) for a, y in zip(arrays, means, strict=True) for x in a) / dof
    if sigma2 <= 0:
        return KAPPA_MAX  # every key's durations constant: nothing to tell them apart by
    w = [len(a) / sigma2 for a in arrays]
    sw = fsum(w)
    ybar = fsum(wi * yi for wi, yi in zip(w, means, strict=True)) / sw
    q = fsum(wi * (yi - ybar) * (yi - ybar) for wi, yi in zip(w, means, strict=True))
    denom = sw - fsum(wi * wi for wi in w) / sw
    tau2 = max(0.0, (q - (len(arrays) - 1)) / denom) if denom > 0 else 0.0
    if tau2 <= 0:
        return KAPPA_MAX
    return float(min(KAPPA_MAX, sigma2 / tau2))


def mixture(own: np.ndarray, parent: np.ndarray, parent_weights: np.ndarray | None,
            own_share: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples and their probabilities for a draw that is one of ``own`` (uniformly) with
    probability ``own_share`` and one of the parent's distribution otherwise."""
    import numpy as np

    pw = np.full(len(parent), 1.0 / len(parent)) if parent_weights is None else parent_weights
    samples = np.concatenate([own, parent])
    weights = np.concatenate([np.full(len(own), own_share / len(own)), (1 - own_share) * pw])
    return samples, weights / weights.sum()
