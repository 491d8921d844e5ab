"""Intervals, divergences and distances used by reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfassess.assess.reports.intervals import kl_gaussian, kl_knn, total_variation, wilson


def test_wilson_contains_the_estimate_and_narrows() -> None:
    lo, hi = wilson(9, 15)
    assert lo < 0.6 < hi
    assert hi - lo > 0.4  # 15 runs, as in the paper: no better than about ±0.25
    lo2, hi2 = wilson(600, 1000)
    assert hi2 - lo2 < 0.07
    assert wilson(0, 0) == (0.0, 1.0)
    # The estimate is inside its interval at every k, the ends included (rounding once put
    # the lower end at 8.7e-19 for k = 0, found by tests/test_properties.py).
    for n in (1, 7, 300, 10_000):
        for k in (0, 1, n // 2, n - 1, n):
            lo, hi = wilson(k, n)
            assert 0 <= lo <= k / n <= hi <= 1, (k, n)


# (k, n): small and large n, the ends, and the paper's 9 of 15.
WILSON_CASES = [(0, 10), (1, 10), (9, 15), (15, 15), (50, 100), (600, 1000), (3, 2000),
                (1999, 2000)]


@pytest.mark.parametrize("k,n", WILSON_CASES)
def test_wilson_matches_scipy(k: int, n: int) -> None:
    from scipy.stats import binomtest

    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)


@pytest.mark.parametrize("k,n", WILSON_CASES)
def test_wilson_ends_solve_the_score_equation(k: int, n: int) -> None:
    """By definition the ends are the p at which the score statistic (k/n − p) /
    sqrt(p (1 − p) / n) is ±z, z the normal's 97.5% quantile; at k = 0 (or n) one end is 0
    (or 1) exactly and the other is z² / (n + z²) from it."""
    from scipy.stats import norm

    z = float(norm.ppf(0.975))
    lo, hi = wilson(k, n)
    for end in (lo, hi):
        if end in (0.0, 1.0):
            continue
        assert (k / n - end) ** 2 == pytest.approx(z * z * end * (1 - end) / n, rel=1e-9)
    if k == 0:
        assert (lo, hi) == pytest.approx((0.0, z * z / (n + z * z)))
    if k == n:
        assert (lo, hi) == pytest.approx((n / (n + z * z), 1.0))


@pytest.mark.parametrize("n", [30, 100, 400])
def test_wilson_covers_95_percent(n: int) -> None:
    """Coverage computed exactly, from the binomial's probabilities at each k: averaged
    over p in [0.05, 0.95], a 95% Wilson interval holds the true p 95% of the time, to
    within 0.005 (0.9515, 0.9497 and 0.9503 at these n); z = 1.8 or 2.2 would be 2 points
    off."""
    from scipy.stats import binom

    ks = np.arange(n + 1)
    ends = np.array([wilson(int(k), n) for k in ks])
    coverage = [float((binom.pmf(ks, n, p) * ((ends[:, 0] <= p) & (p <= ends[:, 1]))).sum())
                for p in np.linspace(0.05, 0.95, 91)]
    assert float(np.mean(coverage)) == pytest.approx(0.95, abs=0.005)


def test_kl_gaussian_of_the_papers_table_iii() -> None:
    # Two points at mean ± std/√2 have exactly that mean and sample standard deviation.
    def sample(mean: float, std: float) -> np.ndarray:
        return np.array([mean - std / math.sqrt(2), mean + std / math.sqrt(2)])

    p, q = sample(82.676, 4.553), sample(83.176, 5.399)
    expected = math.log(5.399 / 4.553) + (4.553**2 + 0.5**2) / (2 * 5.399**2) - 0.5
    assert kl_gaussian(p, q) == pytest.approx(expected)
    assert expected == pytest.approx(0.0303, abs=1e-4)  # the paper prints 0.303


def test_kl_knn_converges_to_the_closed_form() -> None:
    rng = np.random.default_rng(0)
    n, reps = 20000, 20
    truth = math.log(2.0) + (1.0 + 1.0) / 8.0 - 0.5
    # The estimator's standard error at this n, measured over independent replicates
    # (0.015 and 0.019 here): each estimate within five of them of the closed form, and the
    # replicates' mean within five of its own.
    for q_mean, q_std, want in ((1.0, 2.0, truth), (0.0, 1.0, 0.0)):
        est = np.array([kl_knn(rng.normal(0.0, 1.0, n), rng.normal(q_mean, q_std, n))
                        for _ in range(reps)])
        se = float(est.std(ddof=1))
        assert np.all(np.abs(est - want) <= 5 * se), (est, want)
        assert abs(est.mean() - want) <= 5 * se / math.sqrt(reps), (est.mean(), want)


def test_total_variation() -> None:
    assert total_variation({"a": 0.5, "b": 0.5}, {"a": 0.5, "b": 0.5}) == 0.0
    assert total_variation({"a": 1.0}, {"b": 1.0}) == 1.0
    assert total_variation({"a": 0.6, "b": 0.4}, {"a": 0.4, "c": 0.6}) == pytest.approx(0.6)


def test_noise_floor_shrinks_with_runs_and_separates_another_model() -> None:
    from selfassess.assess import assess
    from selfassess.assess.engines.interpreter import RunRecord
    from selfassess.assess.experience.loading import embedded
    from selfassess.assess.reports.compare import compare, noise_floor
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem
    from selfassess.domains.tasks import parse_task

    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    task = parse_task("fetch(robot, largegear, caddy)", problem)

    def runs(db: str, n: int, seed: int) -> list[RunRecord]:
        s = assess(problem, task.target, task.call.args, embedded(db), runs=n, seed=seed)
        return s.simulation.records("t")

    expected = runs("arena", 1000, 1)
    small, large = noise_floor(expected, 25, draws=300), noise_floor(expected, 200, draws=300)
    assert small is not None and large is not None
    # More actual runs, less noise: the floor falls (as 1/sqrt(n) for the TV).
    assert small["tv_mean"] > large["tv_mean"] > 0
    assert small["kl_mean"] > large["kl_mean"] >= 0
    assert noise_floor(expected, 25, draws=300) == small  # seeded
    assert noise_floor(expected, 600) is None  # not enough runs to split
    # A different model (the stand-in's fetch fails at pickup, the arena's rarely) is far
    # outside the noise of its own sample size.
    other = compare(expected, runs("standin", 100, 2))
    assert other["failure_location_tv"] > other["noise"]["tv_95"]
