"""Rollouts per second of the reference interpreter on FetchIt!, beside a floor.

    python bench/bench_interpreter.py [--runs N] [--repeat R]

For each task and semantics it prints the interpreter's rollouts per second and, measured in
the same run, the *floor*: a Python loop that only makes the same random draws one rollout
consumes (one uniform for the outcome and one index for the duration per primitive executed).
The ratio is what the interpreter costs above drawing its random numbers; compare ratios
between runs, not absolute times (these machines are noisy). The exact evaluator's time for
one evaluation is printed too.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.simulate import simulate
from selfassess.assess.experience.loading import embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.tasks import parse_task

TASKS = ("fetch(robot, largegear, caddy)", "assemble(robot, caddy)")


def _count(node) -> int:  # type: ignore[no-untyped-def]
    return 1 if not node.children and node.outcome else sum(_count(c) for c in node.children)


def floor(draws: int, rng: np.random.Generator) -> float:
    """Seconds for the bare random draws of ``draws`` primitive executions."""
    t0 = time.perf_counter()
    for _ in range(draws):
        rng.random()
        rng.integers(25)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    model = LearnedModel(domain, embedded("standin").observations, problem.objects)
    print(f"{'task':<34} {'mode':<8} {'rollouts/s':>11} {'floor/s':>11} {'ratio':>7} "
          f"{'exact (ms)':>10}")
    for text in TASKS:
        task = parse_task(text, problem)
        for mode in ("strict", "monitor"):
            best = best_floor = float("inf")
            for r in range(args.repeat):
                t0 = time.perf_counter()
                sim = simulate(model, task.target, task.call.args, problem.init,
                               runs=args.runs, seed=r, mode=mode)  # type: ignore[arg-type]
                best = min(best, time.perf_counter() - t0)
                draws = sum(_count(run.trace) for run in sim.runs)
                best_floor = min(best_floor, floor(draws, np.random.default_rng(r)))
            t0 = time.perf_counter()
            ExactEvaluator(model, mode).evaluate(task.target, task.call.args,  # type: ignore[arg-type]
                                                 problem.init)
            exact_ms = (time.perf_counter() - t0) * 1000
            print(f"{text:<34} {mode:<8} {args.runs / best:>11.0f} "
                  f"{args.runs / best_floor:>11.0f} {best / best_floor:>7.1f} {exact_ms:>10.1f}")


if __name__ == "__main__":
    main()
