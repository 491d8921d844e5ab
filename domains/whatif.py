"""What-if questions: a problem with its starting state changed.

"What if there were no small gear?", "what if the gripper were open?": the robot assesses a
task from a state it may never have been in. :func:`what_if` makes that state: atoms set
true or false (``pred(a, b)`` in the paper's notation, or PDDL's ``(pred a b)``), checked
against the domain's predicates and the problem's objects, and objects taken away with every
atom of the initial state (and literal of the goal) that mentions them. The statistics an
assessment simulates with are conditioned on the pre-condition disjuncts that hold, not on
the whole state (docs/reference/semantics.md), so they carry over to the changed state.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from selfassess.domains.errors import TaskError, choices
from selfassess.domains.model import Action, Atom, Call, Domain, Literal, Problem, Script

_PAPER = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\((.*)\))?\s*$")


@dataclass(frozen=True)
class WhatIf:
    """A problem changed by a what-if: the changed problem, the one it was made from, the
    objects taken away, and each change as text (``"without smallgear (removed 3 atoms)"``,
    ``"set gripper-open(robot)"``)."""

    problem: Problem
    base: Problem
    removed: Mapping[str, str]  # each object taken away -> the name that took it away
    changes: tuple[str, ...]

    @property
    def types(self) -> Mapping[str, str]:
        """The types of every object the experience may name: the base problem's. What the
        robot learned about an object's type stays learned when the object is taken away."""
        return self.base.objects


def read_atom(text: str) -> Atom:
    """``pred(a, b)`` or ``(pred a b)`` as an atom (names lower-cased); unchecked."""
    stripped = text.strip()
    if stripped.startswith("(") and stripped.endswith(")"):
        parts = stripped[1:-1].split()
        if not parts:
            raise TaskError(f"cannot read atom '{text}': it is empty")
        return Atom(parts[0].lower(), tuple(p.lower() for p in parts[1:]))
    m = _PAPER.match(stripped)
    if not m:
        raise TaskError(f"cannot read atom '{text}'; write it as pred(arg, ...) or "
                        "(pred arg ...)")
    inner = (m.group(2) or "").strip()
    args = tuple(a.strip().lower() for a in inner.split(",")) if inner else ()
    if any(not a for a in args):
        raise TaskError(f"cannot read atom '{text}': an argument is empty")
    return Atom(m.group(1).lower(), args)


def check_atom(atom: Atom, problem: Problem, verb: str,
               removed: Mapping[str, str] | None = None) -> None:
    """The atom must be of a predicate of the domain, with its arity, over objects of the
    problem whose types fit the predicate's parameters."""
    domain = problem.domain
    params = domain.predicates.get(atom.pred)
    if params is None:
        raise TaskError(f"cannot {verb} '{atom}': unknown predicate '{atom.pred}'; "
                        f"predicates of domain '{domain.name}': {choices(domain.predicates)}")
    if len(params) != len(atom.args):
        sig = ", ".join(f"{p.name} - {p.type}" for p in params)
        raise TaskError(f"cannot {verb} '{atom}': '{atom.pred}' takes {len(params)} "
                        f"argument(s) ({sig}), given {len(atom.args)}")
    for arg, param in zip(atom.args, params, strict=True):
        valid = choices(o for o, t in problem.objects.items()
                        if domain.is_subtype(t, param.type))
        typ = problem.objects.get(arg)
        if typ is None:
            gone = f" (taken away by 'without {removed[arg]}')" if removed and \
                arg in removed else ""
            raise TaskError(f"cannot {verb} '{atom}': unknown object '{arg}'{gone}; "
                            f"objects of type {param.type}: {valid}")
        if not domain.is_subtype(typ, param.type):
            raise TaskError(f"cannot {verb} '{atom}': '{arg}' is a {typ}, but argument "
                            f"{param.name} of '{atom.pred}' must be a {param.type}; "
                            f"valid: {valid}")


def objects_named(problem: Problem, name: str) -> list[str]:
    """The objects ``name`` stands for: the object of that name, else every object of the
    type of that name (and of its sub-types)."""
    key = name.strip().lower()
    domain = problem.domain
    if key in problem.objects:
        return [key]
    if key in domain.types or key == "object":
        found = sorted(o for o, t in problem.objects.items() if domain.is_subtype(t, key))
        if found:
            return found
        raise TaskError(f"cannot take away '{name}': the problem has no object of type "
                        f"'{key}'; objects: {choices(problem.objects)}")
    raise TaskError(f"cannot take away '{name}': no object or type of that name; objects: "
                    f"{choices(problem.objects)}; types: {choices(domain.types)}")


