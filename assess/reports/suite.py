"""A calibration suite: a fixed list of tasks and plans, each with its problem, its number of
actual runs and its seed (``selfassess evaluate --suite NAME|FILE``; docs/measured/evaluation.md).

A suite is a JSON file (``selfassess.suite/1``). The suites shipped with selfassess are in
``assess/data/suites/``, named by their file's stem; a plan's path is relative to the suite
file, a problem's to the domain's directory (as ``domain.assess`` names its problem).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from importlib import resources
from typing import Any

from selfassess.domains.errors import Position, TaskError, choices
from selfassess.domains.files import portable

SCHEMA = "selfassess.suite/1"


@dataclass(frozen=True)
class Entry:
    """One task or plan of a suite: what it runs, on which problem, how often, seeded how."""

    name: str
    task: str | None
    plan: str | None  # absolute path of the plan file
    plan_as_written: str | None  # as the suite names it: the label, whatever the install
    problem: str  # relative to the domain's directory
    runs: int
    seed: int
    mode: str
    what: str

    @property
    def label(self) -> str:
        """What reports call it: the task, or ``plan FILE`` as the suite names the file."""
        return self.task if self.task is not None else f"plan {self.plan_as_written}"


@dataclass(frozen=True)
class Suite:
    """A calibration suite as read from its file."""

    name: str
    path: str
    description: str
    seed_block: tuple[int, int]
    seeds_why: str
    entries: tuple[Entry, ...]

    @property
    def runs(self) -> int:
        """The actual runs of every entry, added up."""
        return sum(e.runs for e in self.entries)


def shipped() -> dict[str, str]:
    """The suites shipped with selfassess: name → file."""
    folder = resources.files("selfassess.assess") / "data" / "suites"
    return {f.name.removesuffix(".json"): str(f) for f in folder.iterdir()
            if f.name.endswith(".json")}


def find_suite(name_or_path: str) -> str:
    """The suite file ``name_or_path`` names: a file, or the name of a shipped suite."""
    if os.path.isfile(name_or_path):
        return name_or_path
    known = shipped()
    if name_or_path in known:
        return known[name_or_path]
    raise TaskError(f"no suite '{name_or_path}': it is not a file, and the shipped suites are "
                    f"{choices(known)}")


def _entry(raw: dict[str, Any], base: str) -> Entry:
    plan = raw.get("plan")
    return Entry(raw["name"], raw.get("task"),
                 os.path.normpath(os.path.join(base, plan)) if plan else None, plan,
                 raw["problem"], raw["runs"], raw["seed"], raw.get("mode", "strict"),
                 raw.get("what", ""))


def _check(suite: Suite, where: Position, training_seed: int | None) -> None:
    """What the schema cannot say: names and seeds unique, seeds in the suite's block and
    none the training's, every plan file there."""
    lo, hi = suite.seed_block
    for i, e in enumerate(suite.entries):
        for other in suite.entries[:i]:
            for kind, mine, theirs in (("name", e.name, other.name),
                                       ("seed", e.seed, other.seed)):
                if mine == theirs:
                    raise TaskError(f"entries '{other.name}' and '{e.name}' share the "
                                    f"{kind} {mine}; each entry needs its own", where)
        if not lo <= e.seed <= hi:
            raise TaskError(f"entry '{e.name}': seed {e.seed} is outside the suite's seed "
                            f"block {lo}–{hi}", where)
        if e.seed == training_seed:
            raise TaskError(f"entry '{e.name}': seed {e.seed} is the embedded training's "
                            "seed; evaluation seeds must be disjoint from it", where)
        if e.plan is not None and not os.path.isfile(e.plan):
            raise TaskError(f"entry '{e.name}': no plan file {e.plan}", where)


def training_seed() -> int | None:
    """The seed of the embedded arena training (its provenance), which a suite must avoid."""
    data = resources.files("selfassess.assess") / "data" / "arena_experience.json"
    seed = json.loads(data.read_text(encoding="utf-8")).get("seed")
    return seed if isinstance(seed, int) else None


