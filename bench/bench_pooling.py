"""κ's fit: the converged search (assess/model/pooling.py) beside the bounded Brent search it
replaced (scipy's minimize_scalar, xatol 1e-4 in log κ), on the same keys, in one run.

    python bench/bench_pooling.py

Three sets of keys: five keys of tens (the shipped experience's size), five of tens of
thousands and 200 of thousands (a fleet's store); for each, the median seconds of a fit
over five, both κ, and how far Brent's stopping point is from the converged root.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import betaln

from selfassess.assess.model.pooling import KAPPA_MAX, beta_binomial_kappa


def brent(s: np.ndarray, n: np.ndarray, m: np.ndarray, lo: float) -> float:
    """The previous search: bounded Brent on the log-likelihood in log κ."""
    def loglik(k: float) -> float:
        a, b = k * m, k * (1 - m)
        return float(np.sum(betaln(s + a, n - s + b) - betaln(a, b)))

    res = minimize_scalar(lambda x: -loglik(float(np.exp(x))),
                          bounds=(np.log(lo), np.log(KAPPA_MAX)), method="bounded",
                          options={"xatol": 1e-4})
    return float(np.exp(res.x))


def median_seconds(f, repeat: int = 5) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    times, value = [], 0.0
    for _ in range(repeat):
        t = time.perf_counter()
        value = f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), value


def main() -> None:
    rng = np.random.default_rng(7)
    cases = []
    n = rng.integers(10, 60, size=5)
    cases.append(("5 keys of tens", n, rng.binomial(n, rng.uniform(0.4, 0.9, size=5))))
    n = rng.integers(20_000, 60_000, size=5)
    cases.append(("5 keys of 10^4", n, rng.binomial(n, [0.6, 0.65, 0.7, 0.62, 0.68])))
    n = rng.integers(1_000, 6_000, size=200)
    cases.append(("200 keys of 10^3", n, rng.binomial(n, rng.uniform(0.5, 0.8, size=200))))
    print(f"{'keys':<18} {'converged s':>12} {'Brent s':>10} {'ratio':>7} "
          f"{'κ converged':>14} {'κ Brent':>14} {'Brent off by':>13}")
    for name, n, s in cases:
        m = np.full(len(n), s.sum() / n.sum())
        t_new, k_new = median_seconds(lambda n=n, s=s, m=m: beta_binomial_kappa(
            s.tolist(), n.tolist(), m.tolist(), 2.0))
        t_old, k_old = median_seconds(lambda n=n, s=s, m=m: brent(
            s.astype(float), n.astype(float), m, 2.0))
        print(f"{name:<18} {t_new:>12.4f} {t_old:>10.4f} {t_new / t_old:>7.2f} "
              f"{k_new:>14.6f} {k_old:>14.6f} {abs(k_old / k_new - 1):>13.2e}")


if __name__ == "__main__":
    main()
