"""Is the robot calibrated? Expected success probabilities against outcomes, pooled over tasks.

Each task of a calibration suite gives one expected probability p (simulated from experience)
and n actual runs, k of which succeeded. Pooled over the tasks:

- the **Brier score**, the mean of (p − y)² over every actual run (y = 1 for a success);
- the **expected calibration error**, the runs binned by p into equal-width bins on [0, 1],
  Σ (n_b / N)·|ȳ_b − p̄_b|;
- the **logistic calibration** fit, logit P(y = 1) = a + b·logit(p) by maximum likelihood
  (Newton's method, which for the logistic model is IRLS), with Wald 95% intervals from the
  observed Fisher information. A calibrated model has b = 1 and a = 0; b < 1 means the
  predictions are too extreme (0.9 comes out less often than 0.9), b > 1 too timid;
- the **pooled χ²**, Σ (k − n·p)² / (n·p·(1 − p)) over the tasks, on as many degrees of
  freedom as tasks (each p is fixed before the runs: nothing is fitted), and its p-value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from selfassess.assess.reports.intervals import Z95

ECE_BINS = 10
# Expected probabilities are clamped this far inside (0, 1) before their logit is taken: a
# task the model calls certain would otherwise give an infinite covariate.
EDGE = 1e-6


@dataclass(frozen=True)
class Group:
    """One task's outcomes: ``successes`` of ``runs`` actual runs, expected ``p``."""

    p: float
    runs: int
    successes: int


def _expand(groups: Sequence[Group]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Every run as (expected p, outcome y)."""
    p = np.concatenate([np.full(g.runs, g.p) for g in groups]) if groups else np.empty(0)
    y = np.concatenate([np.r_[np.ones(g.successes), np.zeros(g.runs - g.successes)]
                        for g in groups]) if groups else np.empty(0)
    return p.astype(float), y.astype(float)


def brier(p: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """The Brier score: mean squared difference between the predictions and the outcomes."""
    pa, ya = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    return float(np.mean((pa - ya) ** 2))


def ece(p: npt.ArrayLike, y: npt.ArrayLike, bins: int = ECE_BINS) -> float:
    """Expected calibration error over ``bins`` equal-width bins of p on [0, 1] (bin b holds
    b/bins ≤ p < (b+1)/bins; p = 1 falls in the last)."""
    pa, ya = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    idx = np.minimum((pa * bins).astype(int), bins - 1)
    total = 0.0
    for b in np.unique(idx):
        m = idx == b
        total += m.sum() / len(pa) * abs(ya[m].mean() - pa[m].mean())
    return float(total)


@dataclass(frozen=True)
class LogisticFit:
    """logit P(y = 1) = intercept + slope·logit(p), with 95% Wald intervals; ``reason`` says
    why there is no fit (every outcome the same, one distinct p, separation)."""

    slope: float | None
    slope_interval: tuple[float, float] | None
    intercept: float | None
    intercept_interval: tuple[float, float] | None
    iterations: int
    reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON form (docs/reference/json.md)."""
        return {"slope": self.slope,
                "slope_interval": list(self.slope_interval) if self.slope_interval else None,
                "intercept": self.intercept,
                "intercept_interval": list(self.intercept_interval)
                if self.intercept_interval else None,
                "iterations": self.iterations, "reason": self.reason}


def _no_fit(reason: str, iterations: int = 0) -> LogisticFit:
    return LogisticFit(None, None, None, None, iterations, reason)


def logit(p: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """log(p / (1 − p)), with p clamped to [EDGE, 1 − EDGE]."""
    pa = np.clip(np.asarray(p, dtype=float), EDGE, 1 - EDGE)
    return np.asarray(np.log(pa / (1 - pa)), dtype=float)


def logistic_calibration(p: npt.ArrayLike, y: npt.ArrayLike, *, max_iter: int = 100,
                         tol: float = 1e-10) -> LogisticFit:
    """Fit logit P(y = 1) = a + b·logit(p) by Newton's method (IRLS) from a = 0, b = 1."""
    x, ya = logit(p), np.asarray(y, dtype=float)
    if len(np.unique(x)) < 2:
        return _no_fit("the runs have fewer than two distinct expected probabilities")
    if ya.min() == ya.max():
        return _no_fit("every run had the same outcome: the fit runs off to infinity")
    design = np.column_stack([np.ones_like(x), x])
    beta = np.array([0.0, 1.0])
    from scipy.special import expit

    for it in range(1, max_iter + 1):
        mu = expit(design @ beta)
        info = design.T @ (design * (mu * (1 - mu))[:, None])  # observed = expected here
        try:
            step = np.linalg.solve(info, design.T @ (ya - mu))
        except np.linalg.LinAlgError:
            return _no_fit("the information matrix is singular (separated outcomes)", it)
        beta = beta + step
        if not np.all(np.isfinite(beta)):
            return _no_fit("the fit ran off to infinity (separated outcomes)", it)
        if np.max(np.abs(step)) < tol:
            break
    else:
        return _no_fit(f"Newton's method did not converge in {max_iter} steps (the outcomes "
                       "are separated by the expected probability)", max_iter)
    mu = expit(design @ beta)
    info = design.T @ (design * (mu * (1 - mu))[:, None])
    se = np.sqrt(np.diag(np.linalg.inv(info)))
    a, b = float(beta[0]), float(beta[1])
    return LogisticFit(b, (b - Z95 * float(se[1]), b + Z95 * float(se[1])),
                       a, (a - Z95 * float(se[0]), a + Z95 * float(se[0])), it)


def pooled_chi2(groups: Sequence[Group]) -> dict[str, Any]:
    """Σ (k − n·p)² / (n·p·(1 − p)) over the groups with 0 < p < 1, on as many degrees of
    freedom as those groups, and the chance of at least as large a value if every p were
    right. A group the model calls certain (p = 0 or 1) has no variance: it is counted in
    ``certain`` and left out."""
    from scipy.stats import chi2

    used = [g for g in groups if 0 < g.p < 1 and g.runs > 0]
    value = sum((g.successes - g.runs * g.p) ** 2 / (g.runs * g.p * (1 - g.p)) for g in used)
    df = len(used)
    return {"value": float(value), "df": df,
            "p_value": float(chi2.sf(value, df)) if df else None,
            "certain": len(groups) - df}


def calibration(groups: Sequence[Group]) -> dict[str, Any]:
    """The pooled calibration measures of the module's docstring, as JSON
    (docs/reference/json.md)."""
    p, y = _expand(groups)
    if len(p) == 0:
        raise ValueError("calibration needs at least one actual run")
    n, k = len(y), int(y.sum())
    expected = float(p.sum())
    return {"runs": n, "successes": k, "expected_successes": expected,
            "brier": brier(p, y),
            "ece": {"value": ece(p, y), "bins": ECE_BINS,
                    "binning": f"{ECE_BINS} equal-width bins of the expected probability on "
                               "[0, 1], weighted by their runs"},
            "logistic": logistic_calibration(p, y).to_json(),
            "chi2": pooled_chi2(groups)}


def reliability_bins(groups: Sequence[Group], count: int = ECE_BINS) -> list[dict[str, Any]]:
    """The runs of each non-empty bin of the expected probability (as :func:`ece` bins
    them): runs, mean expected p, actual rate. What a reliability diagram draws."""
    p, y = _expand(groups)
    idx = np.minimum((p * count).astype(int), count - 1)
    return [{"low": b / count, "high": (b + 1) / count, "runs": int((idx == b).sum()),
             "expected": float(p[idx == b].mean()), "actual": float(y[idx == b].mean())}
            for b in sorted(set(idx.tolist()))]

