"""Partial pooling (selfassess.assess.model.pooling), against values derived here independently of
the code: the Beta–Binomial marginal likelihood from scipy.stats.betabinom, the
Dirichlet–multinomial from its gamma functions, DerSimonian–Laird's τ² by hand, and on
generated data with known per-station rates."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.special import gammaln
from scipy.stats import betabinom

from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import (
    KAPPA_MAX,
    beta_binomial_kappa,
    dirichlet_multinomial_lambda,
    duration_kappa,
)
from selfassess.domains import load_domain, load_problem
from selfassess.domains.model import Atom, Domain, Problem

from conftest import HERE, observe

STATIONS = os.path.join(HERE, "domains", "stations")
READY = frozenset({Atom("ready", ("bot",))})


@pytest.fixture(scope="module")
def stations() -> tuple[Domain, Problem]:
    domain = load_domain(STATIONS)
    return domain, load_problem(domain, os.path.join(STATIONS, "problem.pddl"))


def drives(domain: Domain, station: str, ok: int, stalled: int = 0, lost: int = 0,
           durations: list[float] | None = None) -> list[Observation]:
    """``ok`` successful drives to ``station`` and the failures given, one second each
    unless ``durations`` says otherwise (in that order: successes, stalls, losses)."""
    results = [(True, "stalled")] * ok + [(False, "stalled")] * stalled + \
        [(False, "lost")] * lost
    secs = durations or [1.0] * len(results)
    return [observe(domain, "drive", ("bot", station), READY, {"success": good},
                    {"success": mode}, duration=d)
            for (good, mode), d in zip(results, secs, strict=True)]


def _grid_kappa(s: list[int], n: list[int], m: list[float], lo: float) -> float:
    """The marginal-likelihood maximiser over a fine log grid, from scipy's Beta–Binomial."""
    grid = np.exp(np.linspace(np.log(lo), np.log(KAPPA_MAX), 20_001))
    ll = [sum(betabinom.logpmf(si, ni, k * mi, k * (1 - mi))
              for si, ni, mi in zip(s, n, m, strict=True)) for k in grid[::50]]
    coarse = int(np.argmax(ll)) * 50
    fine = grid[max(0, coarse - 50):coarse + 51]
    ll = [sum(betabinom.logpmf(si, ni, k * mi, k * (1 - mi))
              for si, ni, mi in zip(s, n, m, strict=True)) for k in fine]
    return float(fine[int(np.argmax(ll))])


def test_kappa_is_the_beta_binomial_maximum_likelihood() -> None:
    s, n = [0, 6, 1, 9], [10, 10, 12, 11]
    m = [sum(s) / sum(n)] * 4
    k = beta_binomial_kappa(s, n, m, 2.0)
    assert k is not None
    assert k == pytest.approx(_grid_kappa(s, n, m, 2.0), rel=0.01)


def test_kappa_at_the_ends() -> None:
    # As alike as binomial noise allows: complete pooling; one key: nothing to estimate.
    assert beta_binomial_kappa([2, 2, 2, 2], [40, 40, 40, 40], [0.05] * 4, 2.0) == \
        pytest.approx(KAPPA_MAX, rel=0.01)
    assert beta_binomial_kappa([3], [40], [0.075], 2.0) is None
    # Keys at 0 and 1: the spread is as wide as it gets, κ at its floor.
    assert beta_binomial_kappa([0, 20], [20, 20], [0.5, 0.5], 2.0) == pytest.approx(2.0, rel=0.01)


def _digamma_root(s: list[int], n: list[int], m: list[float], lo: float, hi: float) -> float:
    """The root of the Beta–Binomial score in κ, written with scipy's digamma (not the
    finite sums the code uses) and found by scipy's brentq to a relative 4 ε."""
    from scipy.optimize import brentq
    from scipy.special import digamma

    sa, na, ma = (np.asarray(v, dtype=float) for v in (s, n, m))

    def score(k: float) -> float:
        a, b = k * ma, k * (1 - ma)
        return float(np.sum(ma * (digamma(sa + a) - digamma(a))
                            + (1 - ma) * (digamma(na - sa + b) - digamma(b))
                            - (digamma(na + k) - digamma(k))))

    return float(brentq(score, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps))


# Keys of one action as they come from experience: counts of tens, parents' means apart.
KEYS = ([8, 30, 9, 45, 3], [20, 40, 15, 50, 8], [0.7, 0.72, 0.66, 0.75, 0.5])


