"""Racing candidate plans: common random numbers pair the plans' rollouts, and sequential
elimination drops a plan only when it is behind by more than the Bonferroni bound allows."""

from __future__ import annotations

import numpy as np
import pytest

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.vector import VectorEngine
from selfassess.assess.experience.loading import embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.model import Problem
from selfassess.executive.race import race, values
from selfassess.executive.rank import Options
from selfassess.planner.candidates import candidates
from selfassess.planner.engines import engine_spec, prepare, to_plan
from selfassess.planner.planfile import plan_script

WITHOUT = frozenset({"load-caddy", "place-onboard", "deliver-onboard"})


@pytest.fixture(scope="module")
def plans(fetchit_problem: Problem) -> list:  # type: ignore[type-arg]
    spec = engine_spec("pyperplan")
    found = candidates(fetchit_problem, spec,
                       prepare(fetchit_problem, spec).without_actions(WITHOUT), k=6)
    return list(found.plans)


def test_common_random_numbers_pair_the_plans(plans: list,  # type: ignore[type-arg]
                                              fetchit_problem: Problem) -> None:
    model = LearnedModel(fetchit_problem.domain, embedded("default").observations,
                         fetchit_problem.objects)
    a, b = (plan_script(to_plan(plans[i].steps, f"c{i}"), fetchit_problem) for i in (0, 1))
    opts = Options("success")
    sd = {}
    for crn in (True, False):
        va = VectorEngine(model, a, (), fetchit_problem.init,
                          common_random_numbers=crn).run(20_000, seed=1)
        vb = VectorEngine(model, b, (), fetchit_problem.init,
                          common_random_numbers=crn).run(20_000, seed=1 if crn else 2)
        d = values(va.success, va.duration, opts) - values(vb.success, vb.duration, opts)
        sd[crn] = d.std(ddof=1)
    # Independent 0/1 outcomes near 0.09 give a difference sd of about 0.4; paired, the
    # plans agree on every step they share and only their few different steps remain.
    assert sd[True] < sd[False] / 2, sd
    # Still a valid estimate of each plan: its own success rate does not move.
    va = VectorEngine(model, a, (), fetchit_problem.init,
                      common_random_numbers=True).run(20_000, seed=3)
    ex = ExactEvaluator(model, "strict").evaluate(a, (), fetchit_problem.init)
    p = ex.success_probability
    assert abs(va.success.mean() - p) <= 4.5 * np.sqrt(p * (1 - p) / 20_000) + 1 / 20_000


def test_the_race_keeps_the_best_and_stops_early(plans: list,  # type: ignore[type-arg]
                                                 fetchit_problem: Problem) -> None:
    exp = embedded("default")
    model = LearnedModel(fetchit_problem.domain, exp.observations, fetchit_problem.objects)
    exact = [ExactEvaluator(model, "strict").evaluate(
        plan_script(to_plan(c.steps, f"c{i}"), fetchit_problem), (),
        fetchit_problem.init).success_probability for i, c in enumerate(plans)]
    r = race(fetchit_problem, plans, exp, opts=Options("success"), seed=0, max_rounds=100)
    best = int(np.argmax(exact)) + 1
    # A dropped plan is never the exactly best one (the race's guarantee is about 95%;
    # seeded, this one holds), and whatever is left contains it.
    left = [lane.number for lane in r.lanes if lane.dropped_after is None]
    assert best in left
    assert r.winner in (best, None)
    # Clearly worse plans went early: no lane left behind spent the whole budget.
    for lane in r.lanes:
        if lane.dropped_after is not None:
            assert exact[lane.number - 1] < exact[best - 1]
    assert r.rollouts < len(plans) * 100 * r.batch
