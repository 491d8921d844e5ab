"""A quick scan of a domain's and a problem's names, to check a task before anything heavy.

Reading a domain properly goes through unified-planning, whose import alone takes seconds on
a loaded machine; a task with a misspelt object should not wait for it. :func:`scan` reads
the s-expressions of the domain file (its ``:types``, ``:constants`` and each ``:action``'s
``:parameters``), of the companion file (each ``:script``'s ``:parameters`` and the default
``:problem``) and of the problem file (its ``:objects``): the names a task is checked
against (:class:`selfassess.domains.tasks.Names`), so that a mistake gets the same line the
full reading gives (:func:`check_task`). Where a file is not what the scan expects, it
answers None and the caller reads the files the full way, whose errors are the ones of
record. On valid files the scan finds exactly the full reading's names (tests/test_names.py
holds them to each other on every bundled and test domain); on a broken one it may report a
mistake in the task before the full reading would report the file's.
"""

from __future__ import annotations

import os

from selfassess.domains import domain_files
from selfassess.domains.errors import DomainError
from selfassess.domains.formulas import parse_typed_list
from selfassess.domains.model import Param
from selfassess.domains.sexp import SExp, SList, Sym, parse_file
from selfassess.domains.tasks import Names, check_call, split_task


class _Undecided(Exception):
    """The file is not what the scan expects: let the full reading judge it."""


def scan(domain_path: str, problem_path: str | None) -> Names | None:
    """The names of the domain at ``domain_path`` (a directory or a .pddl file, as
    ``--domain`` takes it) and of ``problem_path`` (default: the companion's ``:problem``),
    or None when the scan cannot tell."""
    try:
        return _scan(domain_path, problem_path)
    except (_Undecided, DomainError, OSError, UnicodeDecodeError):
        return None


def _scan(domain_path: str, problem_path: str | None) -> Names:
    pddl, companion = domain_files(domain_path)
    body = _define(parse_file(pddl), "domain")
    types = _types(_sections(body, ":types"))
    constants = _typed(_sections(body, ":constants"), types)
    callables = {_name(s): _params(s, types) for s in _sections(body, ":action", many=True)}
    if companion is not None:
        extra = _define(parse_file(companion), "assessment")
        for s in _sections(extra, ":script", many=True):
            callables[_name(s)] = _params(s, types)
        if problem_path is None:
            problem_path = _default_problem(extra, companion)
    if problem_path is None:
        raise _Undecided("no problem")
    objects = _typed(_sections(_define(parse_file(problem_path), "problem"), ":objects"),
                     types)
    return Names(callables, {**dict(constants), **dict(objects)}, types)


def _define(nodes: list[SExp], kind: str) -> SList:
    """The sections of ``(define (KIND name) ...)``."""
    if len(nodes) != 1 or not isinstance(nodes[0], SList) or nodes[0].head() != "define":
        raise _Undecided(kind)
    head = nodes[0].items[1] if len(nodes[0].items) > 1 else None
    if not isinstance(head, SList) or head.head() != kind:
        raise _Undecided(kind)
    return SList(nodes[0].items[2:], nodes[0].pos, nodes[0].end)


def _sections(body: SList, key: str, *, many: bool = False) -> list[SList]:
    """The sections headed ``key``; at most one unless ``many``."""
    found = [s for s in body.items if isinstance(s, SList) and s.head() == key]
    if not many and len(found) > 1:
        raise _Undecided(key)
    return found


def _rest(section: SList) -> SList:
    """A section without its head: ``(:objects a b - t)`` → ``(a b - t)``."""
    return SList(section.items[1:], section.pos, section.end)


def _types(sections: list[SList]) -> dict[str, str | None]:
    if not sections:
        return {}
    names = {i.lower for i in sections[0].items[1:] if isinstance(i, Sym) and i.text != "-"}
    pairs = parse_typed_list(_rest(sections[0]), variables=False,
                             types=dict.fromkeys(names), what="':types'")
    return {s.lower: None if t == "object" else t for s, t in pairs}


def _pairs(node: SList, types: dict[str, str | None], *,
           variables: bool) -> list[tuple[str, str]]:
    """A typed list (``a b - t``), lower case."""
    return [(s.lower, t) for s, t in
            parse_typed_list(node, variables=variables, types=types, what="a typed list")]


def _typed(sections: list[SList], types: dict[str, str | None]) -> list[tuple[str, str]]:
    return _pairs(_rest(sections[0]), types, variables=False) if sections else []


def _name(section: SList) -> str:
    name = section.items[1] if len(section.items) > 1 else None
    if not isinstance(name, Sym):
        raise _Undecided("a nameless section")
    return name.lower


def _params(section: SList, types: dict[str, str | None]) -> tuple[Param, ...]:
    """The ``:parameters`` list of an action or a script (none: no parameters)."""
    items = section.items
    for i, item in enumerate(items[:-1]):
        if isinstance(item, Sym) and item.lower == ":parameters":
            plist = items[i + 1]
            if not isinstance(plist, SList):
                raise _Undecided(":parameters")
            return tuple(Param(n, t) for n, t in _pairs(plist, types, variables=True))
    return ()


def _default_problem(companion: SList, path: str) -> str | None:
    found = _sections(companion, ":problem")
    if not found:
        return None
    name = found[0].items[1] if len(found[0].items) == 2 else None
    if not isinstance(name, Sym):
        raise _Undecided(":problem")
    return os.path.join(os.path.dirname(path), name.text.strip('"'))


def check_task(text: str, domain_path: str, problem_path: str | None, *,
               source: str = "<task>") -> None:
    """Raise the :class:`TaskError` the full check would raise for the task ``text`` when a
    scan of the files can tell (see :func:`scan`); return when it finds none, or cannot
    tell."""
    names = scan(domain_path, problem_path)
    if names is not None:
        name, args, pos = split_task(text, source)
        check_call(name, args, names, pos)
