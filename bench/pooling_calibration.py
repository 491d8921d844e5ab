"""Expected success under ``--pooling partial`` and ``--pooling none`` against the actual
runs of docs/measured/evaluation.md's Table III (seven tasks, 490 arena episodes, seeds (0, i)),
from
the embedded arena training: each task's expected P, and the pooled χ² of actual against
expected for each estimator.

    python bench/pooling_calibration.py [--runs 20000]

The actual counts are Table III's (docs/measured/evaluation.md), written here as the table gives
them.
"""

from __future__ import annotations

import argparse

from scipy.stats import chi2

ACTUAL = {  # task: (successes, runs), docs/measured/evaluation.md Table III
    "fetch(robot, largegear, caddy)": (89, 100),
    "assemble(robot, caddy)": (6, 100),
    "fetch(robot, screw1, caddy)": (26, 30),
    "fetch(robot, screw2, caddy)": (25, 30),
    "fetch(robot, smallgear, caddy)": (75, 100),
    "fetch(robot, gearboxtop, caddy)": (59, 100),
    "fetch(robot, gearboxbottom, caddy)": (21, 30),
}


def main() -> None:
    """Print the table and the two χ² side by side."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20_000)
    opts = ap.parse_args()
    from selfassess.assess import assess, load_experience
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.domains.tasks import parse_task
    from selfassess.executive.loading import load

    domain, problem = load(None, None)
    experience = load_experience("arena", domain)
    models = {p: LearnedModel(domain, experience.statistics, problem.objects, pooling=p)
              for p in ("none", "partial")}
    stat = {p: 0.0 for p in models}
    print(f"{'task':38} {'actual':>9} {'none':>7} {'partial':>8}")
    for task, (k, n) in ACTUAL.items():
        t = parse_task(task, problem)
        row = []
        for p, model in models.items():
            e = assess(problem, t.target, t.call.args, experience, runs=opts.runs, seed=0,
                       model=model).assessment.success_probability
            stat[p] += (k - n * e) ** 2 / (n * e * (1 - e))
            row.append(e)
        print(f"{task:38} {k:>3}/{n:<5} {row[0]:7.3f} {row[1]:8.3f}")
    df = len(ACTUAL)
    for p, x in stat.items():
        print(f"pooling {p:8}: χ² {x:6.2f} on {df} df, p = {chi2.sf(x, df):.3f}")


if __name__ == "__main__":
    main()
