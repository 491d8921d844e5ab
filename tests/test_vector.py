"""The vectorized engine has the reference interpreter's semantics: both agree with the exact
evaluator, and with each other, in both semantics, on FetchIt! (the arena-trained default
and the stand-in's training) and on the shuttle domain.

Bounds are 4.5 standard errors at the sample sizes used (a false alarm about once in 150,000
comparisons), plus one run of slack for rounding; all runs are seeded.
"""

from __future__ import annotations

import math
import tracemalloc
from collections import Counter

import numpy as np
import pytest

from selfassess.assess import assess
from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.interpreter import location
from selfassess.assess.engines.simulate import simulate
from selfassess.assess.engines.vector import CHUNK, MATRIX_CHUNK, VectorEngine, VectorRuns
from selfassess.assess.experience.loading import Experience, embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import parse_task

from conftest import shuttle_experience

K = 4.5
FETCHIT_TASKS = ["fetch(robot, largegear, caddy)", "fetch-retry(robot, screw1, caddy)",
                 "assemble(robot, caddy)", "assemble-onboard(robot, caddy)"]
SHUTTLE_TASKS = ["shuttle(bot, caddy, assembly)", "shuttle-retry(bot, caddy, assembly)",
                 "retry-pick(bot, caddy)", "look-twice(bot, caddy)"]


def bound(q: float, n: int) -> float:
    return K * math.sqrt(q * (1 - q) / n) + 1 / n


def against_exact(model: LearnedModel, problem: Problem, task: str, mode: str,
                  runs: int, *, grouped: bool = True) -> None:
    t = parse_task(task, problem)
    v = VectorEngine(model, t.target, t.call.args, problem.init, mode,  # type: ignore[arg-type]
                     grouped=grouped).run(runs, seed=3)
    ex = ExactEvaluator(model, mode).evaluate(t.target, t.call.args, problem.init)  # type: ignore[arg-type]
    n = len(v)
    p = ex.success_probability
    assert abs(v.success.mean() - p) <= bound(p, n), (v.success.mean(), p)
    assert abs(v.duration.mean() - ex.expected_duration) <= \
        K * v.duration.std() / math.sqrt(n) + 1e-9
    for ids, exact in ((v.stop, ex.failure_locations), (v.root, ex.root_causes)):
        counts = Counter(location(v.paths[i]) for i in ids[~v.success].tolist())
        for loc in set(counts) | set(exact):
            q = exact.get(loc, 0.0)
            assert abs(counts.get(loc, 0) / n - q) <= bound(q, n), (loc, counts.get(loc), q)


@pytest.fixture(scope="module")
def arena_model(fetchit: Domain, fetchit_problem: Problem) -> LearnedModel:
    return LearnedModel(fetchit, embedded("default").observations, fetchit_problem.objects)


@pytest.fixture(scope="module")
def standin_model(fetchit: Domain, fetchit_problem: Problem,
                  standin_experience: Experience) -> LearnedModel:
    return LearnedModel(fetchit, standin_experience.observations, fetchit_problem.objects)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", FETCHIT_TASKS[:3])
def test_fetchit_arena_model_against_exact(arena_model: LearnedModel,
                                           fetchit_problem: Problem, task: str,
                                           mode: str) -> None:
    against_exact(arena_model, fetchit_problem, task, mode, 40_000)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", FETCHIT_TASKS)
def test_fetchit_standin_model_against_exact(standin_model: LearnedModel,
                                             fetchit_problem: Problem, task: str,
                                             mode: str) -> None:
    against_exact(standin_model, fetchit_problem, task, mode, 40_000)


@pytest.mark.parametrize("grouped", [True, False])
@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", SHUTTLE_TASKS)
def test_shuttle_against_exact(shuttle: Domain, shuttle_problem: Problem, task: str,
                               mode: str, grouped: bool) -> None:
    """Both layouts: the retry loop's attempts (``#2``) and step bound, the recursion's
    depth bound, the same call twice."""
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    against_exact(model, shuttle_problem, task, mode, 40_000, grouped=grouped)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", ["fetch-retry(robot, screw1, caddy)", "assemble(robot, caddy)"])
def test_fetchit_per_rollout_layout_against_exact(standin_model: LearnedModel,
                                                  fetchit_problem: Problem, task: str,
                                                  mode: str) -> None:
    """The per-rollout matrix on a GOTO loop with attempts and on nested scripts that stop
    inside."""
    against_exact(standin_model, fetchit_problem, task, mode, 40_000, grouped=False)


