"""Speed of the Drake arena: simulated seconds per wall second, beside the idle floor.

    python bench/bench_arena.py [--episodes N] [--assembles M]

For a fetch of every part and for assemble it runs seeded episodes one after the other (two
Drake processes at once on two cores run slower than one after the other) and prints the
simulated seconds per wall second, and beside it, measured in the same run, the *floor*:
the same station standing idle for as long (the robot holding still at the caddy station,
the parts resting, what it cannot reach frozen as in an episode), what the physics alone
costs at that step. Building a station is timed apart; it happens
once per set of parts. The last line extrapolates the wall time of the paper's training
protocol (25 fetches of each part, 25 assemblies) from the episodes measured here.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from selfassess.assess.engines.interpreter import Interpreter
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.tasks import parse_task
from selfassess.drake_arena.world import Arenas

PARTS = ("screw1", "screw2", "smallgear", "largegear", "gearboxtop", "gearboxbottom")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=3, help="fetch episodes per part")
    ap.add_argument("--assembles", type=int, default=2, help="assemble episodes")
    args = ap.parse_args()
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    arenas = Arenas(domain)
    print(f"{'task':<34} {'episodes':>8} {'success':>7} {'sim s':>7} {'wall s':>7} "
          f"{'x real':>7} {'idle x':>7} {'build s':>7}")
    per_task: dict[str, float] = {}
    tasks = [f"fetch(robot, {p}, caddy)" for p in PARTS] + ["assemble(robot, caddy)"]
    for text in tasks:
        n = args.assembles if text.startswith("assemble") else args.episodes
        if n == 0:
            continue
        task = parse_task(text, problem)
        parts = arenas.check_task(task.target, task.call.args)
        t0 = time.perf_counter()
        station = arenas.station(parts)
        build = time.perf_counter() - t0
        sim = wall = 0.0
        wins = 0
        for seed in range(n):
            rng = np.random.default_rng([seed, 0])
            t0 = time.perf_counter()
            ep = arenas.episode(task.target, task.call.args, problem.init, rng)
            run = Interpreter(domain, ep.world).run(task.target, task.call.args, ep.state)
            wall += time.perf_counter() - t0
            sim += run.duration
            wins += run.success
        # The floor: the same station idle for the same simulated time, the robot at the
        # caddy station and what it cannot reach frozen, as in an episode.
        ep = arenas.episode(task.target, task.call.args, problem.init,
                            np.random.default_rng(0))
        ep.world.freeze_out_of_reach("opengripper", ("robot",))
        t0 = time.perf_counter()
        station.wait(sim / n)
        idle = (sim / n) / (time.perf_counter() - t0)
        per_task[text] = wall / n
        print(f"{text:<34} {n:>8} {wins:>7} {sim / n:>7.1f} {wall / n:>7.2f} "
              f"{sim / wall:>7.1f} {idle:>7.1f} {build:>7.2f}")
    fetches = sum(v for k, v in per_task.items() if k.startswith("fetch"))
    if len(per_task) == len(tasks):
        total = 25 * fetches + 25 * per_task["assemble(robot, caddy)"]
        print(f"paper protocol (25 fetches of each part, 25 assemblies), extrapolated: "
              f"{total / 60:.0f} min")


if __name__ == "__main__":
    main()
