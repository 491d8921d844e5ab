"""Assessing a task or a plan, in a problem or in a what-if of it, and answering a question
in the paper's words: the calls ``selfassess assess``, ``ask`` and ``report`` and the public
API's :func:`selfassess.assess_task`, :func:`selfassess.assess_plan` and
:func:`selfassess.ask` share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from selfassess.domains.model import Problem
from selfassess.domains.tasks import Task, script_task
from selfassess.domains.whatif import WhatIf, check_uses, what_if
from selfassess.executive.candidates import Source, experience_of

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import Mode
    from selfassess.assess.model.pooling import Pooling
    from selfassess.assess.registry import EngineName
    from selfassess.assess.reports.report import Assessment
    from selfassess.assess.scoring import Scored
    from selfassess.planner.planfile import Plan


def assess_in(problem: Problem | WhatIf, task: Task, *, label: str | None = None,
              experience: Source = None, runs: int = 1000, seed: int = 0,
              mode: Mode = "strict", exact: bool = False, engine: EngineName = "vector",
              posterior_draws: int = 0, pooling: Pooling = "partial",
              progress: Callable[[int], None] | None = None) -> Scored:
    """Assess ``task`` from the problem's initial state; in a what-if, the task is the one
    read in the problem it was made from, assessed in the changed problem, and the
    assessment says what was changed."""
    from selfassess.assess import assess
    from selfassess.assess.model.learned import LearnedModel

    changed = problem if isinstance(problem, WhatIf) else None
    base = changed.base if changed is not None else problem
    assert isinstance(base, Problem)
    read = experience_of(experience, base)
    model = None
    if changed is not None:
        check_uses(changed, task.target, task.call.args, label or str(task))
        # The experience is learned with the types it was gathered with
        # (docs/reference/semantics.md).
        model = LearnedModel(base.domain, read.statistics, changed.types, pooling=pooling)
    scored = assess(changed.problem if changed is not None else base, task.target,
                    task.call.args, read, runs=runs, seed=seed, mode=mode, exact=exact,
                    label=label, progress=progress, engine=engine,
                    posterior_draws=posterior_draws, model=model, pooling=pooling)
    if changed is None:
        return scored
    return replace(scored, assessment=replace(scored.assessment, what_if=changed.changes))


def plan_in(problem: Problem | WhatIf, plan: Plan) -> tuple[Task, str]:
    """A plan as the task that runs it, and its label: checked in the problem (the one a
    what-if was made from), run in the what-if's."""
    from selfassess.planner import check_plan, plan_script

    base = problem.base if isinstance(problem, WhatIf) else problem
    check_plan(plan, base)
    script = plan_script(plan, problem.problem if isinstance(problem, WhatIf) else problem)
    return script_task(script), f"plan {plan.source} ({len(plan.steps)} steps)"


def changed(problem: Problem, set_atoms: Any = (), unset: Any = (),
            without: Any = ()) -> Problem | WhatIf:
    """The problem, or a what-if of it when anything is to be changed."""
    if not (set_atoms or unset or without):
        return problem
    return what_if(problem, set=set_atoms, unset=unset, without=without)


@dataclass(frozen=True)
class Answer:
    """A question answered: what kind of question it was, the task understood, the answer
    in sentences, and the assessment it was read from."""

    question: str
    kind: str
    task: str
    text: str
    what_if: tuple[str, ...]
    assessment: Assessment

    def to_json(self) -> dict[str, Any]:
        """``selfassess.answer/1`` (docs/reference/json.md)."""
        return {"schema": "selfassess.answer/1", "question": self.question, "kind": self.kind,
                "task": self.task, "answer": self.text, "what_if": list(self.what_if),
                "assessment": self.assessment.to_json()}


def ask(problem: Problem, question: str, *, set_atoms: Any = (), unset: Any = (),
        without: Any = (), experience: Source = None, runs: int = 1000, seed: int = 0,
        mode: Mode = "strict", exact: bool = False, engine: EngineName = "vector",
        posterior_draws: int = 0, pooling: Pooling = "partial",
        progress: Callable[[int], None] | None = None) -> Answer:
    """Answer ``question`` ("How likely am I to fetch the large gear?", "What if there were
    no small gear, ...?") from an assessment of the task it names; ``set_atoms``,
    ``unset`` and ``without`` change the starting state further."""
    from selfassess.executive.ask import answer, parse_question

    q = parse_question(question, problem)
    where = changed(problem, (*q.set_atoms, *set_atoms), (*q.unset_atoms, *unset),
                    (*q.without, *without))
    scored = assess_in(where, q.task, experience=experience, runs=runs, seed=seed, mode=mode,
                       exact=exact, engine=engine, posterior_draws=posterior_draws,
                       pooling=pooling, progress=progress)
    return Answer(question, q.kind, str(q.task), answer(q, scored.assessment),
                  where.changes if isinstance(where, WhatIf) else (), scored.assessment)