def load_suite(name_or_path: str) -> Suite:
    """Read and check a suite (a file, or a shipped suite's name)."""
    from selfassess import schemas

    path = find_suite(name_or_path)
    where = Position(path, 1, 1)
    try:
        with open(path, encoding="utf-8") as f:
            raw = schemas.loads(f.read())
    except OSError as exc:
        raise TaskError(f"cannot read the suite: {exc.strerror}", where) from exc
    except json.JSONDecodeError as exc:
        raise TaskError(f"not JSON: {exc.msg}", Position(path, exc.lineno, exc.colno)) from exc
    except ValueError as exc:
        raise TaskError(str(exc), where) from exc
    schemas.validate(SCHEMA, raw, where)
    base = os.path.dirname(os.path.abspath(path))
    block = raw["seed_block"]
    suite = Suite(raw["name"], path, raw["description"], (block["first"], block["last"]),
                  block["why"], tuple(_entry(e, base) for e in raw["entries"]))
    _check(suite, where, training_seed())
    return suite


RESULT_SCHEMA = "selfassess.suite-evaluation/1"
SLOPE_TARGET = (0.9, 1.1)
CHI2_ALPHA = 0.05


def row(entry: Entry, evaluation: dict[str, Any], planned: int) -> dict[str, Any]:
    """One entry of the suite's summary, from its evaluation (``selfassess.evaluation/1``):
    expected against actual with their intervals, and the failure-location distance against
    its noise floor's 95th percentile."""
    exp, act = evaluation["expected"], evaluation["actual"]
    n = act["runs"]
    noise = evaluation.get("noise")
    tv = evaluation["failure_location_tv"]
    tv95 = noise["tv_95"] if noise else None
    post = exp.get("posterior")
    return {"name": entry.name, "task": entry.label, "problem": entry.problem,
            "mode": entry.mode, "seed": entry.seed, "planned_runs": planned,
            "expected_success": exp["success_probability"],
            "expected_interval": exp["success_interval"],
            "posterior_interval": post["success_interval"] if post else None,
            "runs": n, "successes": round(act["success_probability"] * n),
            "actual_success": act["success_probability"],
            "actual_interval": act["success_interval"],
            "expected_inside_actual_interval": evaluation["expected_inside_actual_interval"],
            "failure_location_tv": tv, "tv_noise_95": tv95,
            "tv_within_noise": None if tv95 is None else tv <= tv95}


def summary(suite: Suite, rows: list[dict[str, Any]], cap: int | None) -> dict[str, Any]:
    """The suite's calibration (``selfassess.suite-evaluation/1``): its entries' rows, the
    pooled measures (:func:`selfassess.assess.reports.calibration.calibration`) and the targets."""
    from selfassess.assess.reports.calibration import Group, calibration

    pooled = calibration([Group(r["expected_success"], r["runs"], r["successes"])
                          for r in rows])
    slope, p_value = pooled["logistic"]["slope"], pooled["chi2"]["p_value"]
    tvs = [r["tv_within_noise"] for r in rows]
    targets = {
        "chi2_p_above_0_05": None if p_value is None else p_value > CHI2_ALPHA,
        "slope_inside_0_9_1_1": None if slope is None
        else SLOPE_TARGET[0] <= slope <= SLOPE_TARGET[1],
        "every_expected_inside_actual_interval":
            all(r["expected_inside_actual_interval"] for r in rows),
        "every_tv_within_noise": None if None in tvs else all(tvs),
    }
    return {"schema": RESULT_SCHEMA, "suite": suite.name, "suite_file": portable(suite.path),
            "description": suite.description,
            "seed_block": {"first": suite.seed_block[0], "last": suite.seed_block[1],
                           "why": suite.seeds_why},
            "runs_cap": cap,
            "complete": all(r["runs"] == e.runs for r, e in
                            zip(rows, suite.entries, strict=True)),
            "entries": rows, "pooled": pooled, "targets": targets}