def test_kappa_is_found_to_convergence_in_double_precision() -> None:
    """κ is the likelihood's stationary point to the last digits a double holds, not to a
    search's tolerance: within 1e-12 (relative) of an independent root of its score."""
    s, n, m = KEYS
    k = beta_binomial_kappa(s, n, m, 2.0)
    assert k is not None and 2.0 < k < KAPPA_MAX
    assert k == pytest.approx(_digamma_root(s, n, m, 2.0, KAPPA_MAX), rel=1e-12)
    assert k == pytest.approx(_grid_kappa(s, n, m, 2.0), rel=0.01)
    # Counts of a fleet's store (tens of thousands a key): the score's ψ differences beyond
    # 16 steps come from ψ's asymptotic series, and κ is as exact.
    rng = np.random.default_rng(4)
    n_big = rng.integers(20_000, 60_000, size=5)
    s_big = rng.binomial(n_big, [0.6, 0.65, 0.7, 0.62, 0.68])
    m_big = [float(s_big.sum() / n_big.sum())] * 5
    k = beta_binomial_kappa(s_big.tolist(), n_big.tolist(), m_big, 2.0)
    assert k is not None and 2.0 < k < KAPPA_MAX
    assert k == pytest.approx(_digamma_root(s_big.tolist(), n_big.tolist(), m_big, 2.0,
                                            KAPPA_MAX), rel=1e-12)


def test_the_score_s_own_log_and_digamma() -> None:
    """The score's ln(1 + r) and ψ(y + d) − ψ(y), made of correctly rounded operations
    alone, against numpy's log1p and scipy's digamma where those are accurate (away from
    the cancellation of ψ(y + d) − ψ(y) for d ≪ y)."""
    from scipy.special import digamma

    from selfassess.assess.model.pooling import _log1p, _psi_difference

    r = np.array([0.0, 1e-300, 1e-10, 0.3, 0.4999, 0.5, 1.0, 7.0, 1e3, 1e9, 1e300])
    assert _log1p(r) == pytest.approx(np.log1p(r), rel=4e-16, abs=0)
    y = np.array([16.0, 16.5, 40.0, 100.0, 3e3, 1e5])
    d = np.array([1.0, 50.0, 7.0, 1e5, 2e4, 1e9])
    assert _psi_difference(y, d) == pytest.approx(digamma(y + d) - digamma(y), rel=1e-14)


def test_a_flat_likelihood_is_no_evidence_of_spread() -> None:
    """Keys tried (or failed) once each: their likelihood is the same for every κ (λ), so
    nothing says they differ: complete pooling, not a point that rounding placed."""
    assert beta_binomial_kappa([1, 0, 1, 0], [1, 1, 1, 1], [0.5] * 4, 2.0) == KAPPA_MAX
    rows = [{"a": 1}, {"a": 1}, {"b": 1}, {"b": 1}]
    q = {"a": 0.5, "b": 0.5}
    assert dirichlet_multinomial_lambda(rows, [q] * 4, 1.0) == KAPPA_MAX  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", range(20))
def test_kappa_is_the_same_double_for_every_order_of_the_keys(seed: int) -> None:
    """Every sum κ and λ are found from is correctly rounded whatever its order, so the
    fitted value is bit for bit the same when the keys come in another order (as they do
    from another store, or a sum in another numpy build); a search stopped at a tolerance
    is not (its stopping point moves with the last bits of the likelihood)."""
    rng = np.random.default_rng(seed)
    keys = int(rng.integers(2, 9))
    n = rng.integers(1, 80, size=keys)
    rate = rng.uniform(0.05, 0.95)
    s = rng.binomial(n, np.clip(rate + rng.normal(0, 0.15, size=keys), 0.01, 0.99))
    m = np.clip(rate + rng.normal(0, 0.02, size=keys), 0.01, 0.99)
    first = beta_binomial_kappa(s.tolist(), n.tolist(), m.tolist(), 2.0)
    for _ in range(3):
        order = rng.permutation(keys)
        again = beta_binomial_kappa(s[order].tolist(), n[order].tolist(), m[order].tolist(),
                                    2.0)
        assert again == first
    modes = [{"a": int(x), "b": int(y)} for x, y in zip(s, n - s, strict=True)]
    q = {"a": float(rate), "b": float(1 - rate)}
    lam = dirichlet_multinomial_lambda(modes, [q] * keys, 1.0)  # type: ignore[arg-type]
    assert dirichlet_multinomial_lambda(modes[::-1], [q] * keys, 1.0) == lam  # type: ignore[arg-type]
    groups = [rng.normal(5.0 + i, 1.0, size=int(c) + 1).tolist() for i, c in enumerate(n % 7)]
    assert duration_kappa(groups[::-1]) == duration_kappa(groups)
    assert duration_kappa([g[::-1] for g in groups]) == duration_kappa(groups)


