"""How much to trust an estimate learned from a few tries: intervals from the experience.

The Monte-Carlo interval of an assessment says how precisely the runs estimate the success
probability *of the learned model*. It says nothing about how well 25 observations pin the
model down. This module answers that: it draws the model's parameters from their
posteriors given the experience (:class:`~selfassess.assess.model.posterior.PosteriorModel`:
Beta for success groups, Dirichlet for failure modes, bootstrap resamples of durations),
simulates the task under each draw with the vectorized engine, and reports the spread of
the success probability (and of the expected duration) across draws.

Each draw's success probability is itself estimated from ``runs`` rollouts, so the interval
also holds that Monte-Carlo noise (a standard deviation of at most 0.5/sqrt(runs), 0.016 at
the default 1,000): it errs on the wide side.

It also says which estimate the spread rests on most: the ground action whose drawn success
probability explains the most of the variance of the task's (the largest squared
correlation across draws), with the number of observations it was learned from.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfassess.assess.engines.interpreter import Mode, Target
from selfassess.assess.engines.vector import VectorEngine
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.posterior import PosteriorModel
from selfassess.domains.model import Atom

DRAWS = 100
RUNS_PER_DRAW = 1000


@dataclass(frozen=True)
class Basis:
    """The estimate an interval rests on most."""

    call: str
    pre: str
    level: str
    observations: int
    r2: float

    def __str__(self) -> str:
        what = f"{self.call}" + (f" [{self.pre}]" if self.pre != "Π" else "")
        if self.level == "prior":
            return f"no observations of {what} (its prior)"
        kind = "" if self.level == "ground" else f" ({self.level}: of the same types)"
        return f"{self.observations} observations of {what}{kind}"


@dataclass(frozen=True)
class Posterior:
    """The success probability and expected duration across posterior draws."""

    draws: int
    runs_per_draw: int
    seed: int
    success_mean: float
    success_interval: tuple[float, float]
    duration_mean: float
    duration_interval: tuple[float, float]
    basis: Basis | None

    def to_json(self) -> dict[str, Any]:
        """JSON form (docs/reference/json.md)."""
        return {"draws": self.draws, "runs_per_draw": self.runs_per_draw, "seed": self.seed,
                "success_mean": self.success_mean,
                "success_interval": list(self.success_interval),
                "duration_mean": self.duration_mean,
                "duration_interval": list(self.duration_interval),
                "basis": None if self.basis is None else {
                    "call": self.basis.call, "pre": self.basis.pre,
                    "level": self.basis.level, "observations": self.basis.observations,
                    "r2": self.basis.r2, "text": str(self.basis)}}

    def sentence(self, point: float) -> str:
        """``0.60, 95% between 0.42 and 0.76 given 25 observations of pickup(...)``."""
        lo, hi = self.success_interval
        given = f" given {self.basis}" if self.basis is not None else ""
        return f"{point:.2f}, 95% between {lo:.2f} and {hi:.2f}{given}"


def posterior(model: LearnedModel, target: Target, args: tuple[str, ...],
              init: frozenset[Atom], *, mode: Mode = "strict", draws: int = DRAWS,
              runs: int = RUNS_PER_DRAW, seed: int = 0) -> Posterior:
    """The spread of the task's success probability and expected duration over ``draws``
    draws of the model's parameters, each simulated ``runs`` times. Seeded."""
    if draws < 2 or runs < 1:
        raise ValueError("posterior intervals need at least 2 draws of at least 1 run")
    ps = np.empty(draws)
    ds = np.empty(draws)
    per_key: dict[tuple[str, tuple[str, ...], frozenset[int]], list[float]] = defaultdict(list)
    info: dict[tuple[str, tuple[str, ...], frozenset[int]], tuple[str, str, str, int]] = {}
    engine = VectorEngine(model, target, args, init, mode)
    for k in range(draws):
        pm = PosteriorModel(model, np.random.default_rng([seed, 1, k]))
        engine.use_model(pm)
        v = engine.run(runs, seed=seed * 7919 + k)
        ps[k] = v.success.mean()
        ds[k] = v.duration.mean()
        for key, am in pm.drawn().items():
            per_key[key].append(am.success_probability)
            info[key] = (am.call, am.pre, am.level, am.n)
    basis = None
    best = -1.0
    for key, values in per_key.items():
        if len(values) != draws or np.std(values) == 0 or np.std(ps) == 0:
            continue  # not reached in every draw, or nothing to explain
        r2 = float(np.corrcoef(values, ps)[0, 1] ** 2)
        if r2 > best:
            best = r2
            call, pre, level, n = info[key]
            basis = Basis(call, pre, level, n, r2)
    lo, hi = np.quantile(ps, [0.025, 0.975])
    dlo, dhi = np.quantile(ds, [0.025, 0.975])
    return Posterior(draws, runs, seed, float(ps.mean()), (float(lo), float(hi)),
                     float(ds.mean()), (float(dlo), float(dhi)), basis)
