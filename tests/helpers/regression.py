"""The stored values of the regression tests (tests/test_regression.py), and how to remake them.

    python tests/helpers/regression.py --write

assesses the paper's two tasks from the shipped default experience under both semantics
(strict and monitor), ranks the candidate plans of the assemble goal and of fetching the
large gear, with pinned seeds, and writes ``tests/data/regression.json``. The large gear's
ranking holds a pair of candidates (the first, and the long carry) whose gap is far wider
than the noise of its runs: the winner check always has something to hold.
Remake it only when a change of behaviour is meant (new training data, a new model), and say
so in the commit.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
STORED = os.path.join(os.path.dirname(HERE), "data", "regression.json")
TASKS = ("fetch(robot, largegear, caddy)", "assemble(robot, caddy)")
MODES = ("strict", "monitor")
RUNS = 2000
SEED = 11
RANK_K = 3
RANK_RUNS = 1000
WITHOUT = ("load-caddy", "place-onboard", "deliver-onboard")
FETCH_PROBLEM = "fetch-largegear.pddl"
FETCH_K = 4
COMMAND = "python tests/helpers/regression.py --write"


def _shipped() -> tuple[Any, Any]:
    """The bundled domain's default problem and the shipped default experience."""
    from selfassess.assess import load_experience
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem

    domain = load_domain(bundled_domain_dir())
    return load_problem(domain, domain.default_problem or ""), load_experience("default")


def measure() -> dict[str, Any]:
    """The figures the regression tests hold the code to, measured now."""
    from selfassess.domains import load_problem

    problem, experience = _shipped()
    domain = problem.domain
    out: dict[str, Any] = {"command": COMMAND, "experience": experience.description,
                           "sha256": (experience.provenance or {}).get("sha256"),
                           "runs": RUNS, "seed": SEED,
                           "tasks": {mode: _tasks(problem, experience, mode) for mode in MODES}}
    out["ranking"] = _ranking(problem, experience, RANK_K, WITHOUT, "assemble goal")
    fetch = load_problem(domain, os.path.join(os.path.dirname(domain.domain_path), "problems",
                                              FETCH_PROBLEM))
    out["fetch_ranking"] = _ranking(fetch, experience, FETCH_K, (), "fetch the large gear")
    return out


def exact_figures() -> dict[str, dict[str, list[float]]]:
    """The exact evaluator's figures alone (success probability, expected duration) for
    each semantics and task: what ``--exact`` prints (one Monte-Carlo run each, the rest of
    the measurement being the exact evaluator's)."""
    problem, experience = _shipped()
    return {mode: {text: [t["exact_success_probability"], t["exact_expected_duration"]]
                   for text, t in _tasks(problem, experience, mode, runs=1).items()}
            for mode in MODES}


def _tasks(problem: Any, experience: Any, mode: Any, runs: int = RUNS) -> dict[str, Any]:
    from selfassess.assess import assess
    from selfassess.domains.tasks import parse_task

    out = {}
    for text in TASKS:
        task = parse_task(text, problem)
        a = assess(problem, task.target, task.call.args, experience, runs=runs, seed=SEED,
                   exact=True, mode=mode).assessment
        assert a.exact is not None and a.duration is not None
        out[text] = {
            "success_probability": a.success_probability,
            "duration_mean": a.duration.mean,
            "duration_std": a.duration.std,
            "exact_success_probability": a.exact.success_probability,
            "exact_expected_duration": a.exact.expected_duration,
            "most_likely_failure": a.most_likely_failure.path
            if a.most_likely_failure else None,
        }
    return out


def _ranking(problem: Any, experience: Any, k: int, without: tuple[str, ...],
             task: str) -> dict[str, Any]:
    from selfassess.executive.rank import Options, rank
    from selfassess.planner.candidates import candidates
    from selfassess.planner.engines import engine_spec, prepare

    spec = engine_spec("pyperplan")
    prepared = prepare(problem, spec).without_actions(frozenset(without))
    found = candidates(problem, spec, prepared, k=k)
    ranking = rank(problem, list(found.plans), experience, opts=Options("success"),
                   runs=RANK_RUNS, seed=SEED, mode="strict", task=task,
                   planner={"engine": "pyperplan", "method": "eliminate"})
    return {"k": k, "runs": RANK_RUNS, "without": list(without), "plans": [
        {"steps": [f"{n}({', '.join(a)})" for n, a in e.candidate.steps],
         "score": e.score,
         "duration_mean": e.scored.assessment.duration.mean
         if e.scored.assessment.duration else None}
        for e in ranking.entries]}


def main() -> int:
    """Print the figures measured now; with --write, store them."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"write {STORED}")
    ap.add_argument("--exact", action="store_true",
                    help="print the exact evaluator's figures alone, as JSON")
    args = ap.parse_args()
    if args.exact:
        sys.stdout.write(json.dumps(exact_figures()) + "\n")
        return 0
    values = measure()
    text = json.dumps(values, indent=2) + "\n"
    if args.write:
        os.makedirs(os.path.dirname(STORED), exist_ok=True)
        with open(STORED, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
