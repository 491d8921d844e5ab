"""Wall time to produce and rank candidate plans, per engine, and growth with the parts.

    python bench/bench_planner.py [--k 10] [--runs 200]

For each installed engine: the time to find k candidate plans for the FetchIt! assemble goal
(method ``eliminate``; ``topk`` too for SymK) and to rank them, side by side in one run; then
how the time to find them grows with the number of parts (6, 12, 24: one, two and four kits,
problems generated here). unified-planning's import and start-up is paid once per process and
measured separately. Compare ratios between engines, not absolute times.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

KINDS = {"screw": ("screw", 2), "smallgear": ("gear", 1), "largegear": ("gear", 1),
         "gearboxtop": ("gearbox", 1), "gearboxbottom": ("gearbox", 1)}


def kit_problem(kits: int) -> str:
    """A FetchIt! problem with ``kits`` kits of parts (the first kit is the domain's)."""
    objects, parts = [], ["screw1", "screw2", "smallgear", "largegear", "gearboxtop",
                          "gearboxbottom"]
    for n in range(2, kits + 1):
        for name, (typ, count) in KINDS.items():
            for j in range(count):
                obj = f"{name}{n}{'abc'[j] if count > 1 else ''}"
                objects.append(f"{obj} - {typ}")
                parts.append(obj)
    goal = " ".join(f"(in {p} caddy)" for p in parts)
    return (f"(define (problem kits-{kits}) (:domain fetchit)\n"
            f"  (:objects robot - agent caddy - container {' '.join(objects)})\n"
            "  (:init (at robot caddy) (hand-empty robot))\n"
            f"  (:goal (and {goal} (on caddy inspection))))\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--runs", type=int, default=200)
    args = ap.parse_args()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import unified_planning.shortcuts"], check=True)
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    from selfassess.assess.experience.loading import embedded
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem
    from selfassess.executive.rank import Options, rank
    from selfassess.planner.candidates import candidates
    from selfassess.planner.engines import engine_spec, installed_engines, prepare

    domain = load_domain(bundled_domain_dir())
    load_time = time.perf_counter() - t0
    print(f"unified-planning import in a fresh process: {startup:.2f} s; "
          f"selfassess import + domain read: {load_time:.2f} s")
    experience = embedded("standin")
    problem = load_problem(domain, os.path.join(bundled_domain_dir(), "problems",
                                                "assemble.pddl"))
    print(f"\n{args.k} candidates for assemble, then ranked ({args.runs} runs per plan)")
    print(f"{'engine':<20} {'method':<10} {'plans':>5} {'searches':>8} {'find (s)':>9} "
          f"{'rank (s)':>9}")
    engines = installed_engines()
    for name in engines:
        for method in ("eliminate", "topk") if name.startswith("symk") else ("eliminate",):
            spec = engine_spec(name, topk=method == "topk")
            prepared = prepare(problem, spec)
            found = candidates(problem, spec, prepared, k=args.k, method=method, timeout=120)
            t0 = time.perf_counter()
            if found.plans:
                rank(problem, list(found.plans), experience, opts=Options("success"),
                     runs=args.runs, seed=0, mode="strict", task="assemble", planner={})
            ranked = time.perf_counter() - t0
            print(f"{name:<20} {method:<10} {len(found.plans):>5} {found.searches:>8} "
                  f"{found.seconds:>9.2f} {ranked:>9.2f}")
    print(f"\ngrowth with the number of parts ({args.k} candidates, method eliminate)")
    print(f"{'engine':<20} " + " ".join(f"{n:>10}" for n in ("6 parts", "12 parts",
                                                              "24 parts")))
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for kits in (1, 2, 4):
            path = os.path.join(tmp, f"kits-{kits}.pddl")
            with open(path, "w") as f:
                f.write(kit_problem(kits))
            paths.append(path)
        problems = [load_problem(domain, p) for p in paths]
        for name in engines:
            spec = engine_spec(name)
            cells = []
            for p in problems:
                found = candidates(p, spec, prepare(p, spec), k=args.k, timeout=120)
                cells.append(f"{found.seconds:>9.2f}s" if found.plans else f"{found.status:>10}")
            print(f"{name:<20} " + " ".join(cells))


if __name__ == "__main__":
    main()
