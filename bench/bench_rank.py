"""Ranking 20 candidate plans: racing with common random numbers against a fixed equal split.

    python bench/bench_rank.py [-k 20] [--by success]

Finds k candidate plans for the FetchIt! assemble goal (pyperplan, without the actions the
arena cannot execute), assesses each exactly (the exact evaluator: the truth of the learned
model, to check the winners against), then prints, side by side in one run:

- racing (executive/race.py): rollouts spent until one plan is left, and whether it is the
  exactly best;
- a fixed equal split: the rollouts per plan, chosen in advance, at which one look with the
  same paired test separates the exactly best from every other at the expected outcome
  ((z · sd / Δ)² for the closest plan, Δ exact), in all;
- what common random numbers buy: the standard deviation of the paired difference of the
  two best plans with keyed random numbers against independent streams, 20,000 rollouts.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.stats import norm

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.vector import VectorEngine
from selfassess.assess.experience.loading import embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.executive.race import race, values
from selfassess.executive.rank import Options
from selfassess.planner.candidates import candidates
from selfassess.planner.engines import engine_spec, prepare, to_plan
from selfassess.planner.planfile import plan_script

WITHOUT = frozenset({"load-caddy", "place-onboard", "deliver-onboard"})


def _outcomes(v):  # type: ignore[no-untyped-def]
    return v.success, v.duration


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-k", type=int, default=20)
    ap.add_argument("--by", default="success")
    ap.add_argument("--rounds", type=int, default=300, help="racing's most rounds")
    args = ap.parse_args()
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    experience = embedded("default")
    model = LearnedModel(domain, experience.statistics, problem.objects)
    spec = engine_spec("pyperplan")
    t0 = time.perf_counter()
    found = candidates(problem, spec, prepare(problem, spec).without_actions(WITHOUT),
                       k=args.k, timeout=120)
    plans = list(found.plans)
    print(f"{len(plans)} candidates in {time.perf_counter() - t0:.1f} s")
    scripts = [plan_script(to_plan(c.steps, f"candidate {i}"), problem)
               for i, c in enumerate(plans, start=1)]
    exact = [ExactEvaluator(model, "strict").evaluate(s, (), problem.init).success_probability
             for s in scripts]
    order = np.argsort(exact)[::-1]
    best = int(order[0]) + 1
    print("exact P(success), best first: " + ", ".join(
        f"plan {i + 1} {exact[i]:.4f}" for i in order[:5]) + ", ...")
    opts = Options(args.by)

    t0 = time.perf_counter()
    r = race(problem, plans, experience, opts=opts, seed=0, max_rounds=args.rounds)
    race_s = time.perf_counter() - t0
    print(f"\n{'method':<34} {'rollouts':>11} {'seconds':>8} {'winner':>7} {'right':>6}")
    print(f"{'racing (CRN), ≤ ' + str(args.rounds) + ' rounds':<34} {r.rollouts:>11,} "
          f"{race_s:>8.2f} {r.winner!s:>7} {r.winner == best!s:>6}")
    # The fixed equal split: one look at n per plan, chosen in advance, with the test's
    # z for k − 1 comparisons. The n that separates the best from plan P at the expected
    # outcome is (z · sd_P / Δ_P)², with Δ_P the exact difference and sd_P the paired
    # difference's standard deviation (20,000 rollouts); the split needs the largest.
    z1 = float(norm.ppf(1 - 0.05 / (2 * (len(plans) - 1))))
    eb = VectorEngine(model, scripts[int(order[0])], (), problem.init, "strict",
                      common_random_numbers=True)
    vb = values(*_outcomes(eb.run(20_000, seed=7)), opts)
    need = 0
    for i in range(len(plans)):
        if i == int(order[0]):
            continue
        e = VectorEngine(model, scripts[i], (), problem.init, "strict",
                         common_random_numbers=True)
        d = vb - values(*_outcomes(e.run(20_000, seed=7)), opts)
        delta = exact[int(order[0])] - exact[i]
        need = max(need, math.ceil((z1 * float(d.std(ddof=1)) / delta) ** 2))
    split = need * len(plans)
    print(f"{'equal split (CRN), one look':<34} {split:>11,} {'':>8} {'':>7} {'':>6}")
    print(f"racing used {split / r.rollouts:.1f}× fewer rollouts; "
          f"{r.rounds} rounds of {r.batch}, z = {r.z:.2f} (equal split: z = {z1:.2f}, "
          f"{need:,} per plan)")
    dropped = sorted((lane.dropped_after or 0, lane.number) for lane in r.lanes)
    print("rollouts per plan when dropped: " + ", ".join(
        f"{n}:{k:,}" for k, n in dropped if k))

    a, b = int(order[0]), int(order[1])
    n = 20_000
    diffs = {}
    for crn in (True, False):
        ea = VectorEngine(model, scripts[a], (), problem.init, "strict",
                          common_random_numbers=crn)
        eb = VectorEngine(model, scripts[b], (), problem.init, "strict",
                          common_random_numbers=crn)
        va, vb = ea.run(n, seed=5), eb.run(n, seed=5 if crn else 6)
        d = values(va.success, va.duration, opts) - values(vb.success, vb.duration, opts)
        diffs[crn] = float(d.std(ddof=1))
    print(f"\nsd of the paired difference, plans {a + 1} and {b + 1}, {n:,} rollouts: "
          f"{diffs[True]:.4f} with common random numbers, {diffs[False]:.4f} without "
          f"(variance {diffs[False] ** 2 / diffs[True] ** 2:.1f}× lower)")


if __name__ == "__main__":
    main()