def test_dirichlet_multinomial_lambda_is_its_maximum_likelihood() -> None:
    counts = [{"a": 5, "b": 0}, {"a": 0, "b": 4}, {"a": 3, "b": 3}]
    q = {"a": 8 / 15, "b": 7 / 15}

    def ll(lam: float) -> float:
        return sum(float(gammaln(lam) - gammaln(sum(c.values()) + lam)
                         + sum(gammaln(c[k] + lam * q[k]) - gammaln(lam * q[k]) for k in q))
                   for c in counts)

    grid = np.exp(np.linspace(0.0, np.log(KAPPA_MAX), 200_001))
    best = float(grid[int(np.argmax([ll(x) for x in grid[::20]])) * 20])
    lam = dirichlet_multinomial_lambda(counts, [q, q, q], 1.0)  # type: ignore[arg-type]
    assert lam is not None and lam == pytest.approx(best, rel=0.02)
    assert dirichlet_multinomial_lambda([{"a": 3}], [{"a": 1.0}], 1.0) is None


def test_duration_kappa_by_dersimonian_laird() -> None:
    a, b, c = [1.0, 2.0, 3.0], [5.0, 6.0, 7.0, 8.0], [2.0, 2.5]
    groups = [a, b, c]
    # By hand: pooled within variance, the weighted mean, Q, τ², κ = σ²/τ².
    ss = sum(sum((x - np.mean(g)) ** 2 for x in g) for g in groups)
    sigma2 = ss / (2 + 3 + 1)
    w = np.array([3, 4, 2]) / sigma2
    y = np.array([2.0, 6.5, 2.25])
    ybar = (w * y).sum() / w.sum()
    q = (w * (y - ybar) ** 2).sum()
    tau2 = (q - 2) / (w.sum() - (w ** 2).sum() / w.sum())
    assert duration_kappa(groups) == pytest.approx(sigma2 / tau2)
    assert duration_kappa([[1.0, 2.0], [1.0, 2.0]]) == KAPPA_MAX  # means alike: τ² = 0
    assert duration_kappa([[1.0, 2.0], [3.0]]) is None  # one key with a variance


def test_a_ground_estimate_shrinks_toward_its_type(stations: tuple[Domain, Problem]) -> None:
    domain, problem = stations
    obs = drives(domain, "s1", 10) + drives(domain, "s2", 8, stalled=2) + \
        drives(domain, "s3", 5, stalled=5)
    drive = domain.actions["drive"]
    pooled = LearnedModel(domain, obs, problem.objects)
    plain = LearnedModel(domain, obs, problem.objects, pooling="none")
    # The type's rate: one type, so the action's: (23 + 1) / (30 + 2).
    m = 24 / 32
    kappa = _grid_kappa([10, 8, 5], [10, 10, 10], [m] * 3, 2.0)
    for station, k in (("s1", 10), ("s2", 8), ("s3", 5)):
        got = pooled.model(drive, ("bot", station), READY).success_probability
        assert got == pytest.approx((k + kappa * m) / (10 + kappa), rel=2e-3)
        assert plain.model(drive, ("bot", station), READY).success_probability == \
            pytest.approx((k + 1) / 12)
    borrowed = pooled.model(drive, ("bot", "s1"), READY).borrowed
    assert borrowed[0].what == "success of group 'success'"
    assert borrowed[0].parent == "typed drive on robot, station"
    assert borrowed[0].weight == pytest.approx(kappa / (10 + kappa), rel=2e-3)
    # A station never driven to takes the type's estimate, as a back-off.
    new = pooled.model(drive, ("bot", "s7"), READY)
    assert new.level == "typed" and new.success_probability == pytest.approx(m, rel=1e-6)


