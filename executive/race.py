"""Ranking many plans without wasting rollouts: common random numbers and racing.

**Common random numbers.** Under the strict semantics the vectorized engine keys its random
numbers by ground action and occurrence (``VectorEngine(common_random_numbers=True)``,
as rankings and races use it): rollout i of two plans that both execute
``pickup(robot, largegear)`` draws the same outcome for it. The difference of two plans is
then estimated from paired rollouts, with far less noise than from independent ones.

**Racing** (sequential elimination). Plans are simulated in rounds of ``batch`` rollouts
(round r seeded by ``(seed, r)``, the same for every plan, so the rounds stay paired). After
each round the leader is the plan with the best mean on the criterion, and a plan P is
dropped once

    mean(v_L − v_P) > z · sd(v_L − v_P) / sqrt(n)

over its n paired rollouts so far, with v the per-rollout value of the criterion (success
1/0; −duration for time; success within the deadline; R·success − c·duration for reward) and

    z = Φ⁻¹(1 − α / (2 (k − 1) R))

for k plans, at most R rounds and α = 0.05: a Bonferroni bound over every comparison at
every look, so the chance that the race ever drops a plan that is in truth the best is at
most α, however early it stops. It stops when one plan is left, or after R rounds (the
ones left are then within noise of each other at that budget, and the report says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from selfassess.assess.engines.interpreter import Mode
from selfassess.assess.engines.vector import VectorEngine
from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.assess.model.warm import keep, learned
from selfassess.domains.errors import PlanningError
from selfassess.domains.model import Problem
from selfassess.executive.rank import CRITERIA, Options, values
from selfassess.planner.candidates import Candidate
from selfassess.planner.engines import to_plan
from selfassess.planner.planfile import plan_script

ALPHA = 0.05


@dataclass
class Lane:
    """One plan in the race: its values so far and when it was dropped."""

    number: int
    candidate: Candidate
    values: list[np.ndarray] = field(default_factory=list)
    dropped_after: int | None = None  # rollouts it had when dropped
    behind: tuple[float, float] | None = None  # the paired difference then: mean, its se

    @property
    def n(self) -> int:
        return sum(len(v) for v in self.values)

    @property
    def mean(self) -> float:
        return float(np.concatenate(self.values).mean()) if self.values else float("nan")


@dataclass(frozen=True)
class Race:
    """The outcome: every lane, the winner (None if several are left), rollouts spent."""

    lanes: tuple[Lane, ...]
    winner: int | None
    rounds: int
    rollouts: int
    z: float
    batch: int


def race(problem: Problem, plans: list[Candidate], experience: Experience, *, opts: Options,
         seed: int = 0, mode: Mode = "strict", batch: int = 2000, max_rounds: int = 50,
         alpha: float = ALPHA, pooling: Pooling = DEFAULT_POOLING) -> Race:
    """Race the candidate plans on ``opts.by`` (see the module docstring)."""
    if opts.by not in CRITERIA:
        raise PlanningError(f"unknown criterion '{opts.by}'; valid: {', '.join(CRITERIA)}")
    if len(plans) < 1:
        raise PlanningError("no candidate plans to race")
    model = learned(problem.domain, experience, problem.objects, pooling)  # warm, cached
    lanes = [Lane(i, c) for i, c in enumerate(plans, start=1)]
    engines = [VectorEngine(model, plan_script(to_plan(c.steps, f"candidate {i}"), problem),
                            (), problem.init, mode, common_random_numbers=True)
               for i, c in enumerate(plans, start=1)]
    k = len(plans)
    z = float(norm.ppf(1 - alpha / (2 * max(k - 1, 1) * max_rounds)))
    alive = list(range(k))
    rounds = 0
    while len(alive) > 1 and rounds < max_rounds:
        round_seed = seed * 1_000_003 + rounds  # the same for every plan: rounds stay paired
        for i in alive:
            v = engines[i].run(batch, seed=round_seed)
            lanes[i].values.append(values(v.success, v.duration, opts))
        rounds += 1
        leader = max(alive, key=lambda i: (lanes[i].mean, -i))
        lv = np.concatenate(lanes[leader].values)
        for i in list(alive):
            if i == leader:
                continue
            diff = lv - np.concatenate(lanes[i].values)
            sd = float(diff.std(ddof=1))
            if diff.mean() > z * sd / math.sqrt(len(diff)) and (sd > 0 or diff.mean() > 0):
                lanes[i].dropped_after = lanes[i].n
                lanes[i].behind = (float(diff.mean()), sd / math.sqrt(len(diff)))
                alive.remove(i)
    total = sum(lane.n for lane in lanes)
    winner = lanes[alive[0]].number if len(alive) == 1 else None
    keep(model)
    return Race(tuple(lanes), winner, rounds, total, z, batch)
