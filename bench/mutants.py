"""Mutation test of what the engines share: small deliberate bugs, one at a time, and which
tests catch them.

    python bench/mutants.py [--only NAME ...] [--tests FILE ...] [-x]

The three engines are held to each other, so a bug in one of them fails many tests; the learned
model (assess/model/learned.py) and the intervals (assess/reports/intervals.py) are shared by all
three, where agreement catches nothing. Each mutation in ``MUTANTS`` replaces an exact piece of
source text. For each, the import package is laid out afresh in a temporary directory (the source
folders as pyproject.toml maps them), the mutation is applied to that copy only, so that a crash
never leaves a mutant in the working tree, and the test files run against it (``-p
no:cacheprovider``, the copy first on the import path). Without ``-x`` every test runs and the
failures are counted; ``-x`` stops at the first, for a quick caught/survived.

A mutation whose text is no longer in the source is reported ``stale``: update its text
when the code it mutates moves. Run by hand, like the benchmarks: it is CPU-heavy (the
default test files take about 1.5 minutes a mutant on one core); docs/measured/testing.md gives the
last table.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ("tests/test_learning.py", "tests/test_pooling.py", "tests/test_stats.py",
         "tests/test_regression.py")
LEARNING = "assess/model/learned.py"


@dataclass(frozen=True)
class Mutant:
    """One deliberate bug: in ``path``, every ``old`` becomes ``new``."""

    name: str
    what: str
    path: str
    edits: tuple[tuple[str, str], ...]


MUTANTS = (
    Mutant("classify-first-mode", "a failed group always gets its first declared mode",
           LEARNING, (("                if conj_holds(ground_conj(f.literals, b), after):\n"
                       "                    mode = f.name\n",
                       "                if True:\n"
                       "                    mode = f.name\n"),)),
    Mutant("durations-from-success", "every outcome's durations are the successes'",
           LEARNING, (("return _empirical(counts.durations[label])",
                       "return _empirical(counts.durations['success'] "
                       "if len(counts.durations.get('success', _NONE)) "
                       "else counts.durations[label])"),)),
    Mutant("wilson-z-1", "Wilson intervals at z = 1 instead of 1.96",
           "assess/reports/intervals.py", (("Z95 = 1.959963984540054", "Z95 = 1.0"),)),
    Mutant("pool-pi-sets", "all sets of holding disjuncts pooled into one key",
           LEARNING, (("(action.name, sg.args, piset)", "(action.name, sg.args, frozenset())"),
                      ("(action.name, self._types(sg.args), piset)",
                       "(action.name, self._types(sg.args), frozenset())"),
                      ("self._ground.get((action.name, args, piset))",
                       "self._ground.get((action.name, args, frozenset()))"),
                      ("self._typed.get((action.name, self._types(args), piset))",
                       "self._typed.get((action.name, self._types(args), frozenset()))"))),
    Mutant("prior-ignored", "the declared prior's pseudo-counts replaced by Beta(1, 1)",
           LEARNING, (("a0 = action.prior.success * action.prior.weight\n"
                       "            b0 = (1 - action.prior.success) * action.prior.weight",
                       "a0 = b0 = 1.0"),)),
    Mutant("success-mle", "the posterior mean replaced by k / n",
           LEARNING, (("out.append((counts.success[gi] + a0) / (counts.n + a0 + b0))",
                       "out.append(counts.success[gi] / counts.n)"),)),
    Mutant("no-typed-backoff", "no back-off to arguments of the same types",
           LEARNING, (("elif typed is not None and typed.n:", "elif False:"),)),
    Mutant("no-typed-durations", "no back-off to the typed key's durations of an outcome",
           LEARNING, (("and len(typed.durations.get(label, _NONE)):", "and False:"),)),
    Mutant("uniform-modes", "failure modes uniform over those seen, not by frequency",
           LEARNING, (("return [(m, c / total) for m, c in items]",
                       "return [(m, 1 / len(items)) for m, c in items]"),)),
    Mutant("label-last-group", "an outcome named by the last failed group, not the first",
           LEARNING, (("for g_ok, mode, name in zip(ok, modes, names, strict=True):",
                       "for g_ok, mode, name in reversed(list(zip(ok, modes, names, "
                       "strict=True))):"),)),
    Mutant("groups-share-counts", "every group's successes counted on the first group",
           LEARNING, (("counts.success[gi] += sg.n", "counts.success[0] += sg.n"),)),
    # Partial pooling (the default estimator; assess/model/pooling.py).
    Mutant("pooled-no-shrinkage", "partial pooling's success rates never shrink to the parent",
           LEARNING, (("        if up is None or kappa is None:\n            return a0, b0, None",
                       "        if True:\n            return a0, b0, None"),)),
    Mutant("pooled-modes-own-only", "partial pooling's failure modes never borrow",
           LEARNING, (("lam = self._lambda(action, gi, level) if up is not None else None",
                       "lam = None"),)),
    Mutant("pooled-durations-own-only", "partial pooling's durations never mix in the parent",
           LEARNING, (("kd = self._duration_kappa(action, label, level)", "kd = None"),)),
    Mutant("pooled-only-child-borrows", "a parent's only key shrinks toward its own data",
           LEARNING, (("while (up := self._parent(level, key)) is not None and "
                       "self._child_count(*up) == 1:", "while False:"),)),
)


def layout(dest: Path) -> Path:
    """The import package ``selfassess`` laid out under ``dest`` from the source folders, as
    pyproject.toml's package-dir maps them; the folder to put on the import path."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        dirs = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    site = dest / "site"
    for package, folder in sorted(dirs.items()):  # "selfassess" before its sub-packages
        shutil.copytree(ROOT / folder, site / package.replace(".", "/"), dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__"))
    return site


def apply(site: Path, mutant: Mutant) -> bool:
    """Apply ``mutant`` to the copy under ``site``; False if its text is not there."""
    target = site / "selfassess" / mutant.path
    text = target.read_text(encoding="utf-8")
    for old, new in mutant.edits:
        if old not in text:
            return False
        text = text.replace(old, new)
    target.write_text(text, encoding="utf-8")
    return True


def run_tests(site: Path, tests: list[str], stop: bool) -> tuple[int, list[str], str]:
    """pytest's exit status, the failing tests and the summary line, against ``site``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(site), *filter(None, [os.environ.get("PYTHONPATH")])])}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfE",
           *(["-x"] if stop else []), *tests]
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    failed = re.findall(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", r.stdout, re.M)
    lines = r.stdout.strip().splitlines()
    return r.returncode, failed, lines[-1].strip("= ") if lines else r.stderr[-200:]


def imported_from(site: Path) -> str:
    """Where the copy's ``selfassess`` is imported from (it must be the copy)."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-c", "import selfassess.assess.model.learned as m; "
                           "print(m.__file__)"], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


