"""Whole commands from the shell beside their targets and beside the engine-only figure of the
same work, in one run.

    python bench/bench_commands.py [--repeat 5] [--big]

Each command runs as a user runs it: ``selfassess ...`` in a fresh process started here
(subprocess), with a readings cache of this run's own (``$SELFASSESS_CACHE``, empty at the
start, so the first call is a cold one) and no user database (``$XDG_DATA_HOME`` empty, so
the embedded default experience is used, as on a new machine). For each: the first (cold)
call, then the median of ``--repeat`` further calls, wall time and CPU time (user + system
of the command's process and its children); the target; and the engine-only figure: the
same work timed inside this process, with everything already loaded. ``--big`` adds the
24-part planning problem (four kits), whose first call takes many minutes with pyperplan.

The monitor semantics' multiple of the random-number floor is bench/bench_vector.py's
measure (the engine and a replay of exactly its draws, timed in turn, median of the pairs),
in CPU time.

Compare ratios, not absolute times: this machine is shared and its load is printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_planner import kit_problem  # noqa: E402

EXE = os.path.join(os.path.dirname(sys.executable), "selfassess")


@dataclass
class Timed:
    """A command's first call and the median of the calls after it."""

    first_wall: float
    first_cpu: float
    wall: float
    cpu: float
    status: int


def command(args: list[str], env: dict[str, str], repeat: int) -> Timed:
    """``selfassess ARGS``: the first call, then ``repeat`` more (medians)."""
    walls, cpus, status = [], [], 0
    for _ in range(repeat + 1):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run([EXE, *args], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, check=False)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        status = done.returncode
    return Timed(walls[0], cpus[0], statistics.median(walls[1:]),
                 statistics.median(cpus[1:]), status)


