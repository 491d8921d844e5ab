"""Per IPC domain of tests/data/ipc: time of `selfassess check`, of `selfassess plan -k 3`
with each planner, and the plans found (docs/guides/planning.md). Run: python bench/bench_ipc.py"""

from __future__ import annotations

import glob
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
IPC = os.path.join(HERE, "..", "tests", "data", "ipc")
PLANNERS = ("pyperplan", "fast-downward")


def run(args: list[str]) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    command = [sys.executable, "-c", "from selfassess.cli.main import main; main()", *args]
    r = subprocess.run(command, capture_output=True, text=True, timeout=900)
    return time.perf_counter() - t0, r.returncode, r.stdout + r.stderr


def main() -> None:
    print("| domain | problem | check (s) | " +
          " | ".join(f"plan -k 3, {p} (s) | plans" for p in PLANNERS) + " |")
    print("|---|---|---|" + "---|---|" * len(PLANNERS))
    for d in sorted(glob.glob(os.path.join(IPC, "*", ""))):
        files = sorted(glob.glob(d + "*.pddl"))
        domain = next(f for f in files if "domain" in os.path.basename(f))
        for prob in (f for f in files if f != domain):
            row = [os.path.basename(d[:-1]), os.path.basename(prob)]
            t, rc, _ = run(["check", "--domain", domain, "--problem", prob])
            row.append(f"{t:.1f}" + ("" if rc == 0 else f" (exit {rc})"))
            for p in PLANNERS:
                extra = ["--grounder", "engine"] if "tidybot" in d else []
                t, rc, out = run(["plan", "--domain", domain, "--problem", prob, "-k", "3",
                                  "--planner", p, "--db", "default", *extra])
                n = out.split(" plan(s)", 1)[0].rsplit("\n", 1)[-1] if rc == 0 else \
                    f"exit {rc}"
                row += [f"{t:.1f}", n]
            print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
