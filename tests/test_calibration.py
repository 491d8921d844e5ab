"""The calibration measures of a suite, on data whose answers are known: generated outcomes
from calibrated and miscalibrated predictions (seeded, with bounds from n), scipy's χ², and
small cases worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom, chi2, chisquare

from selfassess.assess.reports.calibration import (
    Group,
    brier,
    calibration,
    ece,
    logistic_calibration,
    logit,
    pooled_chi2,
    reliability_bins,
)
from selfassess.assess.reports.intervals import Z95


def _slope_se(p: np.ndarray, a: float, b: float) -> float:
    """The slope's standard error at the true (a, b): the inverse Fisher information of n
    runs at these predictions."""
    x = logit(p)
    mu = 1 / (1 + np.exp(-(a + b * x)))
    w = mu * (1 - mu)
    info = np.array([[w.sum(), (w * x).sum()], [(w * x).sum(), (w * x * x).sum()]])
    return float(math.sqrt(np.linalg.inv(info)[1, 1]))


def _generated(n: int, a: float, b: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.uniform(0.05, 0.95, n)
    truth = 1 / (1 + np.exp(-(a + b * logit(p))))
    return p, (rng.random(n) < truth).astype(float)


def test_a_calibrated_generator_gives_slope_one_within_its_interval() -> None:
    p, y = _generated(4000, 0.0, 1.0, seed=15)
    fit = logistic_calibration(p, y)
    se = _slope_se(p, 0.0, 1.0)
    assert fit.slope is not None and fit.slope_interval is not None
    assert fit.intercept_interval is not None
    lo, hi = fit.slope_interval
    assert lo <= 1.0 <= hi
    assert abs(fit.slope - 1.0) < 3 * se
    # The reported interval is the one the information at n runs gives.
    assert (hi - lo) / 2 == pytest.approx(Z95 * se, rel=0.2)
    ilo, ihi = fit.intercept_interval
    assert fit.intercept is not None and abs(fit.intercept) < 3 * (ihi - ilo) / (2 * Z95)


def test_a_miscalibrated_generator_gives_a_slope_outside() -> None:
    # Predictions too extreme: the truth is logit⁻¹(0.6·logit p), 0.9 comes out 0.79.
    p, y = _generated(4000, 0.0, 0.6, seed=16)
    fit = logistic_calibration(p, y)
    assert fit.slope is not None and fit.slope_interval is not None
    assert fit.slope_interval[1] < 1.0
    assert abs(fit.slope - 0.6) < 3 * _slope_se(p, 0.0, 0.6)


def test_two_predictions_fit_each_rate_exactly() -> None:
    # With two distinct predictions the model is saturated: the fit goes through both
    # groups' observed rates, and each group's log-odds has variance 1 / (n q (1 − q)).
    n1, k1, n2, k2 = 40, 10, 60, 45
    p = np.r_[np.full(n1, 0.2), np.full(n2, 0.8)]
    y = np.r_[np.ones(k1), np.zeros(n1 - k1), np.ones(k2), np.zeros(n2 - k2)]
    fit = logistic_calibration(p, y)
    q1, q2 = k1 / n1, k2 / n2
    x1, x2 = math.log(0.2 / 0.8), math.log(0.8 / 0.2)
    slope = (math.log(q2 / (1 - q2)) - math.log(q1 / (1 - q1))) / (x2 - x1)
    assert fit.slope == pytest.approx(slope, rel=1e-9)
    assert fit.intercept == pytest.approx(math.log(q1 / (1 - q1)) - slope * x1, rel=1e-9)
    se = math.sqrt(1 / (n1 * q1 * (1 - q1)) + 1 / (n2 * q2 * (1 - q2))) / (x2 - x1)
    assert fit.slope_interval == pytest.approx((slope - Z95 * se, slope + Z95 * se), rel=1e-9)


@pytest.mark.parametrize(("p", "y", "why"), [
    ([0.3, 0.6, 0.9], [1, 1, 1], "same outcome"),
    ([0.7, 0.7, 0.7], [1, 0, 1], "fewer than two distinct"),
    ([0.2, 0.2, 0.8, 0.8], [0, 0, 1, 1], "separated"),
])
def test_no_fit_says_why(p: list[float], y: list[int], why: str) -> None:
    fit = logistic_calibration(p, y)
    assert fit.slope is None and fit.slope_interval is None and fit.reason is not None
    assert why in fit.reason


def test_pooled_chi2_is_the_sum_of_each_tasks_pearson_chi2() -> None:
    groups = [Group(0.9, 50, 41), Group(0.5, 60, 38), Group(0.1, 40, 9), Group(0.75, 30, 20)]
    result = pooled_chi2(groups)
    # Each task is a two-cell table (successes, failures) with p fixed in advance.
    by_scipy = [chisquare([g.successes, g.runs - g.successes],
                          [g.runs * g.p, g.runs * (1 - g.p)]) for g in groups]
    assert result["value"] == pytest.approx(sum(float(r.statistic) for r in by_scipy))
    assert result["df"] == 4
    assert result["p_value"] == pytest.approx(float(chi2.sf(result["value"], 4)))
    # A task the model calls certain has no variance: left out, and counted.
    certain = pooled_chi2([*groups, Group(1.0, 10, 10)])
    assert certain["df"] == 4 and certain["certain"] == 1
    assert certain["value"] == pytest.approx(result["value"])


def test_the_chi2_test_rejects_a_right_model_about_one_time_in_twenty() -> None:
    rng = np.random.default_rng(2024)
    ps = np.linspace(0.1, 0.9, 12)
    trials = 600
    rejected = sum(
        pooled_chi2([Group(float(p), 50, int(rng.binomial(50, p))) for p in ps])["p_value"]
        < 0.05 for _ in range(trials))
    # A 99.9% band of a Binomial(600, 0.05), widened for the χ² approximation at n = 50.
    lo, hi = binom.ppf([0.0005, 0.9995], trials, 0.05)
    assert lo - 5 <= rejected <= hi + 5


def test_brier_and_ece_by_hand() -> None:
    p = [0.9, 0.9, 0.2, 0.2, 0.2]
    y = [1, 0, 0, 0, 1]
    assert brier(p, y) == pytest.approx((0.01 + 0.81 + 0.04 + 0.04 + 0.64) / 5)
    # Bin 9 holds the two 0.9s (rate 1/2), bin 2 the three 0.2s (rate 1/3).
    assert ece(p, y) == pytest.approx(2 / 5 * 0.4 + 3 / 5 * (1 / 3 - 0.2))
    # p = 1 falls in the last bin, with 0.95.
    assert ece([1.0, 0.95], [1, 1]) == pytest.approx(0.025)
    assert ece([0.5], [1], bins=2) == pytest.approx(0.5)


def test_the_pooled_document_adds_up() -> None:
    groups = [Group(0.9, 20, 17), Group(0.4, 30, 13), Group(0.15, 10, 2)]
    doc = calibration(groups)
    assert doc["runs"] == 60 and doc["successes"] == 32
    assert doc["expected_successes"] == pytest.approx(18 + 12 + 1.5)
    per_run_p = [0.9] * 20 + [0.4] * 30 + [0.15] * 10
    per_run_y = [1] * 17 + [0] * 3 + [1] * 13 + [0] * 17 + [1] * 2 + [0] * 8
    assert doc["brier"] == pytest.approx(brier(per_run_p, per_run_y))
    assert doc["ece"]["value"] == pytest.approx(ece(per_run_p, per_run_y))
    assert doc["logistic"]["slope"] == logistic_calibration(per_run_p, per_run_y).slope
    b = reliability_bins(groups)
    assert [x["runs"] for x in b] == [10, 30, 20]
    assert [x["actual"] for x in b] == pytest.approx([0.2, 13 / 30, 0.85])
