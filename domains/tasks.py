"""Tasks in the paper's notation, ``fetch(robot, largegear, caddy)``, checked and grounded."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from selfassess.domains.errors import Position, TaskError, choices
from selfassess.domains.model import Action, Call, Param, Problem, Script, ancestors

_TASK = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\((.*)\))?\s*$")


@dataclass(frozen=True)
class Task:
    """A ground call of an action or script, ready to assess."""

    call: Call
    target: Action | Script

    def __str__(self) -> str:
        return str(self.call)


def script_task(script: Script) -> Task:
    """A script (a plan's, made by :func:`selfassess.planner.plan_script`) as the task that
    runs it: the one way a plan becomes a task."""
    return Task(Call(script.name, (), script.pos), script)


@dataclass(frozen=True)
class Names:
    """What a call's names are checked against: each action's and script's parameters, the
    problem's objects (constants included) with their types, and the type hierarchy. A
    problem gives them (:meth:`of`), and so does a quick scan of the files
    (:mod:`selfassess.domains.names`), so both check a task with the same words."""

    callables: Mapping[str, tuple[Param, ...]]
    objects: Mapping[str, str]
    types: Mapping[str, str | None]

    @classmethod
    def of(cls, problem: Problem) -> Names:
        """The names of a problem that has been read."""
        d = problem.domain
        params = {n: a.params for n, a in d.actions.items()}
        params.update({n: s.params for n, s in d.scripts.items()})
        return cls(params, problem.objects, d.types)

    def objects_of(self, typ: str) -> list[str]:
        """Objects that may stand where ``typ`` is asked, sorted."""
        return sorted(o for o, t in self.objects.items() if self.is_subtype(t, typ))

    def is_subtype(self, typ: str, of: str) -> bool:
        """Whether an object of type ``typ`` may stand where ``of`` is expected."""
        return of == "object" or of in ancestors(self.types, typ)


def split_task(text: str, source: str = "<task>") -> tuple[str, list[str], Position]:
    """Read ``name(arg, ...)`` (or ``(name arg ...)``) into its name, its arguments and the
    name's position; nothing is checked against a domain yet."""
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
    return name, args, Position(source, 1, max(text.find(name), 0) + 1)


def parse_task(text: str, problem: Problem, *, source: str = "<task>") -> Task:
    """Read ``name(arg, ...)`` (or ``(name arg ...)``) and check it against the problem."""
    name, args, pos = split_task(text, source)
    return ground_call(name, args, problem, pos)


def check_call(name: str, args: list[str], names: Names, pos: Position) -> tuple[str, ...]:
    """Check a call's name, arity, objects and types; returns its arguments, lower case."""
    key = name.lower()
    params = names.callables.get(key)
    if params is None:
        raise TaskError(f"unknown action or script '{name}'; valid: "
                        f"{choices(names.callables)}", pos)
    if len(args) != len(params):
        raise TaskError(f"'{key}' takes {len(params)} argument(s) "
                        f"({', '.join(p.name + ' - ' + p.type for p in params)}), "
                        f"given {len(args)}", pos)
    lowered = tuple(a.lower() for a in args)
    for arg, param in zip(lowered, params, strict=True):
        if arg not in names.objects:
            raise TaskError(f"unknown object '{arg}'; objects of type {param.type}: "
                            f"{choices(names.objects_of(param.type))}", pos)
        if not names.is_subtype(names.objects[arg], param.type):
            raise TaskError(f"type mismatch: '{arg}' is a {names.objects[arg]}, but "
                            f"argument {param.name} of '{key}' must be a {param.type}; "
                            f"valid: {choices(names.objects_of(param.type))}", pos)
    return lowered


def ground_call(name: str, args: list[str], problem: Problem, pos: Position) -> Task:
    """Check a call's name, arity, objects and types against the problem's domain."""
    lowered = check_call(name, args, Names.of(problem), pos)
    key = name.lower()
    target: Action | Script = problem.domain.actions.get(key) or problem.domain.scripts[key]
    return Task(Call(key, lowered, pos), target)


def objects_of(problem: Problem, typ: str) -> list[str]:
    """Objects of the problem (constants included) that may stand where ``typ`` is asked."""
    return Names.of(problem).objects_of(typ)