def inside(f: Callable[[], Any], repeat: int) -> float:
    """The median wall time of ``f()`` in this process."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} cores"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--big", action="store_true", help="also 10 candidates for 24 parts")
    args = ap.parse_args()

    import numpy as np

    from selfassess.assess import assess
    from selfassess.assess.engines.vector import VectorEngine, replay_draws
    from selfassess.assess.experience.loading import embedded
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem
    from selfassess.domains.names import check_task
    from selfassess.domains.tasks import parse_task
    from selfassess.executive.rank import Options, rank
    from selfassess.planner.candidates import candidates
    from selfassess.planner.engines import engine_spec, prepare

    work = tempfile.mkdtemp(prefix="selfassess-bench-")
    base = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    base["XDG_DATA_HOME"] = os.path.join(work, "data")  # no user database: the embedded one

    def env(name: str) -> dict[str, str]:
        return {**base, "SELFASSESS_CACHE": os.path.join(work, f"cache-{name}")}

    kits = {}
    for n in (2, 4):
        kits[n] = os.path.join(work, f"kits-{n}.pddl")
        with open(kits[n], "w", encoding="utf-8") as f:
            f.write(kit_problem(n))

    print(f"selfassess whole commands, {load()}; medians of {args.repeat} calls after a "
          "first (cold) call; CPU = user + system")
    # The engine-only figures: the same work in this process, everything loaded.
    os.environ["SELFASSESS_CACHE"] = "off"  # what is timed here is the work, not the cache
    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    experience = embedded("default", domain)
    model = LearnedModel(domain, experience.observations, problem.objects)
    fetch = parse_task("fetch(robot, largegear, caddy)", problem)
    assemble = parse_task("assemble(robot, caddy)", problem)
    spec = engine_spec("pyperplan")
    prepared = prepare(problem, spec)
    t0 = time.perf_counter()
    found = candidates(problem, spec, prepared, k=10)
    plan_engine = time.perf_counter() - t0
    rank_engine = inside(lambda: rank(problem, list(found.plans), experience,
                                      opts=Options("success"), runs=1000, seed=0,
                                      mode="strict", task="assemble", planner={}), 1)

    rows: list[tuple[str, str, Timed, float | None, str]] = []

    def row(label: str, cli: list[str], target: str, engine: float | None, what: str,
            name: str) -> None:
        rows.append((label, target, command(cli, env(name), args.repeat), engine, what))

    row("selfassess --version", ["--version"], "", None, "", "version")
    row('assess "fetch(robot, largegear, caddy)"',
        ["assess", "fetch(robot, largegear, caddy)"], "≤ 1.0 s",
        inside(lambda: assess(problem, fetch.target, fetch.call.args, experience,
                              model=model, posterior_draws=100), args.repeat),
        "assess(), 1,000 runs and 100 posterior draws", "fetch")
    row('assess "fetch(robot, bolt, caddy)" (a typo)',
        ["assess", "fetch(robot, bolt, caddy)"], "≤ 0.5 s",
        inside(lambda: _typo(check_task), args.repeat),
        "the names' check that refuses it", "typo")
    row('assess "assemble(robot, caddy)" --runs 1000000 --posterior 0',
        ["assess", "assemble(robot, caddy)", "--runs", "1000000", "--posterior", "0"],
        "≤ 2 s",
        inside(lambda: assess(problem, assemble.target, assemble.call.args, experience,
                              model=model, runs=1_000_000), 1),
        "assess(), 10^6 runs, summarised", "million")
    row("plan -k 10", ["plan", "-k", "10"], "≤ 3 s", plan_engine,
        f"candidates(): {found.searches} pyperplan searches, k = 10", "plan")
    row("rank -k 10", ["rank", "-k", "10"], "≤ 3 s", rank_engine,
        "rank(): 10 plans, 1,000 runs each", "rank")
    for n in (2, 4) if args.big else (2,):
        p = load_problem(domain, kits[n])
        prep = prepare(p, spec)
        t0 = time.perf_counter()
        candidates(p, spec, prep, k=10, timeout=None)
        big = time.perf_counter() - t0
        row(f"plan -k 10 --problem kits-{n} ({6 * n} parts)",
            ["plan", "-k", "10", "--problem", kits[n]], "≤ 10 s" if n == 4 else "",
            big, "candidates()", f"kits{n}")

    print(f"\n{'command':<62} {'target':>7} {'first':>8} {'CPU':>7} {'then':>7} {'CPU':>6} "
          f"{'engine':>7}  engine-only work")
    for label, target, t, engine, what in rows:
        eng = f"{engine:.2f}" if engine is not None else ""
        bad = "" if t.status == 0 or "typo" in label else f" (exit {t.status})"
        print(f"{label:<62} {target:>7} {t.first_wall:>7.2f}s {t.first_cpu:>6.2f}s "
              f"{t.wall:>6.2f}s {t.cpu:>5.2f}s {eng:>7}  {what}{bad}")

    print("\nmonitor semantics against the random-number floor (bench_vector's measure, CPU "
          "time), assemble(robot, caddy), 2^20 rollouts")
    for mode in ("strict", "monitor"):
        eng = VectorEngine(model, assemble.target, assemble.call.args, problem.init, mode)
        eng.run(1000, seed=0)
        eng.draws.clear()
        eng.run(2**20, seed=1)
        draws = list(eng.draws)
        ratios = []
        for _ in range(args.repeat):
            c0 = time.process_time()
            eng.run(2**20, seed=1)
            c1 = time.process_time()
            replay_draws(draws, np.random.default_rng(0))
            c2 = time.process_time()
            ratios.append((c1 - c0) / (c2 - c1))
        ratios.sort()
        target = "≤ 2.5×" if mode == "monitor" else ""
        print(f"{mode:<8} {target:>7} {ratios[len(ratios) // 2]:>6.2f}× the floor "
              f"(range {ratios[0]:.2f}–{ratios[-1]:.2f})")
    print(f"\n{load()} at the end")


def _typo(check: Callable[..., Any]) -> None:
    from selfassess.domains import bundled_domain_dir
    from selfassess.domains.errors import SelfAssessError

    try:
        check("fetch(robot, bolt, caddy)", bundled_domain_dir(), None)
    except SelfAssessError:
        return
    raise AssertionError("the typo was not refused")


if __name__ == "__main__":
    main()
