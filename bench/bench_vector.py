"""The vectorized engine beside the reference interpreter and beside its floor, in one run.

    python bench/bench_vector.py [--quick]

Prints, on the shipped default experience (the Drake arena's training):

1. assemble(robot, caddy), both semantics (strict also with the common random numbers
   of a ranking, whose keyed streams draw for every rollout of a chunk): rollouts per
   second of the reference interpreter and of the vectorized engine (grouped, the default;
   for monitor also the per-rollout state matrix, ``grouped=False``), their ratio, and the
   *floor*: the time numpy
   takes merely to draw the same random numbers the vectorized rollouts consumed (the engine
   logs every bulk draw; the floor replays them and does nothing else), as the engine's
   multiple of it.
2. 10^6 rollouts of assemble: seconds, and peak memory (tracemalloc, in a second run that
   is not timed) per semantics.
3. Time against plan length (10 to 1,000 steps: a drive, then repeated ``find`` at the
   station) and against rollouts (10^3 to 10^6), strict semantics.

Best of ``--repeat`` for each figure; the multiple of the floor is the median over
``--repeat`` pairs of engine and floor timed in turn, with its range. Compare ratios between
runs, not absolute times (these machines are noisy).
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np

from selfassess.assess.engines.simulate import simulate
from selfassess.assess.engines.vector import VectorEngine, replay_draws
from selfassess.assess.experience.loading import embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.tasks import parse_task
from selfassess.planner.engines import to_plan
from selfassess.planner.planfile import plan_script


def best(f: Callable[[], Any], repeat: int) -> float:
    out = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    args = ap.parse_args()
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    model = LearnedModel(domain, embedded("default").observations, problem.objects)
    task = parse_task("assemble(robot, caddy)", problem)
    t, a, init = task.target, task.call.args, problem.init
    ref_runs = 300 if args.quick else 2000
    vec_runs = 20_000 if args.quick else 2**20  # two chunks

    print("1. assemble(robot, caddy): rollouts per second")
    print(f"{'mode':<16} {'reference':>10} {'vector':>11} {'× ref':>7} {'floor/s':>12} "
          f"{'× floor':>8} (range)")
    refs: dict[str, float] = {}
    for name, mode, crn, grouped in (
            ("strict", "strict", False, True), ("strict, CRN", "strict", True, True),
            ("monitor", "monitor", False, True),
            ("monitor, matrix", "monitor", False, False)):
        if mode not in refs:
            refs[mode] = ref_runs / best(
                lambda mode=mode: simulate(model, t, a, init, runs=ref_runs, seed=1,
                                           mode=mode), args.repeat)
        ref = refs[mode]
        eng = VectorEngine(model, t, a, init, mode,  # type: ignore[arg-type]
                           common_random_numbers=crn, grouped=grouped)
        eng.run(1000, seed=0)  # compile and learn once, as a ranking would
        eng.draws.clear()
        eng.run(vec_runs, seed=1)
        draws = list(eng.draws)
        # The engine and its floor timed in turn, so that both see the same machine: the
        # multiple is the median of the pairs, with their spread.
        pairs = [(best(lambda eng=eng: eng.run(vec_runs, seed=1), 1),
                  best(lambda draws=draws: replay_draws(draws, np.random.default_rng(0)), 1))
                 for _ in range(args.repeat)]
        vec_t = min(p[0] for p in pairs)
        floor_t = min(p[1] for p in pairs)
        ratios = sorted(v / f for v, f in pairs)
        vec = vec_runs / vec_t
        print(f"{name:<16} {ref:>10,.0f} {vec:>11,.0f} {vec / ref:>7.0f} "
              f"{vec_runs / floor_t:>12,.0f} {ratios[len(ratios) // 2]:>8.2f} "
              f"({ratios[0]:.2f}–{ratios[-1]:.2f})")

    big = 100_000 if args.quick else 1_000_000
    print(f"\n2. {big:,} rollouts of assemble(robot, caddy)")
    print(f"{'mode':<8} {'seconds':>8} {'peak MB':>8} {'success':>8}")
    for mode in ("strict", "monitor"):
        eng = VectorEngine(model, t, a, init, mode)  # type: ignore[arg-type]
        t0 = time.perf_counter()
        v = eng.run(big, seed=2)
        secs = time.perf_counter() - t0
        # Memory in a second run: tracemalloc slows every allocation, so not timed.
        tracemalloc.start()
        eng.run(big, seed=2)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"{mode:<8} {secs:>8.2f} {peak / 2**20:>8.1f} {v.success.mean():>8.4f}")

    print("\n3a. plan length (goTo screw1, then find screw1 repeated), 100,000 rollouts, "
          "strict")
    print(f"{'steps':>6} {'seconds':>8} {'µs/step':>8}")
    n = 10_000 if args.quick else 100_000
    for steps in (10, 30, 100, 300, 1000):
        plan = [("goto", ("robot", "screw1", "caddy"))] + \
            [("find", ("robot", "screw1"))] * (steps - 1)
        script = plan_script(to_plan(plan, f"find x{steps}"), problem)
        eng = VectorEngine(model, script, (), init, "strict")
        eng.run(100, seed=0)
        secs = best(lambda eng=eng: eng.run(n, seed=3), args.repeat)
        print(f"{steps:>6} {secs:>8.3f} {1e6 * secs / steps:>8.1f}")

    print("\n3b. rollouts of assemble(robot, caddy), strict")
    print(f"{'rollouts':>9} {'seconds':>8} {'rollouts/s':>11}")
    eng = VectorEngine(model, t, a, init, "strict")
    eng.run(100, seed=0)
    for runs in (10**3, 10**4, 10**5, 10**6):
        if args.quick and runs > 10**5:
            break
        secs = best(lambda runs=runs: eng.run(runs, seed=4), args.repeat)
        print(f"{runs:>9,} {secs:>8.3f} {runs / secs:>11,.0f}")


if __name__ == "__main__":
    main()
