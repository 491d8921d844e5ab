"""Partial pooling: how much a ground estimate borrows from the estimate above it.

The learned model keys every estimate by action, ground arguments and the pre-condition
disjuncts that held (docs/reference/semantics.md). Under ``pooling="partial"`` (the default) an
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

# The pooling a learned model uses when none is given; every call that builds one takes a
# ``pooling`` parameter (the commands' --pooling), never a setting held by the process.
DEFAULT_POOLING: Pooling = "partial"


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


# ψ(x + c) − ψ(x) is its sum Σ_{j<c} 1/(x + j) for the first _DIRECT steps, and from
# x + _DIRECT (≥ 16) on the difference of ψ's asymptotic series: a count of 10^5 costs what
# one of 16 does.
_DIRECT = 16
# B_2k / 2k: ψ(y) = ln y − 1/(2y) − Σ_k (B_2k / 2k) y^(−2k); seven terms are within 1e-18
# of ψ for y ≥ 16.
_PSI_SERIES = (1 / 12, -1 / 120, 1 / 252, -1 / 240, 1 / 132, -691 / 32760, 1 / 12)
_LN2 = 0.6931471805599453  # ln 2, correctly rounded
_SQRT_HALF = 0.7071067811865476


def _atanh_x2(z: np.ndarray) -> np.ndarray:
    """2·atanh(z) for |z| ≤ 0.2, by its odd series to z^27 (within 1e-18)."""
    import numpy as np

    w = z * z
    p = np.full_like(z, 1 / 27)
    for k in range(12, -1, -1):
        p = p * w + 1 / (2 * k + 1)
    return np.asarray(2 * z * p, dtype=float)


def _log1p(r: np.ndarray) -> np.ndarray:
    """ln(1 + r) for r ≥ 0 from additions, multiplications and divisions alone (and
    frexp's exact split), so the same double on every machine, where libm's log is not."""
    import numpy as np

    small = _atanh_x2(r / (2 + r))  # ln(1 + r) = 2 atanh(r / (2 + r)); |z| ≤ 0.2 for r < 0.5
    m, e = np.frexp(1 + r)  # 1 + r = m·2^e, m in [1/2, 1)
    low = m < _SQRT_HALF
    m, e = np.where(low, 2 * m, m), np.where(low, e - 1, e)  # m in [√½, √2): |z| < 0.172
    big = e * _LN2 + _atanh_x2((m - 1) / (m + 1))
    return np.where(r < 0.5, small, big)


def _psi_series(y: np.ndarray) -> np.ndarray:
    """Σ_k (B_2k / 2k) y^(−2k), the part of ψ(y) beyond ln y − 1/(2y)."""
    import numpy as np

    w = 1 / (y * y)
    p = np.full_like(y, _PSI_SERIES[-1])
    for c in _PSI_SERIES[-2::-1]:
        p = p * w + c
    return p * w  # type: ignore[no-any-return]


def _psi_difference(y: np.ndarray, d: np.ndarray) -> np.ndarray:
    """ψ(y + d) − ψ(y) for y ≥ 16 and d ≥ 1, from the asymptotic series of ψ."""
    import numpy as np

    z = y + d
    return np.asarray(_log1p(d / y) + (0.5 / y - 0.5 / z) - (_psi_series(z) - _psi_series(y)),
                      dtype=float)


def _polya_score(terms: Sequence[tuple[float, float, int]]) -> Callable[[float], float]:
    """The derivative in κ of ``Σ sign · (log Γ(κu + c) − log Γ(κu))`` over ``terms``
    (sign, u, c), with c a whole count: ``Σ sign · u · (ψ(κu + c) − ψ(κu))``, where
    ψ(x + c) − ψ(x) = Σ_{j<c} 1/(x + j) is summed term by term for j < 16 and the rest is
    ψ(x + c) − ψ(x + 16) by ψ's asymptotic series (:func:`_psi_difference`).

    Every step is an IEEE-754 addition, subtraction, multiplication or division, each
    correctly rounded and none fused (each is a numpy operation of its own), and the parts
    are summed by :func:`math.fsum` (the correctly rounded sum, whatever their order): the
    score of a κ is the same double on every machine, which scipy's digamma and log-gamma
    and libm's log, from one build or processor against another's, need not be."""
    import numpy as np

    kept = [(s, u, c) for s, u, c in terms if c > 0]
    sign = np.array([s for s, _, _ in kept], dtype=float)
    u = np.array([u for _, u, _ in kept], dtype=float)
    c = np.array([c for _, _, c in kept], dtype=float)
    steps = np.arange(1, _DIRECT, dtype=float)
    inside = c[:, None] > steps[None, :]  # the terms j = 1 .. 15 each count has
    tail = c > _DIRECT
    long_sign, long_u = sign[tail], u[tail]
    rest = c[tail] - _DIRECT

    def score(k: float) -> float:
        x = k * u
        # j = 0 is u/(κu) = 1/κ: written so, the terms that cancel exactly do (a key seen
        # once adds +1/κ and −1/κ), where u/(κu) would leave a rounding's worth.
        parts = [sign * (1 / k),
                 np.where(inside, sign[:, None] * (u[:, None] / (x[:, None] + steps)),
                          0.0).ravel()]
        if len(rest):
            psi = _psi_difference(x[tail] + _DIRECT, rest)
            parts.append(long_sign * (long_u * psi))
        return math.fsum(np.concatenate(parts).tolist())

    return score


# Grid depth of the search for a sign change of the score: 2**5 + 1 points, each the
# geometric mean of its neighbours (about a factor 1.5 apart on [2, 10^6]).
_GRID_DEPTH = 5


def _maximise(score: Callable[[float], float], loglik: Callable[[float], float],
              lo: float, hi: float) -> float:
    """The maximiser of a smooth log-likelihood of κ on [lo, hi], from its score (its
    derivative): the local maxima the score shows on a grid of geometric means between
    ``lo`` and ``hi`` (a sign change from + to − between neighbours, about a factor 1.5
    apart, or an end the score points out of) are each bisected, at geometric means, until
    the geometric mean of the bracket's ends is one of them; where there are several, the
    log-likelihood (scipy's log-gamma, the one step not made of correctly rounded
    operations) chooses. The rest is additions, multiplications, divisions and square roots,
    each correctly rounded by IEEE-754, so the answer is the same double on every machine:
    the end of the last bracket where the score is nearer zero. A score that is zero on the
    whole grid (a flat likelihood) is ``hi``, complete pooling. A floor above the ceiling
    (a prior worth more than 10^6 observations) is the answer itself."""
    if lo >= hi:
        return lo
    grid = [lo, hi]
    for _ in range(_GRID_DEPTH):
        finer = [grid[0]]
        for a, b in itertools.pairwise(grid):
            finer += [math.sqrt(a * b), b]
        grid = finer
    s = [score(k) for k in grid]
    if not any(s):
        # A flat likelihood (keys tried, or failed, once each: each is a draw of its
        # parent's mean whatever κ; their ±1/κ terms cancel exactly): no evidence that the
        # keys differ, complete pooling, as τ² = 0 is for the durations.
        return hi
    found: list[float] = []
    if s[0] <= 0:
        found.append(lo)
    for i in range(len(grid) - 1):
        if s[i] > 0 and s[i + 1] < 0:
            found.append(_root(score, grid[i], grid[i + 1], s[i], s[i + 1]))
        elif s[i + 1] == 0:
            found.append(grid[i + 1])
    if s[-1] > 0:
        found.append(hi)
    if len(found) == 1:
        return found[0]
    # Several local maxima (rare): the one of higher likelihood, the smaller on a tie.
    return max(found, key=lambda k: (loglik(k), -k))


def _root(score: Callable[[float], float], a: float, b: float, sa: float, sb: float
            ) -> float:
    """The root of ``score`` in [a, b] (score(a) > 0 > score(b)): Illinois steps (regula
    falsi, the end that stays halving its score), and a step at the geometric mean of the
    ends whenever the last did not halve the bracket (in log κ), until the rounded mean of
    the ends is one of them (the ends are then adjacent doubles, or a unit in the last place
    or two apart). Every step is additions, multiplications, divisions and square roots."""
    fa, fb = sa, sb  # the scores the secant uses (halved at an end that stays)
    stay = 0  # +1: a stayed last step, -1: b did
    width = b / a
    secant = True
    while True:
        g = math.sqrt(a * b)
        if g <= a or g >= b:
            return a if abs(sa) <= abs(sb) else b
        m = a - fa * (b - a) / (fb - fa) if secant else g
        if not a < m < b:
            m = g
        sm = score(m)
        if sm == 0:
            return m
        if sm > 0:
            a, sa, fa = m, sm, sm
            if stay == -1:
                fb /= 2
            stay = -1
        else:
            b, sb, fb = m, sm, sm
            if stay == 1:
                fa /= 2
            stay = 1
        # A step that did not halve the bracket in log κ is followed by a bisection.
        secant = (b / a) * (b / a) <= width
        width = b / a


def beta_binomial_kappa(successes: Sequence[int], trials: Sequence[int],
                        means: Sequence[float], kappa_min: float) -> float | None:
    """The concentration κ maximising the Beta–Binomial likelihood of the keys' counts,
    key i drawn from Beta(κ·m_i, κ·(1 − m_i)) around its parent's mean m_i; None with
    fewer than two keys with data; the upper bound when no key was tried twice (the
    likelihood is then the same for every κ: no evidence that the keys differ). At the
    upper bound the keys are as alike as binomial noise allows (complete pooling)."""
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
    two keys that saw a failure, or when no key saw more than one mode (λ is then idle);
    the upper bound when no key failed twice (the likelihood is then the same for every
    λ)."""
    from scipy.special import gammaln

    rows = [(c, q) for c, q in zip(counts, means, strict=True) if sum(c.values()) > 0]
    if len(rows) < 2 or all(len([v for v in q.values() if v > 0]) < 2 for _, q in rows):
        return None

    def loglik(lam: float) -> float:
        parts = []
        for c, q in rows:
            f = sum(c.values())
            parts.append(float(gammaln(lam) - gammaln(f + lam)))
            for mode, qk in q.items():
                if qk > 0:
                    a = lam * qk
                    parts.append(float(gammaln(c.get(mode, 0) + a) - gammaln(a)))
        return math.fsum(parts)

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