@pytest.mark.parametrize("mode", ["strict", "monitor"])
def test_agrees_with_the_reference_interpreter(standin_model: LearnedModel,
                                               fetchit_problem: Problem, mode: str) -> None:
    """Two independent samples, one from each engine: every outcome's frequency within
    the bound of their difference."""
    t = parse_task("assemble(robot, caddy)", fetchit_problem)
    nr, nv = 3000, 60_000
    ref = simulate(standin_model, t.target, t.call.args, fetchit_problem.init, runs=nr,
                   seed=8, mode=mode)  # type: ignore[arg-type]
    v = VectorEngine(standin_model, t.target, t.call.args, fetchit_problem.init,
                     mode).run(nv, seed=9)  # type: ignore[arg-type]
    ref_out = Counter(location(r.stop) if not r.success else "success" for r in ref.runs)
    vec_out = Counter(location(v.paths[s]) if not ok else "success"
                      for ok, s in zip(v.success.tolist(), v.stop.tolist(), strict=True))
    for key in set(ref_out) | set(vec_out):
        a, b = ref_out.get(key, 0) / nr, vec_out.get(key, 0) / nv
        q = (ref_out.get(key, 0) + vec_out.get(key, 0)) / (nr + nv)
        se = math.sqrt(max(q * (1 - q), 1 / (nr + nv)) * (1 / nr + 1 / nv))
        assert abs(a - b) <= K * se + 1 / nr, (key, a, b)
    rd = np.array([r.duration for r in ref.runs])
    se = math.sqrt(rd.var() / nr + v.duration.var() / nv)
    assert abs(rd.mean() - v.duration.mean()) <= K * se


def test_the_report_is_the_same_shape_from_either_engine(fetchit_problem: Problem) -> None:
    t = parse_task("fetch(robot, largegear, caddy)", fetchit_problem)
    exp = embedded("default")
    a = assess(fetchit_problem, t.target, t.call.args, exp, runs=4000, seed=1).assessment
    b = assess(fetchit_problem, t.target, t.call.args, exp, runs=4000, seed=1,
               engine="reference").assessment
    assert a.engine == "vector" and b.engine == "reference"
    assert a.to_json().keys() == b.to_json().keys()
    assert a.most_likely_failure is not None and b.most_likely_failure is not None
    assert a.most_likely_failure.path == b.most_likely_failure.path
    # The two most likely failure locations (carry 0.07, goTo 0.02 under the shipped
    # training); the third and fourth (place and grasp, about 0.009 each) are within the
    # noise of 4,000 runs of each other.
    assert {loc.path for loc in a.failure_locations[:2]} == \
        {loc.path for loc in b.failure_locations[:2]}
    # Two independent 4000-run estimates: K standard errors of their difference, at the
    # proportion they estimate together.
    p = (a.success_probability + b.success_probability) / 2
    assert abs(a.success_probability - b.success_probability) <= \
        K * math.sqrt(2 * max(p * (1 - p), 1 / 4000) / 4000)


def test_same_seed_same_numbers_and_chunks_independent(arena_model: LearnedModel,
                                                       fetchit_problem: Problem) -> None:
    t = parse_task("assemble(robot, caddy)", fetchit_problem)
    for mode, grouped in (("strict", True), ("monitor", True), ("monitor", False)):
        e = VectorEngine(arena_model, t.target, t.call.args, fetchit_problem.init,
                         mode,  # type: ignore[arg-type]
                         grouped=grouped)
        size = e.chunk
        assert size == (CHUNK if grouped else MATRIX_CHUNK)
        a = e.run(size + 100, seed=4)
        b = VectorEngine(arena_model, t.target, t.call.args, fetchit_problem.init,
                         mode, grouped=grouped).run(size + 100, seed=4)  # type: ignore[arg-type]
        assert np.array_equal(a.duration, b.duration) and np.array_equal(a.stop, b.stop)
        # The first chunk does not depend on how many runs come after it.
        c = e.run(size, seed=4)
        assert np.array_equal(a.duration[:size], c.duration)
        assert e.run(1000, seed=5).duration.tolist() != c.duration[:1000].tolist()