def main() -> int:
    """Run the baseline, then each mutant; print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these mutants only")
    ap.add_argument("--tests", nargs="+", default=list(TESTS), help="test files to run")
    ap.add_argument("-x", action="store_true", help="stop each run at its first failure")
    args = ap.parse_args()
    known = {m.name: m for m in MUTANTS}
    if bad := sorted(set(args.only or ()) - set(known)):
        ap.error(f"unknown mutant {', '.join(bad)}; valid: {', '.join(known)}")
    chosen = [known[n] for n in args.only] if args.only else list(MUTANTS)
    with tempfile.TemporaryDirectory(prefix="selfassess-mutants-") as tmp:
        site = layout(Path(tmp) / "clean")
        if not imported_from(site).startswith(str(site)):
            print("the copy is not what imports: is selfassess installed non-editable?")
            return 2
        code, failed, summary = run_tests(site, args.tests, args.x)
        if code != 0:
            print(f"the unmutated suite does not pass ({summary}): {', '.join(failed)}")
            return 2
        print(f"baseline: {summary}\n")
        print("| mutant | what | result | tests failing |")
        print("|---|---|---|---|")
        survivors, caught_by = 0, {}
        for m in chosen:
            site = layout(Path(tmp) / m.name)
            if not apply(site, m):
                print(f"| {m.name} | {m.what} | stale: its text is not in {m.path} | |")
                survivors += 1
                continue
            code, failed, summary = run_tests(site, args.tests, args.x)
            caught = code != 0
            survivors += not caught
            count = f"{len(failed)}{'+' if args.x else ''}" if caught else "0"
            caught_by[m.name] = failed or [summary]
            print(f"| {m.name} | {m.what} | {'caught' if caught else 'SURVIVED'} | {count} |",
                  flush=True)
            shutil.rmtree(site.parent)
    print()
    for name, failed in caught_by.items():
        print(f"{name}: {', '.join(f.split('::', 1)[-1] for f in failed) or 'nothing'}")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
