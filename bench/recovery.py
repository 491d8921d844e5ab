"""Recovery in the Drake arena, paired: ``selfassess run``'s plan for the assemble goal
executed with and without ``--recover replan`` on the same seeds.

    python bench/recovery.py --out bench-recovery --seeds 1000:1050     # run (resumable)
    python bench/recovery.py --out bench-recovery --summary             # the figures so far

The plan is chosen once as ``selfassess run`` chooses it (k = 5 pyperplan candidates without
the actions the arena cannot execute, nor the onboard ones (WITHOUT), ranked by P(success)
from the embedded default experience, 10,000 runs, seed 0) and written to OUT/plan.plan; the
replanner's candidates leave out the same actions. Each seed's episode is then executed
twice in one process (the stations are reused): once as it is, once with recovery; the
experience is not written, so both arms assess from the same experience. Each result is one
JSON line of OUT/results.jsonl as it finishes; a seed and arm already there is skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import numpy as np

ARMS = ("none", "replan")
# The caddy on the tray: arena 3 had no executors for these, so neither the plan nor the
# replanner's candidates used them; left out by name (as tests/helpers/regression.py's WITHOUT), the
# arena's executing them changes neither, and the results stay paired with arena 3's.
WITHOUT = ("load-caddy", "place-onboard", "deliver-onboard")


def _cannot(domain: Any) -> frozenset[str]:
    """The actions the plans leave out: those without an executor, and WITHOUT."""
    from selfassess.drake_arena.executors import REGISTRY

    return frozenset(a for a in domain.actions if a not in REGISTRY or a in WITHOUT)


def choose_plan(out: str) -> str:
    """OUT/plan.plan: ``selfassess run``'s choice for the default problem (chosen once)."""
    path = os.path.join(out, "plan.plan")
    if os.path.exists(path):
        return path
    from selfassess.assess import load_experience
    from selfassess.executive.candidates import plan_candidates
    from selfassess.executive.loading import load
    from selfassess.executive.rank import Options, rank
    from selfassess.planner import write_plan
    from selfassess.planner.engines import to_plan

    domain, problem = load(None, None)
    cannot = _cannot(domain)
    planned = plan_candidates(problem, k=5, without=cannot).found(problem)
    found, info = planned.candidates, planned.account
    ranking = rank(problem, list(found.plans), load_experience("default", domain),
                   opts=Options("success"), runs=10_000, seed=0, mode="strict",
                   task="assemble", planner=info)
    best = ranking.entries[0]
    write_plan(to_plan(best.candidate.steps, f"candidate {best.number}"), path)
    return path


def done(results: str) -> set[tuple[int, str]]:
    """The (seed, arm) pairs already in the results file."""
    if not os.path.exists(results):
        return set()
    with open(results, encoding="utf-8") as f:
        return {(r["seed"], r["arm"]) for r in map(json.loads, f) if r}


def run_seeds(out: str, seeds: range) -> None:
    """Execute every seed not done yet, both arms, appending each result as it finishes."""
    from selfassess.executive.episodes import Episodes, Recovery
    from selfassess.executive.loading import load, task_of
    from selfassess.executive.replan import Replanner

    os.makedirs(out, exist_ok=True)
    plan_path = choose_plan(out)
    results = os.path.join(out, "results.jsonl")
    have = done(results)
    domain, problem = load(None, None)
    parsed = task_of(None, plan_path, problem)
    cannot = _cannot(domain)
    recovery = Recovery(Replanner("default", without=cannot))
    runner = Episodes(domain, problem, parsed, backend="drake", mode="strict", tag="eval")
    for seed in seeds:
        for arm in ARMS:
            if (seed, arm) in have:
                continue
            # One process, one arena: the arm is the only difference between the two runs.
            runner.recovery = recovery if arm == "replan" else None
            t0 = time.perf_counter()
            run, wall, _ = runner.run(np.random.default_rng([seed, 0]), record=lambda o: None,
                                      episode=f"bench-recovery-{seed}-{arm}")
            line = {"seed": seed, "arm": arm, "success": run.success, "duration": run.duration,
                    "wall_seconds": wall, "reason": run.reason,
                    "stop": " / ".join(run.stop) if run.stop else None,
                    "switches": [sw.to_json() for sw in runner.switches],
                    "process_seconds": time.perf_counter() - t0}
            with open(results, "a", encoding="utf-8") as f:
                f.write(json.dumps(line) + "\n")
            print(f"seed {seed} {arm}: {'success' if run.success else 'failure'} "
                  f"{run.duration:.1f} s ({wall:.0f} s wall), {len(runner.switches)} "
                  f"switch(es); {run.reason or ''}", flush=True)


def summary(out: str) -> dict[str, Any]:
    """Success rates (Wilson 95%) and times of each arm over the seeds both arms finished,
    and the paired counts."""
    from selfassess.assess.reports.intervals import wilson

    with open(os.path.join(out, "results.jsonl"), encoding="utf-8") as f:
        rows = [json.loads(line) for line in f if line.strip()]
    by = {(r["seed"], r["arm"]): r for r in rows}
    seeds = sorted({s for s, _ in by if all((s, a) in by for a in ARMS)})
    doc: dict[str, Any] = {"seeds": len(seeds),
                           "range": [seeds[0], seeds[-1]] if seeds else None}
    for arm in ARMS:
        rs = [by[(s, arm)] for s in seeds]
        wins = sum(r["success"] for r in rs)
        dur = np.array([r["duration"] for r in rs]) if rs else np.zeros(1)
        won = [r["duration"] for r in rs if r["success"]]
        doc[arm] = {"successes": wins, "rate": wins / len(rs) if rs else None,
                    "wilson95": list(wilson(wins, len(rs))) if rs else None,
                    "duration_mean": float(dur.mean()),
                    "success_duration_mean": float(np.mean(won)) if won else None,
                    "switches": sum(len(r["switches"]) for r in rs)}
    doc["rescued"] = [s for s in seeds if by[(s, "replan")]["success"]
                      and not by[(s, "none")]["success"]]
    doc["lost"] = [s for s in seeds if by[(s, "none")]["success"]
                   and not by[(s, "replan")]["success"]]
    # What each recovery started from (the first failure) and where it ended.
    doc["recoveries"] = {s: {"first": by[(s, "replan")]["switches"][0]["why"],
                             "end": by[(s, "replan")]["reason"]}
                         for s in seeds if by[(s, "replan")]["switches"]}
    return doc


def main() -> None:
    """The command line: run seeds, or print the summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-recovery")
    ap.add_argument("--seeds", default="1000:1050", help="FIRST:END (END excluded)")
    ap.add_argument("--summary", action="store_true")
    a = ap.parse_args()
    if a.summary:
        json.dump(summary(a.out), sys.stdout, indent=2)
        print()
        return
    first, end = (int(x) for x in a.seeds.split(":"))
    run_seeds(a.out, range(first, end))


if __name__ == "__main__":
    main()
