"""The candidate plans a job chooses between: the one function the CLI's ``plan``, ``rank`` and
``run``, the replanner and the public API's :func:`selfassess.plan_candidates` call.

It checks the actions to plan without, prepares the problem for the engine (from the cache
when it was prepared before, without loading unified-planning's engines), learns the
risk-aware costs only where ``optimize`` asks for them, and finds up to ``k`` plans that
differ in what the robot does (docs/guides/planning.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

from selfassess.domains.errors import PlanningError, choices
from selfassess.domains.files import portable
from selfassess.domains.model import Problem

if TYPE_CHECKING:
    from selfassess.assess.experience.loading import Experience
    from selfassess.assess.model.pooling import Pooling
    from selfassess.planner.candidates import Candidates

Method: TypeAlias = Literal["eliminate", "topk", "diverse"]
Optimize: TypeAlias = Literal["none", "reliability", "time"]
Grounder: TypeAlias = Literal["auto", "up_grounder", "fast-downward-grounder", "engine"]
METHODS: tuple[Method, ...] = ("eliminate", "topk", "diverse")
OPTIMIZE: tuple[Optimize, ...] = ("none", "reliability", "time")
GROUNDERS: tuple[Grounder, ...] = ("auto", "up_grounder", "fast-downward-grounder", "engine")
# Where experience comes from, everywhere the executive and the API take it: an experience
# already read, a database file or PostgreSQL URL, an embedded experience by name
# ("default", "arena", "standin"), or None for the default.
Source: TypeAlias = "Experience | str | os.PathLike[str] | None"


def experience_of(source: Source, problem_or_domain: Any) -> Experience:
    """The experience ``source`` names, read for the domain (of a problem) it is for."""
    from selfassess.assess.experience.loading import Experience, load_experience

    if isinstance(source, Experience):
        return source
    domain = getattr(problem_or_domain, "domain", problem_or_domain)
    return load_experience(os.fspath(source) if source is not None else None, domain)


@dataclass(frozen=True)
class PlannerChoice:
    """What the user chose of the planner: the engine, its options (``KEY=VALUE``), the
    grounder."""

    name: str = "pyperplan"
    options: tuple[str, ...] = ()
    grounder: Grounder = "auto"


@dataclass(frozen=True)
class Planned:
    """The candidates, the planner's account of the search (engine, method, status,
    searches, seconds, duplicates dropped, costs it could not estimate, notes), and the
    experience they were planned with (None where planning needed none)."""

    candidates: Candidates
    account: dict[str, Any] = field(default_factory=dict)
    experience: Experience | None = None

    def found(self, problem: Problem) -> Planned:
        """This, or the error that says why no plan was found."""
        from selfassess.planner.engines import no_plan

        if not self.candidates.plans:
            raise no_plan(f"planner '{self.account['engine']}' found no plan for "
                          f"{portable(problem.path)}: unified-planning status "
                          f"{self.candidates.status}", self.candidates.status)
        return self


def check_without(problem: Problem, without: Iterable[str]) -> frozenset[str]:
    """The domain actions to plan without, checked against the domain."""
    names = frozenset(w.lower() for w in without)
    unknown = sorted(names - set(problem.domain.actions))
    if unknown:
        raise PlanningError(f"unknown action '{unknown[0]}' to plan without; actions: "
                            f"{choices(problem.domain.actions)}")
    return names


def plan_candidates(problem: Problem, *, k: int = 5, planner: str | PlannerChoice = "pyperplan",
                    method: Method = "eliminate", optimize: Optimize = "none",
                    timeout: float = 60.0, without: Iterable[str] = (),
                    experience: Source = None, pooling: Pooling = "partial",
                    notes: Callable[[str], None] | None = None) -> Planned:
    """Up to ``k`` candidate plans for the problem's goal. ``experience`` is read only where
    the costs need it (``optimize``), so planning alone reads none and a database that is
    named and missing does not stop it. What was done differently from the usual (a
    grounder that failed) is given to ``notes`` and kept in the account's ``notes``;
    ``pooling`` is how the costs' model is learned."""
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.executive.costs import action_costs
    from selfassess.planner.candidates import candidates
    from selfassess.planner.engines import (
        cached_prepared,
        engine_spec,
        known_spec,
        parse_options,
        prepare_cached,
    )

    names = check_without(problem, without)
    choice = planner if isinstance(planner, PlannerChoice) else PlannerChoice(planner)
    flags = {"costs": optimize != "none", "topk": method == "topk",
             "options": parse_options(choice.options)}
    read = experience_of(experience, problem) if optimize != "none" else None
    # A problem prepared before is taken from the cache without loading unified-planning's
    # engines (seconds); otherwise the engine is checked and the problem prepared.
    spec = known_spec(choice.name, **flags)  # type: ignore[arg-type]
    prepared = cached_prepared(problem, spec, split_disjuncts=optimize != "none",
                               grounder=choice.grounder) if spec is not None else None
    if prepared is None:
        spec = engine_spec(choice.name, **flags)  # type: ignore[arg-type]
        prepared = prepare_cached(problem, spec, split_disjuncts=optimize != "none",
                                  grounder=choice.grounder)
    assert spec is not None
    for note in prepared.notes:
        if notes is not None:
            notes(note)
    if names:
        prepared = prepared.without_actions(names)
    costs = None
    unestimated: tuple[str, ...] = ()
    if read is not None:
        if prepared.lifted is not None:
            raise PlanningError("risk-aware costs (--optimize) belong to ground actions: give "
                                "a --grounder that grounds the problem")
        model = LearnedModel(problem.domain, read.statistics, problem.objects, pooling=pooling)
        c = action_costs(prepared, model, optimize)
        costs, unestimated = c.costs, c.unestimated
    found = candidates(problem, spec, prepared, k=k, method=method, timeout=timeout,
                       costs=costs)
    account = {"engine": choice.name, "method": method, "optimize": optimize,
               "status": found.status, "searches": found.searches,
               "seconds": round(found.seconds, 3), "duplicates_dropped": found.duplicates,
               "unestimated_costs": list(unestimated), "without": sorted(names),
               "notes": list(prepared.notes)}
    return Planned(found, account, read)


def write_plans(found: Candidates, out_dir: str, planner: str) -> list[str]:
    """Each candidate as ``OUT_DIR/plan-N.plan`` in the common plan format, with its cost;
    returns the files."""
    from selfassess.planner import write_plan
    from selfassess.planner.engines import to_plan

    os.makedirs(out_dir, exist_ok=True)
    out = []
    for i, (c, cost) in enumerate(zip(found.plans, found.costs, strict=True), start=1):
        path = os.path.join(out_dir, f"plan-{i}.plan")
        write_plan(to_plan(c.steps, planner), path, cost=cost)
        out.append(path)
    return out
