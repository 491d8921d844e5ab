"""unified-planning's objects in and out: a ``Problem`` read as ours, a ``SequentialPlan`` as
our plan steps.

Everything selfassess knows about a domain comes through its PDDL reader, which checks each
file token by token and reports mistakes at ``file:line:col``. A unified-planning problem is
therefore written as PDDL files and read back, so that it gets the same checks and the
planners (some read the files again) find it on disk.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from typing import Any

from selfassess.domains import load_domain, load_problem
from selfassess.domains.errors import DomainError, Position, TaskError
from selfassess.domains.model import Call, Dnf, Domain, Literal, Problem
from selfassess.domains.tasks import ground_call
from selfassess.planner.planfile import Plan

PLAN_SOURCE = "<SequentialPlan>"


def problem_from_up(up_problem: Any, domain: Domain | None = None, *,
                    directory: str | os.PathLike[str] | None = None) -> Problem:
    """Read a unified-planning ``Problem`` as a selfassess :class:`Problem`.

    Without ``domain``, the problem brings its own domain (its types, fluents and actions),
    written by unified-planning's ``PDDLWriter``; it has no companion, so each action succeeds
    or fails as a whole (docs/guides/companion.md). With ``domain`` (one loaded with its companion,
    such as the bundled FetchIt!), the problem must be a problem of that domain: its objects,
    initial state and goal are written as a problem of it, and the domain's success groups,
    failure modes, priors and scripts apply.

    The files go to ``directory`` (kept), or to a temporary directory removed when the
    process exits: the problem's ``path`` names them.
    """
    where = _directory(directory)
    problem_path = os.path.join(where, "problem.pddl")
    if domain is None:
        from unified_planning.io import PDDLWriter

        writer = PDDLWriter(up_problem)
        try:
            domain_text, problem_text = writer.get_domain(), writer.get_problem()
        except Exception as exc:  # unified-planning's own errors: many unrelated types
            raise DomainError(f"unified-planning cannot write problem '{up_problem.name}' as "
                              f"PDDL: {str(exc).splitlines()[0] if str(exc) else exc!r}"
                              ) from exc
        _write(os.path.join(where, "domain.pddl"), domain_text)
        _write(problem_path, problem_text)
        domain = load_domain(where)
    else:
        _write(problem_path, problem_pddl(up_problem, domain))
    return load_problem(domain, problem_path)


def problem_pddl(up_problem: Any, domain: Domain) -> str:
    """The PDDL text of a unified-planning problem as a problem of ``domain``.

    unified-planning's writer names the domain after the problem and declares as objects
    the domain's constants that its actions do not mention; this text names ``domain`` and
    leaves its constants to it, so that its companion applies.
    """
    objects = [f"{o.name.lower()} - {o.type.name.lower()}" for o in up_problem.all_objects
               if o.name.lower() not in domain.constants]
    init = []
    for fluent, value in up_problem.initial_values.items():
        if not value.is_bool_constant():
            raise DomainError(f"fluent '{fluent}' of problem '{up_problem.name}' is not "
                              "Boolean; selfassess reads STRIPS problems")
        if value.bool_constant_value():
            init.append(_atom(fluent.fluent().name, fluent.args))
    from selfassess.domains.formulas import dnf_of

    env = up_problem.environment
    goal = dnf_of(env.expression_manager.And(list(up_problem.goals)), env)
    name = (up_problem.name or "problem").lower()
    return (f"(define (problem {name}) (:domain {domain.name})\n"
            f"  (:objects {' '.join(objects)})\n"
            f"  (:init {' '.join(init)})\n"
            f"  (:goal {_goal(goal)}))\n")


def plan_from_up(up_plan: Any, problem: Problem) -> Plan:
    """A unified-planning ``SequentialPlan`` as a :class:`Plan` of ``problem``: each action
    instance checked against the domain (name, arity, objects and their types)."""
    from unified_planning.plans import SequentialPlan

    if not isinstance(up_plan, SequentialPlan):
        raise TaskError(f"a plan to assess is a unified-planning SequentialPlan, not a "
                        f"{type(up_plan).__name__}; convert it with "
                        "plan.convert_to(PlanKind.SEQUENTIAL_PLAN, problem)")
    steps: list[Call] = []
    for i, instance in enumerate(up_plan.actions, start=1):
        pos = Position(PLAN_SOURCE, i, 1)
        args = [_object_name(p) for p in instance.actual_parameters]
        task = ground_call(instance.action.name, args, problem, pos)
        if task.call.name not in problem.domain.actions:
            raise TaskError(f"'{task.call.name}' is a script; a plan lists primitive actions",
                            pos)
        steps.append(task.call)
    if not steps:
        raise TaskError("the plan has no steps", Position(PLAN_SOURCE, 1, 1))
    return Plan(tuple(steps), PLAN_SOURCE)


def _object_name(param: Any) -> str:
    return str(param.object().name) if param.is_object_exp() else str(param)


def _atom(pred: str, args: Any) -> str:
    return f"({' '.join([pred.lower(), *(_object_name(a).lower() for a in args)])})"


def _goal(dnf: Dnf) -> str:
    def literal(lit: Literal) -> str:
        atom = f"({' '.join((lit.atom.pred, *lit.atom.args))})"
        return atom if lit.positive else f"(not {atom})"

    conjs = [f"(and {' '.join(map(literal, conj))})" for conj in dnf]
    return conjs[0] if len(conjs) == 1 else f"(or {' '.join(conjs)})"


def _directory(directory: str | os.PathLike[str] | None) -> str:
    if directory is not None:
        os.makedirs(directory, exist_ok=True)
        return os.fspath(directory)
    # Kept while the process lives: a problem's path and its domain's are read again by
    # some planners (forbiditerative's diverse planner).
    made = tempfile.mkdtemp(prefix="selfassess-up-")
    atexit.register(shutil.rmtree, made, ignore_errors=True)
    return made


def _write(path: str, text: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