def what_if(problem: Problem, *, set: Iterable[str | Atom] = (),
            unset: Iterable[str | Atom] = (), without: Iterable[str] = ()) -> WhatIf:
    """``problem`` with its initial state changed: the objects (or types) in ``without``
    taken away with every atom of the initial state and literal of the goal that mentions
    them, then the atoms in ``unset`` made false and those in ``set`` made true. Each atom is
    checked against the domain and the changed problem's objects; a mistake raises a
    :class:`TaskError` naming the bad predicate or object and the valid ones."""
    init, goal, objects = problem.init, problem.goal, dict(problem.objects)
    removed: dict[str, str] = {}
    texts: list[str] = []
    for name in without:
        gone = [o for o in objects_named(problem, name) if o not in removed]
        removed.update((o, name.strip().lower()) for o in gone)
        dropped = frozenset(a for a in init if any(o in a.args for o in gone))
        kept_goal = tuple(tuple(lit for lit in c if not _mentions(lit, gone)) for c in goal)
        lits = sum(len(c) for c in goal) - sum(len(c) for c in kept_goal)
        init, goal = init - dropped, kept_goal
        for o in gone:
            del objects[o]
        what = name.strip().lower() if gone == [name.strip().lower()] else \
            f"{name.strip().lower()} ({', '.join(gone)})"
        texts.append(f"without {what} (removed {len(dropped)} atom"
                     f"{'' if len(dropped) == 1 else 's'}"
                     + (f" and {lits} goal literal{'' if lits == 1 else 's'})" if lits else ")"))
    changed = replace(problem, objects=objects, init=init, goal=goal, up_reading=None)
    ups = [_checked(a, changed, "set", removed) for a in set]
    downs = [_checked(a, changed, "unset", removed) for a in unset]
    both = sorted(map(str, frozenset(ups) & frozenset(downs)))
    if both:
        raise TaskError(f"cannot both set and unset '{both[0]}'")
    for atom in ups:
        texts.append(f"set {atom}" + (" (already true)" if atom in init else ""))
    for atom in downs:
        texts.append(f"unset {atom}" + ("" if atom in init else " (already false)"))
    init = (init - frozenset(downs)) | frozenset(ups)
    return WhatIf(replace(changed, init=init), problem, removed, tuple(texts))


def _checked(atom: str | Atom, problem: Problem, verb: str, removed: Mapping[str, str]
             ) -> Atom:
    parsed = atom if isinstance(atom, Atom) else read_atom(atom)
    check_atom(parsed, problem, verb, removed)
    return parsed


def _mentions(lit: Literal, objects: Sequence[str]) -> bool:
    return any(o in lit.atom.args for o in objects)


def objects_used(domain: Domain, target: Action | Script, args: tuple[str, ...]
                 ) -> frozenset[str]:
    """The objects a call may touch: its arguments, and every constant of the domain that
    the effects, failure modes and bodies it may run mention, or that its pre-condition
    requires in every disjunct. A constant that only some disjuncts mention is a case the
    pre-condition tells apart (place's "the caddy holds no part yet" names every part): a
    world without that object is one more such case, not a call it cannot make."""
    used = set(args)
    seen: set[str] = set()
    todo: list[Action | Script] = [target]
    while todo:
        t = todo.pop()
        if t.name in seen:
            continue
        seen.add(t.name)
        used.update(_constants(domain, t))
        if isinstance(t, Script):
            for step in t.body:
                if isinstance(step, Call):
                    used.update(a for a in step.args if not a.startswith("?"))
                    todo.append(domain.actions.get(step.name) or domain.scripts[step.name])
    return frozenset(used)


def _constants(domain: Domain, t: Action | Script) -> set[str]:
    lits: list[Literal] = [lit for dnf in (t.pre, t.operating) for lit in _in_every(dnf)]
    lits += [lit for f in t.failures for lit in f.literals]
    lits += list(t.effects if isinstance(t, Action) else t.effect)
    return {a for lit in lits for a in lit.atom.args if a in domain.constants}


def _in_every(dnf: Sequence[Sequence[Literal]]) -> list[Literal]:
    """The literals every disjunct of ``dnf`` has, in the first disjunct's order."""
    if not dnf:
        return []
    rest = [set(c) for c in dnf[1:]]
    return [lit for lit in dnf[0] if all(lit in c for c in rest)]


def check_uses(wi: WhatIf, target: Action | Script, args: tuple[str, ...], label: str) -> None:
    """A task may not need an object the what-if took away: the error names it."""
    needed = sorted(objects_used(wi.base.domain, target, args) & wi.removed.keys())
    if needed:
        raise TaskError(f"{label} needs {needed[0]}, which 'without {wi.removed[needed[0]]}' "
                        "takes away; assess a task that does not use it")