def test_an_only_key_is_its_own_estimate(stations: tuple[Domain, Problem]) -> None:
    # One station driven to, one dock: nothing to borrow from; pooled equals unpooled.
    domain, problem = stations
    obs = drives(domain, "s1", 7, stalled=2, lost=1)
    for m in (LearnedModel(domain, obs, problem.objects),
              LearnedModel(domain, obs, problem.objects, pooling="none")):
        got = m.model(domain.actions["drive"], ("bot", "s1"), READY)
        assert got.success_probability == pytest.approx(8 / 12)
        assert dict((b.modes[0], b.prob) for b in got.branches if not b.groups_ok[0]) == \
            pytest.approx({"stalled": 4 / 12 * 2 / 3, "lost": 4 / 12 * 1 / 3})


def test_failure_modes_shrink_toward_the_type(stations: tuple[Domain, Problem]) -> None:
    domain, problem = stations
    obs = drives(domain, "s1", 5, stalled=5) + drives(domain, "s2", 5, lost=4) + \
        drives(domain, "s3", 4, stalled=3, lost=3) + drives(domain, "s4", 9)
    m = LearnedModel(domain, obs, problem.objects)
    q = {"stalled": 8 / 15, "lost": 7 / 15}  # the type's = the action's frequencies
    lam = dirichlet_multinomial_lambda(
        [{"stalled": 5}, {"lost": 4}, {"stalled": 3, "lost": 3}], [q, q, q], 1.0)
    assert lam is not None
    s1 = m.model(domain.actions["drive"], ("bot", "s1"), READY)
    fail = 1 - s1.group_p[0]
    got = {b.modes[0]: b.prob / fail for b in s1.branches if not b.groups_ok[0]}
    assert got == pytest.approx({"stalled": (5 + lam * q["stalled"]) / (5 + lam),
                                 "lost": lam * q["lost"] / (5 + lam)})
    # A station that never failed takes the type's frequencies (not uniform).
    s4 = m.model(domain.actions["drive"], ("bot", "s4"), READY)
    fail4 = 1 - s4.group_p[0]
    got4 = {b.modes[0]: b.prob / fail4 for b in s4.branches if not b.groups_ok[0]}
    assert got4["lost"] == pytest.approx(q["lost"])


def test_durations_mix_own_and_parent(stations: tuple[Domain, Problem]) -> None:
    domain, problem = stations
    a, b, c = [1.0, 2.0, 3.0], [5.0, 6.0, 7.0, 8.0], [2.0, 2.5]
    obs = drives(domain, "s1", 3, durations=a) + drives(domain, "s2", 4, durations=b) + \
        drives(domain, "s3", 2, durations=c)
    m = LearnedModel(domain, obs, problem.objects)
    kd = duration_kappa([a, b, c])
    assert kd is not None
    parent = float(np.mean(a + b + c))  # the type's durations: every drive, equally
    for station, own in (("s1", a), ("s2", b), ("s3", c)):
        d = m.model(domain.actions["drive"], ("bot", station), READY).durations["success"]
        w = len(own) / (len(own) + kd)
        assert d.mean == pytest.approx(w * np.mean(own) + (1 - w) * parent)
        assert d.weights is not None and d.weights.sum() == pytest.approx(1.0)
        # Drawn as weighted: the mean of many draws within 4 standard errors.
        rng = np.random.default_rng(3)
        draws = np.array([d.draw(rng) for _ in range(4000)])
        assert abs(draws.mean() - d.mean) < 4 * d.std / np.sqrt(len(draws))


def _mse(estimates: np.ndarray, truth: np.ndarray) -> float:
    return float(((estimates - truth) ** 2).mean())