def test_a_million_rollouts_of_assemble_stay_within_500_mb(arena_model: LearnedModel,
                                                           fetchit_problem: Problem) -> None:
    t = parse_task("assemble(robot, caddy)", fetchit_problem)
    for mode, runs in (("strict", 1_000_000), ("monitor", 1_000_000)):
        tracemalloc.start()
        v = VectorEngine(arena_model, t.target, t.call.args, fetchit_problem.init,
                         mode).run(runs, seed=0)  # type: ignore[arg-type]
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert len(v) == runs
        assert peak < 500 * 2**20, (mode, peak / 2**20)


def test_grouped_strict_runs_consume_the_per_rollout_engines_random_numbers(
        arena_model: LearnedModel, standin_model: LearnedModel,
        fetchit_problem: Problem) -> None:
    """Under the strict semantics the grouped engine draws the same random numbers in the
    same order as the per-rollout engine. It hands them to the rollouts in another order
    (it moves the last live rollout into a failed one's place), so the two give the same
    counts of every outcome, the same failure states and the same total time: identical
    up to which rollout is which."""
    for model in (arena_model, standin_model):
        for task in FETCHIT_TASKS:
            t = parse_task(task, fetchit_problem)
            ea = VectorEngine(model, t.target, t.call.args, fetchit_problem.init, "strict")
            eb = VectorEngine(model, t.target, t.call.args, fetchit_problem.init, "strict",
                              grouped=False)
            a, b = ea.run(5000, seed=12), eb.run(5000, seed=12)
            assert ea.draws == eb.draws, task
            assert a.success.sum() == b.success.sum(), task

            def outcomes(v: VectorRuns) -> Counter[tuple[str, str, str]]:
                return Counter((location(v.paths[s]), location(v.paths[r]), v.reasons[why])
                               for s, r, why in zip(v.stop[~v.success].tolist(),
                                                    v.root[~v.success].tolist(),
                                                    v.reason[~v.success].tolist(),
                                                    strict=True))

            assert outcomes(a) == outcomes(b), task
            assert a.failure_states == b.failure_states, task
            assert a.duration.sum() == pytest.approx(b.duration.sum(), rel=1e-12), task


@pytest.mark.parametrize("task", FETCHIT_TASKS)
def test_grouped_monitor_runs_agree_with_the_per_rollout_engine(
        arena_model: LearnedModel, fetchit_problem: Problem, task: str) -> None:
    """Two implementations of the monitor semantics, as two samples of 40,000: success, mean
    duration and every root cause within 4.5 standard errors of the difference."""
    t = parse_task(task, fetchit_problem)
    runs = 40_000
    a = VectorEngine(arena_model, t.target, t.call.args, fetchit_problem.init,
                     "monitor").run(runs, seed=5)
    b = VectorEngine(arena_model, t.target, t.call.args, fetchit_problem.init, "monitor",
                     grouped=False).run(runs, seed=6)
    q = (a.success.mean() + b.success.mean()) / 2
    assert abs(a.success.mean() - b.success.mean()) <= \
        K * math.sqrt(2 * q * (1 - q) / runs) + 2 / runs
    assert abs(a.duration.mean() - b.duration.mean()) <= \
        K * math.sqrt((a.duration.var() + b.duration.var()) / runs)
    ca = Counter(location(a.paths[i]) for i in a.root[~a.success].tolist())
    cb = Counter(location(b.paths[i]) for i in b.root[~b.success].tolist())
    for loc in set(ca) | set(cb):
        q = (ca[loc] + cb[loc]) / (2 * runs)
        assert abs(ca[loc] - cb[loc]) / runs <= K * math.sqrt(2 * q * (1 - q) / runs) + \
            2 / runs, loc
