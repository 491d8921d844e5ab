"""The caddy on the tray: seeded episodes of the onboard actions in the Drake arena, and one
onboard episode's speed beside a fetch's.

    python bench/bench_onboard.py [--episodes 4] [--seed 2001] [--caddy-episodes 10]
                                  [--assembles 3] [--out DIR]

Runs, each as its own ``selfassess execute`` command (timed from outside, whole):

- per part, the plan load-caddy, goTo, find, openGripper, grasp, pickup, place-onboard,
  deliver-onboard (``--episodes`` episodes, ``--seed``);
- load-caddy then deliver-onboard alone (``--caddy-episodes``, seed + 2);
- ``assemble-onboard(robot, caddy)`` (``--assembles``, seed + 1);

then prints, for every action the episodes ran, how often it ran and failed, the failure
modes and its mean simulated duration; and, side by side in the same run, one onboard
episode of the large gear against ``fetch(robot, largegear, caddy)`` on the same seed:
simulated seconds, the episode's wall seconds, × real time, the whole command's seconds.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any

PARTS = ("screw1", "screw2", "smallgear", "largegear", "gearboxtop", "gearboxbottom")
EXE = os.path.join(os.path.dirname(sys.executable), "selfassess")


def plan_files(where: str, part: str | None) -> tuple[str, str]:
    """A plan (and its problem) that loads the caddy, fetches ``part`` into it on the tray
    (none: no part) and delivers it."""
    name = f"onboard-{part or 'caddy'}"
    steps = ["(load-caddy robot caddy)"]
    goal = "(on caddy inspection)"
    if part:
        steps += [f"(goTo robot {part} caddy)", f"(find robot {part})", "(openGripper robot)",
                  f"(grasp robot {part})", f"(pickup robot {part})",
                  f"(place-onboard robot {part} caddy)"]
        goal = f"(and (in {part} caddy) (on caddy inspection))"
    steps.append(f"(deliver-onboard robot caddy {part or 'caddy'})")
    plan, problem = os.path.join(where, f"{name}.plan"), os.path.join(where, f"{name}.pddl")
    with open(plan, "w", encoding="utf-8") as f:
        f.write("\n".join(steps) + "\n")
    with open(problem, "w", encoding="utf-8") as f:
        f.write(f"(define (problem {name}) (:domain fetchit)\n"
                "  (:objects robot - agent caddy - container)\n"
                "  (:init (at robot caddy) (hand-empty robot))\n"
                f"  (:goal {goal}))\n")
    return plan, problem


def execute(args: list[str], runs: str) -> tuple[list[dict[str, Any]], float]:
    """Run ``selfassess execute ARGS --save-runs RUNS``; its runs and the command's seconds."""
    t0 = time.perf_counter()
    subprocess.run([EXE, "execute", *args, "--save-runs", runs], check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    with open(runs, encoding="utf-8") as f:
        return [json.loads(line) for line in f], wall


def speed(args: list[str]) -> tuple[float, float, float]:
    """One episode's simulated and wall seconds (``--json``), and the whole command's."""
    t0 = time.perf_counter()
    done = subprocess.run([EXE, "execute", *args, "--json"], check=True, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    doc = json.loads(done.stdout)
    return float(doc["duration"]), float(doc["wall_seconds"]), wall


@dataclass
class Tally:
    """One action's episodes: how often it ran and failed, the failures' reasons, the
    simulated seconds it took."""

    ran: int = 0
    failed: int = 0
    reasons: collections.Counter[str] = field(default_factory=collections.Counter)
    durations: list[float] = field(default_factory=list)


def tally(runs: list[dict[str, Any]]) -> dict[str, Tally]:
    """Per action; a failed run's failing step is its last observation."""
    out: dict[str, Tally] = collections.defaultdict(Tally)
    for run in runs:
        obs = run["observations"]
        for k, o in enumerate(obs):
            row = out[o["action"]]
            row.ran += 1
            row.durations.append(float(o["duration"]))
            if not run["success"] and k == len(obs) - 1:
                row.failed += 1
                row.reasons[str(run["reason"]).removeprefix("success condition not met: ")] += 1
    return out


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--caddy-episodes", type=int, default=10)
    parser.add_argument("--assembles", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2001)
    parser.add_argument("--out", default=None, help="keep the runs here (default: a temp dir)")
    a = parser.parse_args()
    out = a.out or tempfile.mkdtemp(prefix="bench-onboard-")
    os.makedirs(out, exist_ok=True)
    runs: list[dict[str, Any]] = []
    for part in PARTS:
        plan, problem = plan_files(out, part)
        got, _ = execute(["--plan", plan, "--problem", problem, "--seed", str(a.seed),
                          "--episodes", str(a.episodes)], os.path.join(out, f"{part}.jsonl"))
        runs += got
    if a.caddy_episodes:
        plan, problem = plan_files(out, None)
        runs += execute(["--plan", plan, "--problem", problem, "--seed", str(a.seed + 2),
                         "--episodes", str(a.caddy_episodes)],
                        os.path.join(out, "caddy.jsonl"))[0]
    if a.assembles:
        runs += execute(["assemble-onboard(robot, caddy)", "--seed", str(a.seed + 1),
                         "--episodes", str(a.assembles)],
                        os.path.join(out, "assemble-onboard.jsonl"))[0]
    print(f"{len(runs)} episodes, {sum(bool(r['success']) for r in runs)} succeeded "
          f"(runs in {out})\n")
    print("| action | ran | failed | modes | simulated s (mean ± sd) |")
    print("|---|---:|---:|---|---:|")
    for action, t in sorted(tally(runs).items()):
        text = ", ".join(f"{m} {n}" for m, n in t.reasons.most_common())
        print(f"| {action} | {t.ran} | {t.failed} | {text} | {statistics.mean(t.durations):.1f}"
              f" ± {statistics.pstdev(t.durations):.1f} |")
    # Speed, side by side in one run: an onboard episode against the fetch it replaces.
    plan, problem = plan_files(out, "largegear")
    print(f"\n| episode (seed {a.seed}) | simulated s | episode wall s | × real time | "
          "command s |")
    print("|---|---:|---:|---:|---:|")
    for label, args in (("onboard plan, large gear", ["--plan", plan, "--problem", problem]),
                        ("fetch(robot, largegear, caddy)", ["fetch(robot, largegear, caddy)"])):
        sim, episode, wall = speed([*args, "--seed", str(a.seed)])
        print(f"| {label} | {sim:.1f} | {episode:.1f} | {sim / episode:.1f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
