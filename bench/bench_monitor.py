"""One re-assessment during execution, beside the engine's time for the same runs.

    python bench/bench_monitor.py [--runs 10000] [--repeat 5] [--mode strict]

In a warm process (the model learned once, as ``selfassess execute --events`` and a robot's
:class:`~selfassess.assess.monitor.Monitor` hold it), the steps of one assemble(robot,
caddy) episode (the stand-in world executes, seed 11) are observed one by one, on the
shipped default experience. For each step it times ``Monitor.observe`` (fold the
observation in, score the step, build the continuation, simulate the rest, summarise) and,
beside it, the vectorized engine alone on the same continuation and runs. It prints the
median and the slowest step of each, best of ``--repeat``, and the target (50 ms).
Compare ratios between runs, not absolute times (these machines are noisy).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from selfassess.assess.engines.continuation import continuation
from selfassess.assess.engines.interpreter import Interpreter
from selfassess.assess.engines.simulate import simulate_vector
from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.monitor import Monitor
from selfassess.assess.training.standin import StandinWorld
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.tasks import parse_task

TARGET_MS = 50.0


def main() -> None:
    """Time the re-assessments of one episode and print them beside the engine's."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--mode", choices=["strict", "monitor"], default="strict")
    a = ap.parse_args()
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    task = parse_task("assemble(robot, caddy)", problem)
    exp = embedded("default", domain)
    model = LearnedModel(domain, exp.statistics, problem.objects)
    seen: list[Observation] = []
    Interpreter(domain, StandinWorld(domain, np.random.default_rng(11)), mode=a.mode,
                record=seen.append).run(task.target, task.call.args, problem.init)
    steps = seen[:-1]  # the last step may be a strict failure, which needs no simulation
    best_observe: list[float] = [float("inf")] * len(steps)
    best_engine: list[float] = [float("inf")] * len(steps)
    for _ in range(a.repeat):
        m = Monitor(problem, task.target, task.call.args, model, mode=a.mode, runs=a.runs)
        for i, obs in enumerate(steps):
            t0 = time.perf_counter()
            m.observe(obs)
            best_observe[i] = min(best_observe[i], time.perf_counter() - t0)
        # The engine alone, on the continuation each step simulated.
        m2 = Monitor(problem, task.target, task.call.args, model, mode=a.mode, runs=a.runs)
        for i, obs in enumerate(steps):
            r = m2.observe(obs)
            cont = continuation(domain, m2.last_frames)
            view = model.for_domain(cont.domain)
            t0 = time.perf_counter()
            simulate_vector(view, cont.script, cont.args, m2.state, runs=a.runs,
                            seed=r.step, mode=a.mode)
            best_engine[i] = min(best_engine[i], time.perf_counter() - t0)
    ms = [1000 * t for t in best_observe]
    eng = [1000 * t for t in best_engine]
    print(f"assemble(robot, caddy), {a.mode}, {a.runs} runs a re-assessment, "
          f"{len(steps)} steps of one stand-in episode, best of {a.repeat}")
    print(f"{'':<28}{'median ms':>10}{'slowest ms':>12}")
    print(f"{'Monitor.observe':<28}{statistics.median(ms):>10.1f}{max(ms):>12.1f}")
    print(f"{'engine alone (same runs)':<28}{statistics.median(eng):>10.1f}"
          f"{max(eng):>12.1f}")
    print(f"{'target':<28}{TARGET_MS:>10.1f}")
    print(f"observe / engine (median): {statistics.median(ms) / statistics.median(eng):.2f}")


if __name__ == "__main__":
    main()
