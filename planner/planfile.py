"""The plan file format of the IPC planners and validators: one ``(action arg ...)`` a line.

Lines starting with ``;`` are comments (planners write their cost there: ``; cost = 7``).
Steps may be numbered, ``0: (pick a b)``, as unified-planning's and the IPC validators'
plans are; the numbers are read over. A plan becomes an
anonymous script whose success also requires the problem's goal at its end, so the assessor
treats plans and scripts alike.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from selfassess.domains.errors import Position, TaskError
from selfassess.domains.files import write_lines
from selfassess.domains.model import (
    TRUE,
    Call,
    Problem,
    Script,
    apply,
    binding_of,
    dnf_holds,
    dnf_str,
    ground_conj,
    ground_dnf,
)
from selfassess.domains.tasks import ground_call

NUMBERED = re.compile(r"^\s*\d+(\.\d+)?\s*:")  # a step number: "0: (pick a b)"


@dataclass(frozen=True)
class Plan:
    """A sequence of ground primitive actions, with where each step was read."""

    steps: tuple[Call, ...]
    source: str


def read_plan(path: str, problem: Problem) -> Plan:
    """Read a plan file; every step must be a primitive action of the domain."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise TaskError(f"cannot read plan file: {exc.strerror}", Position(path, 1, 1)) from exc
    steps: list[Call] = []
    for i, raw in enumerate(lines, start=1):
        text = NUMBERED.sub("", raw.split(";", 1)[0]).strip()
        if not text:
            continue
        col = raw.index(text) + 1
        pos = Position(path, i, col)
        if not (text.startswith("(") and text.endswith(")")):
            raise TaskError(f"a plan step is '(action arg ...)', found '{text}'", pos)
        parts = text[1:-1].split()
        if not parts:
            raise TaskError("empty plan step '()'", pos)
        task = ground_call(parts[0], parts[1:], problem, Position(path, i, col + 1))
        if task.call.name not in problem.domain.actions:
            raise TaskError(f"'{task.call.name}' is a script; a plan lists primitive actions: "
                            f"{', '.join(sorted(problem.domain.actions))}", pos)
        steps.append(Call(task.call.name, task.call.args, pos))
    if not steps:
        raise TaskError("the plan file has no steps", Position(path, 1, 1))
    return Plan(tuple(steps), path)


def write_plan(plan: Plan, path: str, *, cost: int | None = None) -> None:
    """Write a plan in the common format with its ``; cost = N`` line (``cost``: under the
    domain's own action costs; None: unit cost, the number of steps), atomically (no
    half-written file on a crash)."""
    lines = [f"({' '.join((step.name, *step.args))})\n" for step in plan.steps]
    lines.append(f"; cost = {len(plan.steps)} (unit cost)\n" if cost is None else
                 f"; cost = {cost}\n")
    write_lines(path, lines, "the plan")


def check_plan(plan: Plan, problem: Problem) -> None:
    """Check that each step is applicable in the deterministic model (all effects succeed),
    and that the goal holds at the end; the error names the first bad step."""
    domain = problem.domain
    state = problem.init
    for n, step in enumerate(plan.steps, start=1):
        action = domain.actions[step.name]
        b = binding_of(action.params, step.args)
        if not dnf_holds(ground_dnf(action.pre, b), state):
            raise TaskError(f"step {n} {step} is not applicable: its pre-condition "
                            f"{dnf_str(ground_dnf(action.pre, b))} does not hold", step.pos)
        if not dnf_holds(ground_dnf(action.operating, b), state):
            raise TaskError(f"step {n} {step} is not applicable: its operating condition "
                            f"{dnf_str(ground_dnf(action.operating, b))} does not hold",
                            step.pos)
        state = apply(state, ground_conj(action.effects, b))
    if not dnf_holds(problem.goal, state):
        raise TaskError(f"the plan ends without reaching the goal {dnf_str(problem.goal)}",
                        Position(plan.source, len(plan.steps), 1))


def plan_script(plan: Plan, problem: Problem) -> Script:
    """The plan as an anonymous script whose success requires the problem's goal."""
    name = f"plan:{os.path.basename(plan.source)}"
    return Script(name, (), TRUE, TRUE, (), (), plan.steps, len(plan.steps) + 1, None,
                  Position(plan.source, 1, 1), goal=problem.goal)
