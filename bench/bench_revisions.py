"""What a user waits for, this tree against an earlier revision, in the same run.

    python bench/bench_revisions.py REV [--repeat 7]

installs REV (a git revision) and the working tree, each as a user's install would lay it
out (``pip install --no-deps --target``), and times whole commands from the shell against
each, alternating the two, after a warm-up run of each (the cache filled): ``--help``, an
assessment, a mistake in the input, and ``rank -k 3``. It prints the medians side by side
with their ratio; the machine's load is printed too, since the ratio is what compares.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMANDS = {
    "--help": ["--help"],
    "assess TASK": ["assess", "fetch(robot, largegear, caddy)"],
    "a misspelt object": ["assess", "fetch(robot, bolt, caddy)"],
    "rank -k 3": ["rank", "-k", "3"],
}


def install(source: str, target: str) -> None:
    """``source`` (a folder with pyproject.toml) laid out in ``target`` as pip installs it."""
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    target, source], check=True, capture_output=True)


def timed(target: str, argv: list[str]) -> float:
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    env["PYTHONPATH"] = target  # before the editable install's finder
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "selfassess", *argv], env=env, capture_output=True)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the git revision to compare with (the baseline)")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tree = os.path.join(tmp, "baseline-tree")
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "-q", "--detach", tree,
                        args.rev], check=True)
        try:
            install(tree, os.path.join(tmp, "baseline"))
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", tree],
                           check=True)
        install(ROOT, os.path.join(tmp, "now"))
        sides = {"baseline": os.path.join(tmp, "baseline"), "now": os.path.join(tmp, "now")}
        print(f"{args.rev} against the working tree; load average "
              f"{os.getloadavg()[0]:.2f}; medians of {args.repeat}")
        print(f"{'command':<20} {args.rev[:12]:>12} {'now':>9} {'ratio':>6}")
        for name, argv in COMMANDS.items():
            for target in sides.values():
                timed(target, argv)  # warm: the cache filled for each
            times: dict[str, list[float]] = {side: [] for side in sides}
            for _ in range(args.repeat):
                for side, target in sides.items():
                    times[side].append(timed(target, argv))
            base, now = (statistics.median(times[s]) for s in ("baseline", "now"))
            print(f"{name:<20} {base:>10.3f} s {now:>7.3f} s {now / base:>6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
