"""Intervals, divergences and distances used by reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selfassess.assess.stats import kl_gaussian, kl_knn, total_variation, wilson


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
    n = 20000
    p = rng.normal(0.0, 1.0, n)
    q = rng.normal(1.0, 2.0, n)
    truth = math.log(2.0) + (1.0 + 1.0) / 8.0 - 0.5
    # The estimator's standard error at n = 20000 is about 0.01; 0.05 is five of them.
    assert kl_knn(p, q) == pytest.approx(truth, abs=0.05)
    assert kl_knn(p, rng.normal(0.0, 1.0, n)) == pytest.approx(0.0, abs=0.05)


def test_total_variation() -> None:
    assert total_variation({"a": 0.5, "b": 0.5}, {"a": 0.5, "b": 0.5}) == 0.0
    assert total_variation({"a": 1.0}, {"b": 1.0}) == 1.0
    assert total_variation({"a": 0.6, "b": 0.4}, {"a": 0.4, "c": 0.6}) == pytest.approx(0.6)


def test_noise_floor_shrinks_with_runs_and_separates_another_model() -> None:
    from selfassess.assess import assess
    from selfassess.assess.compare import RunRecord, compare, noise_floor
    from selfassess.assess.experience import embedded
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
