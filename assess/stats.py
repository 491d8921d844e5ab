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

    Closed form: log(σ_Q/σ_P) + (σ_P² + (μ_P − μ_Q)²) / (2σ_Q²) − 1/2. A zero standard
    deviation is floored at 1e-6 s so that identical constant samples give 0.
    """
    p = np.asarray(actual, dtype=float)
    q = np.asarray(expected, dtype=float)
    if len(p) < 2 or len(q) < 2:
        raise ValueError("the Gaussian KL estimate needs at least two runs on each side")
    mp, mq = p.mean(), q.mean()
    sp, sq = max(p.std(ddof=1), 1e-6), max(q.std(ddof=1), 1e-6)
    return float(math.log(sq / sp) + (sp * sp + (mp - mq) ** 2) / (2 * sq * sq) - 0.5)


def kl_knn(actual: npt.ArrayLike, expected: npt.ArrayLike) -> float:
    """D_KL(P‖Q) by the 1-nearest-neighbour estimator of Wang, Kulkarni and Verdú (2009).

    For 1-D samples x (n from P) and y (m from Q):
    (1/n) Σ log(ν(i)/ρ(i)) + log(m/(n−1)), where ρ(i) is the distance from x_i to its nearest
    other x and ν(i) to its nearest y. Ties are floored at 1e-9 s. Non-parametric: it sees the
    bimodal shape that failed runs give a duration distribution, which the normal fit does not.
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
    eps = 1e-9
    return float(np.mean(np.log(np.maximum(nu, eps) / np.maximum(rho, eps)))
                 + math.log(m / (n - 1)))


def total_variation(p: Mapping[str, float], q: Mapping[str, float]) -> float:
    """Total-variation distance ½ Σ |p(x) − q(x)| between two categorical distributions."""
    keys = set(p) | set(q)
    return 0.5 * sum(abs(p.get(k, 0.0) - q.get(k, 0.0)) for k in keys)
