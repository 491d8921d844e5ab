"""pyperplan's searches for candidate plans: its own hFF beside planner/hff.py's, and the
eliminate method's searches one after the other beside run ahead, in one run.

    python bench/bench_search.py [--kits 4] [--k 10]

On the FetchIt! problem with ``--kits`` kits of parts (bench_planner.py's, six parts a kit),
prepared once (no cache): one greedy best-first search with pyperplan's hFFHeuristic and
with :class:`selfassess.planner.hff.FF` (CPU time, heuristic evaluations, the same plan or
not), then ``k`` candidates by the eliminate method with every search in this order and
with the next ones run ahead on the other cores (wall time: what a user waits for; the
same candidates or not). Compare ratios, not absolute times: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_planner import kit_problem  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--kits", type=int, default=4)
    ap.add_argument("--k", type=int, default=10)
    args = ap.parse_args()
    os.environ["SELFASSESS_CACHE"] = "off"  # every search is run
    from pyperplan.heuristics.relaxation import hFFHeuristic
    from pyperplan.planner import SEARCHES, _search

    from selfassess.domains import bundled_domain_dir, load_domain, load_problem
    from selfassess.planner import ahead
    from selfassess.planner.candidates import candidates
    from selfassess.planner.engines import engine_spec, prepare
    from selfassess.planner.hff import FF

    domain = load_domain(bundled_domain_dir())
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"kits-{args.kits}.pddl")
        with open(path, "w") as f:
            f.write(kit_problem(args.kits))
        problem = load_problem(domain, path)
        spec = engine_spec("pyperplan")
        c0 = time.process_time()
        prepared = prepare(problem, spec)
        assert prepared.task is not None
        print(f"{6 * args.kits} parts: {len(prepared.task.actions):,} compiled actions, "
              f"prepared in {time.process_time() - c0:.2f} s CPU; load average "
              f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        task = prepared.task.numbered()

        class Counted:
            def __init__(self) -> None:
                self.h = hFFHeuristic(task)
                self.evaluations = 0

            def __call__(self, node: object) -> float:
                self.evaluations += 1
                return float(self.h(node))

        print(f"\none greedy best-first search ({len(task.operators):,} operators)")
        print(f"{'heuristic':<28} {'CPU (s)':>8} {'evaluations':>12} {'plan':>5}")
        plans = {}
        for name, h in (("pyperplan's hFFHeuristic", Counted()), ("planner/hff.py FF", FF(task))):
            c0 = time.process_time()
            found = _search(task, SEARCHES["gbf"], h)
            cpu = time.process_time() - c0
            plans[name] = [op.name for op in found or ()]
            print(f"{name:<28} {cpu:>8.2f} {h.evaluations:>12,} {len(plans[name]):>5}")
        first, second = plans.values()
        print(f"the same plan: {first == second}")

        print(f"\n{args.k} candidates, method eliminate")
        print(f"{'searches':<28} {'wall (s)':>8} {'searched':>12} {'plans':>5}")
        found_by = {}
        for name, start in (("one after the other", float("inf")),
                            ("run ahead", ahead.START)):
            ahead.START = start
            t0 = time.perf_counter()
            res = candidates(problem, spec, prepared, k=args.k, timeout=None)
            wall = time.perf_counter() - t0
            found_by[name] = [c.steps for c in res.plans]
            print(f"{name:<28} {wall:>8.2f} {res.searches:>12} {len(res.plans):>5}")
        a, b = found_by.values()
        print(f"the same candidates: {a == b}")


if __name__ == "__main__":
    main()
