"""Small statistics used by reports: intervals, summaries, divergences, distances."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Z95 = 1.959963984540054
QUANTILES = (5, 25, 50, 75, 95)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a proportion k/n (95% by default); (0, 1) when n = 0."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At k = 0 (or n) an end is 0 (or 1) exactly; rounding must not put the estimate outside.
    return (0.0 if k == 0 else max(0.0, centre - half),
            1.0 if k == n else min(1.0, centre + half))


@dataclass(frozen=True)
class Summary:
    """Mean, standard deviation and quantiles of a sample of durations (seconds)."""

    n: int
    mean: float
    std: float
    quantiles: dict[int, float]

    def to_json(self) -> dict[str, object]:
        """JSON form; quantile keys are percentages as strings."""
        return {"n": self.n, "mean": self.mean, "std": self.std,
                "quantiles": {str(q): v for q, v in self.quantiles.items()}}


def summarize(values: Sequence[float] | np.ndarray) -> Summary | None:
    """Summary of a sample; None for an empty one."""
    if len(values) == 0:
        return None
    arr = np.asarray(values, dtype=float)
    qs = np.percentile(arr, QUANTILES)
    return Summary(len(arr), float(arr.mean()), float(arr.std(ddof=1)) if len(arr) > 1 else 0.0,
                   {q: float(v) for q, v in zip(QUANTILES, qs, strict=True)})


def kl_gaussian(actual: npt.ArrayLike, expected: npt.ArrayLike) -> float:
    """D_KL(P‖Q) between normal fits of the actual (P) and expected (Q) samples.

    Closed form: log(σ_Q/σ_P) + (σ_P² + (μ_P − μ_Q)²) / (2σ_Q²) − 1/2. A side with no
    spread is a point mass: two equal point masses give 0, anything else infinity (P is not
    absolutely continuous with respect to Q), which JSON writes as null.
    """
    p = np.asarray(actual, dtype=float)
    q = np.asarray(expected, dtype=float)
    if len(p) < 2 or len(q) < 2:
        raise ValueError("the Gaussian KL estimate needs at least two runs on each side")
    mp, mq = p.mean(), q.mean()
    sp, sq = p.std(ddof=1), q.std(ddof=1)
    if sp == 0 or sq == 0:
        return 0.0 if sp == sq and mp == mq else math.inf
    return float(math.log(sq / sp) + (sp * sp + (mp - mq) ** 2) / (2 * sq * sq) - 0.5)


def kl_knn(actual: npt.ArrayLike, expected: npt.ArrayLike) -> float | None:
    """D_KL(P‖Q) by the 1-nearest-neighbour estimator of Wang, Kulkarni and Verdú (2009).

    For 1-D samples x (n from P) and y (m from Q):
    (1/n) Σ log(ν(i)/ρ(i)) + log(m/(n−1)), where ρ(i) is the distance from x_i to its nearest
    other x and ν(i) to its nearest y. Non-parametric: it sees the bimodal shape that failed
    runs give a duration distribution, which the normal fit does not.

    The estimator is for continuous samples: with a tie (a zero distance, as durations
    logged to 0.1 s give) it is not defined, and None is returned rather than a value set by
    whatever the zero is floored at. A KL divergence is never negative: an estimate below 0
    (the estimator's noise when the two samples come from one distribution) is 0.
    """
    x = np.sort(np.asarray(actual, dtype=float))
    y = np.sort(np.asarray(expected, dtype=float))
    n, m = len(x), len(y)
    if n < 2 or m < 1:
        raise ValueError("the nearest-neighbour KL estimate needs two actual runs and one "
                         "expected run")
    gaps = np.diff(x)
    rho = np.minimum(np.r_[np.inf, gaps], np.r_[gaps, np.inf])
    idx = np.searchsorted(y, x)
    left = np.abs(x - y[np.clip(idx - 1, 0, m - 1)])
    right = np.abs(y[np.clip(idx, 0, m - 1)] - x)
    nu = np.minimum(left, right)
    if not (rho > 0).all() or not (nu > 0).all():
        return None
    return max(0.0, float(np.mean(np.log(nu / rho)) + math.log(m / (n - 1))))


def kl_text(value: float | None) -> str:
    """A KL estimate for a report: to 3 decimals, "∞", or "not defined" (None, NaN)."""
    if value is None or math.isnan(value):
        return "not defined"
    return "∞" if math.isinf(value) else f"{value:.3f}"


def total_variation(p: Mapping[str, float], q: Mapping[str, float]) -> float:
    """Total-variation distance ½ Σ |p(x) − q(x)| between two categorical distributions."""
    keys = set(p) | set(q)
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in keys)
