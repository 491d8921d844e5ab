"""Tasks in the paper's notation, ``fetch(robot, largegear, caddy)``, checked and grounded."""

from __future__ import annotations

import re
from dataclasses import dataclass

from selfassess.domains.errors import Position, TaskError, choices
from selfassess.domains.model import Action, Call, Param, Problem, Script

_TASK = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\((.*)\))?\s*$")


@dataclass(frozen=True)
class Task:
    """A ground call of an action or script, ready to assess."""

    call: Call
    target: Action | Script

    def __str__(self) -> str:
        return str(self.call)


def parse_task(text: str, problem: Problem, *, source: str = "<task>") -> Task:
    """Read ``name(arg, ...)`` (or ``(name arg ...)``) and check it against the problem."""
    stripped = text.strip()
    if stripped.startswith("("):
        inner = stripped[1:-1] if stripped.endswith(")") else stripped[1:]
        parts = inner.split()
        name, args = (parts[0], parts[1:]) if parts else ("", [])
    else:
        m = _TASK.match(text)
        if not m:
            raise TaskError(f"cannot read task '{text}'; write it as name(arg, ...), e.g. "
                            "fetch(robot, largegear, caddy)", Position(source, 1, 1))
        name = m.group(1)
        args = [a.strip() for a in m.group(2).split(",")] if m.group(2) else []
        if any(not a for a in args):
            raise TaskError(f"empty argument in task '{text}'", Position(source, 1, 1))
    col = max(text.find(name), 0) + 1
    return ground_call(name, args, problem, Position(source, 1, col))


def ground_call(name: str, args: list[str], problem: Problem, pos: Position) -> Task:
    """Check a call's name, arity, objects and types against the problem's domain."""
    domain = problem.domain
    key = name.lower()
    target: Action | Script | None = domain.actions.get(key) or domain.scripts.get(key)
    if target is None:
        raise TaskError(f"unknown action or script '{name}'; valid: "
                        f"{choices(domain.callables())}", pos)
    params: tuple[Param, ...] = target.params
    if len(args) != len(params):
        raise TaskError(f"'{key}' takes {len(params)} argument(s) "
                        f"({', '.join(p.name + ' - ' + p.type for p in params)}), "
                        f"given {len(args)}", pos)
    lowered = [a.lower() for a in args]
    for arg, param in zip(lowered, params, strict=True):
        if arg not in problem.objects:
            raise TaskError(f"unknown object '{arg}'; objects of type {param.type}: "
                            f"{choices(objects_of(problem, param.type))}", pos)
        if not domain.is_subtype(problem.objects[arg], param.type):
            raise TaskError(f"type mismatch: '{arg}' is a {problem.objects[arg]}, but "
                            f"argument {param.name} of '{key}' must be a {param.type}; "
                            f"valid: {choices(objects_of(problem, param.type))}", pos)
    return Task(Call(key, tuple(lowered), pos), target)


def objects_of(problem: Problem, typ: str) -> list[str]:
    """Objects of the problem (constants included) that may stand where ``typ`` is asked."""
    return sorted(o for o, t in problem.objects.items() if problem.domain.is_subtype(t, typ))