@pytest.mark.parametrize("spread", ["alike", "different"])
def test_pooling_is_closer_to_known_rates_at_small_n(stations: tuple[Domain, Problem],
                                                     spread: str) -> None:
    """Eight stations with known rates, 12 drives each, 150 seeded replications: the pooled
    estimates' squared error against the truth is below the unpooled one's, beyond the
    paired difference's noise (3 standard errors of R = 150 paired replications). Where the
    stations differ widely, shrinking toward their mean costs a little (measured here: 6%
    more squared error than the unpooled Beta(1, 1), which shrinks toward 0.5 as strongly):
    no more than 10% beyond that noise."""
    domain, problem = stations
    drive = domain.actions["drive"]
    names = [f"s{i}" for i in range(1, 9)]
    truth = np.full(8, 0.9) if spread == "alike" else \
        np.array([0.95, 0.3, 0.9, 0.4, 0.99, 0.5, 0.85, 0.2])
    rng = np.random.default_rng(20261216)
    diffs, plain = [], []
    for _ in range(150):
        obs: list[Observation] = []
        for name, p in zip(names, truth, strict=True):
            ok = int(rng.binomial(12, p))
            obs += drives(domain, name, ok, stalled=12 - ok)
        est = {pool: np.array([LearnedModel(domain, obs, problem.objects, pooling=pool)
                               .model(drive, ("bot", s), READY).success_probability
                               for s in names]) for pool in ("partial", "none")}
        diffs.append(_mse(est["none"], truth) - _mse(est["partial"], truth))
        plain.append(_mse(est["none"], truth))
    d = np.array(diffs)
    se = d.std(ddof=1) / np.sqrt(len(d))
    if spread == "alike":
        assert d.mean() > 3 * se
    else:
        assert d.mean() > -0.1 * float(np.mean(plain)) - 3 * se


def test_an_only_key_takes_its_types_pooled_estimate(fetchit: Domain,
                                                     fetchit_problem: Problem) -> None:
    """One part of each type picked up: each ground key is its type's only key, so it takes
    the type's estimate, and the types shrink toward the action's (pickup's declared prior,
    0.8 worth 2 observations, at the top)."""
    counts = {"screw1": 10, "largegear": 5, "gearboxtop": 8}  # successes of 10 each
    obs: list[Observation] = []
    for part, ok in counts.items():
        held = frozenset({Atom("grasping", ("robot", part))})
        obs += [observe(fetchit, "pickup", ("robot", part), held, {"success": i < ok})
                for i in range(10)]
    model = LearnedModel(fetchit, obs, fetchit_problem.objects)
    m = (23 + 1.6) / (30 + 2)  # the action's rate under the prior's pseudo-counts
    kappa = _grid_kappa(list(counts.values()), [10, 10, 10], [m] * 3, 2.0)
    for part, ok in counts.items():
        held = frozenset({Atom("grasping", ("robot", part))})
        got = model.model(fetchit.actions["pickup"], ("robot", part), held)
        assert got.level == "ground"
        assert got.success_probability == pytest.approx((ok + kappa * m) / (10 + kappa),
                                                        rel=2e-3)
        if part != "gearboxtop":  # the two far from the action's rate: visibly moved
            assert got.success_probability != pytest.approx((ok + 1.6) / 12, rel=0.02)


def test_weighted_duration_draws_are_the_searched_ones() -> None:
    """Durations.sample gives samples[pick(u)] to the value, whether it searches each u
    (a few draws) or, once asked for as many draws as it has buckets, looks most of them up
    in its table; u at the cumulative weights themselves included."""
    from selfassess.assess.model.durations import Durations

    rng = np.random.default_rng(5)
    samples = rng.gamma(2.0, 3.0, size=300)
    weights = rng.random(300)
    weights /= weights.sum()
    d = Durations(samples, float(samples.mean()), float(samples.std()), weights)
    buckets = d._bucket_count
    u = rng.random(5000)
    assert np.array_equal(d.sample(u), samples[d.pick(u)])
    assert "_buckets" not in d.__dict__  # 5,000 draws asked of 9,600 buckets: searched
    edges = np.concatenate([d.cumulative[:-1], np.nextafter(d.cumulative[:-1], 0),
                            rng.random(buckets)])
    assert np.array_equal(d.sample(edges), samples[d.pick(edges)])
    assert "_buckets" in d.__dict__  # now looked up in the table
    u = rng.random(20000)
    assert np.array_equal(d.sample(u), samples[d.pick(u)])
    # Weights far below a bucket's width, so that some buckets hold several cumulative
    # weights (searched) beside those holding one (settled by a comparison); u at the
    # buckets' own edges too.
    weights = rng.random(300) ** 12
    weights /= weights.sum()
    d = Durations(samples, float(samples.mean()), float(samples.std()), weights)
    k = d._bucket_count
    edges = np.concatenate([d.cumulative[:-1], np.nextafter(d.cumulative[:-1], 0),
                            np.arange(k) / k, np.nextafter(np.arange(1, k + 1) / k, 0),
                            rng.random(k)])
    assert np.array_equal(d.sample(edges), samples[d.pick(edges)])
    _, first, _ = d._buckets
    assert (first == -1).any() and (first >= 0).any()  # both ways of settling were taken
