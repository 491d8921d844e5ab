"""Planning from where the robot is: the problem with its initial state replaced by an observed
state, and the best plan from there to the problem's goal.

When a step fails, or the rest of a plan is assessed too unlikely to succeed, the executive
plans again from the state it observed (:func:`problem_at`), ranks the candidates with the
assessor from that state (:func:`best_from`), and continues with the best on the same world.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.domains.errors import PlanningError
from selfassess.domains.model import Atom, Problem


def problem_at(problem: Problem, state: frozenset[Atom]) -> Problem:
    """``problem`` with its initial state replaced by ``state`` (same objects, same goal),
    unified-planning's problem included: a clone with the initial value of every atom that
    differs set, so that the planner (which reads ``up_problem``) starts from ``state``."""
    if problem.up_problem is None:
        raise PlanningError(f"problem '{problem.name}' has no unified-planning problem to "
                            "plan from")
    up = problem.up_problem.clone()
    fluents = {f.name.lower(): f for f in up.fluents}
    objects = {o.name.lower(): o for o in up.all_objects}
    for atom in sorted(problem.init ^ state, key=str):
        fluent = fluents.get(atom.pred)
        if fluent is None:
            raise PlanningError(f"the state holds '{atom}', but the problem has no predicate "
                                f"'{atom.pred}'")
        missing = [a for a in atom.args if a not in objects]
        if missing:
            raise PlanningError(f"the state holds '{atom}', but the problem has no object "
                                f"'{missing[0]}'")
        up.set_initial_value(fluent(*(objects[a] for a in atom.args)), atom in state)
    return replace(problem, init=state, up_reading=up)


@dataclass(frozen=True)
class Replanner:
    """How plans are found and chosen from an observed state: ``k`` candidates from
    ``planner`` without the actions in ``without``, assessed with ``runs`` Monte-Carlo runs
    from the experience at ``db`` and ranked by P(success)."""

    db: str | None
    planner: str = "pyperplan"
    k: int = 5
    without: frozenset[str] = frozenset()
    runs: int = 10_000
    seed: int = 0
    mode: str = "strict"
    timeout: float = 60.0
    pooling: Pooling = DEFAULT_POOLING


@dataclass(frozen=True)
class Choice:
    """The outcome of a replan: ``status`` ``"found"`` with the best plan's steps and its
    assessed P(success), or ``"none"`` with the reason no plan was found."""

    status: str
    steps: tuple[tuple[str, tuple[str, ...]], ...] = ()
    success_probability: float = 0.0
    candidates: int = 0
    reason: str | None = None


def best_from(problem: Problem, state: frozenset[Atom], how: Replanner, *,
              label: str) -> Choice:
    """The best plan from ``state`` to ``problem``'s goal, ranked by the assessor from that
    state; ``label`` names the ranking (e.g. ``"replan 1"``)."""
    from selfassess.assess import load_experience
    from selfassess.executive.candidates import plan_candidates
    from selfassess.executive.rank import Options, rank

    here = problem_at(problem, state)
    try:
        planned = plan_candidates(here, k=how.k, planner=how.planner, timeout=how.timeout,
                                  without=how.without).found(here)
    except PlanningError as exc:
        return Choice("none", reason=str(exc))
    experience = load_experience(how.db, problem.domain)
    found = planned.candidates
    ranking = rank(here, list(found.plans), experience, opts=Options("success"),
                   runs=how.runs, seed=how.seed, mode=_mode(how.mode), task=label,
                   planner=planned.account, pooling=how.pooling)
    best = ranking.entries[0]
    return Choice("found", tuple(best.candidate.steps),
                  best.scored.assessment.success_probability, len(found.plans))


def _mode(mode: str) -> Any:
    # The assessor's Mode is a Literal; the options checked it already.
    return mode
