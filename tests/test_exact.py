"""Monte-Carlo estimates agree with the exact evaluator, in both semantics, on FetchIt! and on
the shuttle domain. Bounds are 4.5 standard errors of the estimate at the sample size used
(a false alarm about once in 150,000 comparisons), plus one run of slack for rounding."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.interpreter import location
from selfassess.assess.engines.simulate import simulate
from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import parse_task

from conftest import shuttle_experience

K = 4.5


def check(model: LearnedModel, problem: Problem, task: str, mode: str, runs: int,
          seed: int) -> None:
    t = parse_task(task, problem)
    sim = simulate(model, t.target, t.call.args, problem.init, runs=runs, seed=seed,
                   mode=mode)  # type: ignore[arg-type]
    ex = ExactEvaluator(model, mode).evaluate(t.target, t.call.args, problem.init)  # type: ignore[arg-type]
    n = len(sim.runs)
    p = ex.success_probability
    p_hat = sum(r.success for r in sim.runs) / n
    assert abs(p_hat - p) <= K * math.sqrt(p * (1 - p) / n) + 1 / n, (p_hat, p)
    d = np.array([r.duration for r in sim.runs])
    assert abs(d.mean() - ex.expected_duration) <= K * d.std() / math.sqrt(n) + 1e-9
    failed = [r for r in sim.runs if not r.success]
    close(Counter(location(r.stop) for r in failed), ex.failure_locations, n)
    close(Counter(location(r.root) for r in failed), ex.root_causes, n)


def close(counts: Counter[str], exact: dict[str, float], n: int) -> None:
    """Every location's estimated probability is within the bound of the exact one."""
    for loc in set(counts) | set(exact):
        q = exact.get(loc, 0.0)
        q_hat = counts.get(loc, 0) / n
        assert abs(q_hat - q) <= K * math.sqrt(q * (1 - q) / n) + 1 / n, (loc, q_hat, q)


@pytest.fixture(scope="module")
def fetchit_model(fetchit: Domain, fetchit_problem: Problem,
                  standin_experience: Experience) -> LearnedModel:
    return LearnedModel(fetchit, standin_experience.observations, fetchit_problem.objects)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task,runs", [("fetch(robot, largegear, caddy)", 4000),
                                       ("fetch-retry(robot, screw1, caddy)", 3000),
                                       ("assemble(robot, caddy)", 2000)])
def test_fetchit(fetchit_model: LearnedModel, fetchit_problem: Problem, task: str, runs: int,
                 mode: str) -> None:
    check(fetchit_model, fetchit_problem, task, mode, runs, seed=11)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", ["shuttle(bot, caddy, assembly)",
                                  "shuttle-retry(bot, caddy, assembly)",
                                  "retry-pick(bot, caddy)", "look-twice(bot, caddy)"])
def test_shuttle(shuttle: Domain, shuttle_problem: Problem, task: str, mode: str) -> None:
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    check(model, shuttle_problem, task, mode, 4000, seed=5)


def test_exact_shuttle_by_hand(shuttle: Domain, shuttle_problem: Problem) -> None:
    """The strict success probability is the product of the learned posterior means."""
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    t = parse_task("shuttle(bot, caddy, assembly)", shuttle_problem)
    ex = ExactEvaluator(model, "strict").evaluate(t.target, t.call.args, shuttle_problem.init)
    grip, arm, move, put = 8 / 12, 9 / 12, 8 / 10, 6 / 8
    assert ex.success_probability == pytest.approx(grip * arm * move * put)
    # Under monitor, a missing arm-up is harmless: only grip, move and put-down count.
    exm = ExactEvaluator(model, "monitor").evaluate(t.target, t.call.args, shuttle_problem.init)
    assert exm.success_probability == pytest.approx(grip * move * put)
    assert exm.root_causes["shuttle(bot, caddy, assembly) / 1:pick-up(bot, caddy)"] == \
        pytest.approx(1 - grip)
