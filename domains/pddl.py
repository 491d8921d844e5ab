"""Reading PDDL domain and problem files.

unified-planning's ``PDDLReader`` is the reader of record; before it runs, the file is checked
here token by token so that a mistake is reported at its ``file:line:col`` with the valid
choices (unified-planning reports neither for most semantic errors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from selfassess.domains.errors import DomainError, Position
from selfassess.domains.formulas import (
    Signature,
    dnf_of,
    parse_typed_list,
    read_atom,
    read_conjunction,
    read_formula,
)
from selfassess.domains.model import Atom, Conj, Param
from selfassess.domains.sexp import SExp, SList, Sym, describe, keyword_sections, parse_file

REQUIREMENTS = (":strips", ":typing", ":negative-preconditions", ":disjunctive-preconditions")


@dataclass(frozen=True)
class PddlAction:
    """An action as checked in the file: its parameters, effects and where it stands."""

    name: str
    params: tuple[Param, ...]
    effects: Conj
    pos: Position


@dataclass(frozen=True)
class PddlDomain:
    """What the domain file declares, checked, plus unified-planning's reading of it."""

    name: str
    signature: Signature
    actions: dict[str, PddlAction]
    preconditions: dict[str, Any]
    up_problem: Any


def _define(nodes: list[SExp], path: str, kind: str) -> tuple[str, SList]:
    """Find ``(define (KIND name) ...)`` and return the name and the define list."""
    if len(nodes) != 1 or not isinstance(nodes[0], SList) or nodes[0].head() != "define":
        pos = nodes[0].pos if nodes else Position(path, 1, 1)
        raise DomainError(f"expected one '(define ({kind} NAME) ...)'", pos)
    node = nodes[0]
    if len(node.items) < 2 or not isinstance(node.items[1], SList) \
            or node.items[1].head() != kind or len(node.items[1].items) != 2 \
            or not isinstance(node.items[1].items[1], Sym):
        raise DomainError(f"expected '({kind} NAME)' after 'define'", node.pos)
    name = node.items[1].items[1]
    assert isinstance(name, Sym)
    return name.lower, node


def _sections(node: SList, allowed: tuple[str, ...]) -> list[tuple[str, SList]]:
    out: list[tuple[str, SList]] = []
    for item in node.items[2:]:
        head = item.head() if isinstance(item, SList) else None
        if head not in allowed:
            raise DomainError(
                f"unexpected {describe(item)}; valid sections: {', '.join(allowed)}", item.pos
            )
        assert isinstance(item, SList) and head is not None
        out.append((head, item))
    return out


def _sub(node: SList) -> SList:
    return SList(node.items[1:], node.pos, node.end)


def read_domain_file(path: str) -> PddlDomain:
    """Check a PDDL domain file and read it with unified-planning."""
    name, node = _define(parse_file(path), path, "domain")
    types: dict[str, str | None] = {}
    constants: dict[str, str] = {}
    predicates: dict[str, tuple[Param, ...]] = {}
    action_nodes: list[SList] = []
    allowed = (":requirements", ":types", ":constants", ":predicates", ":action")
    for head, sec in _sections(node, allowed):
        if head == ":requirements":
            _check_requirements(sec)
        elif head == ":types":
            types = _read_types(sec)
        elif head == ":constants":
            constants = {s.lower: t for s, t in
                         parse_typed_list(_sub(sec), variables=False, types=types,
                                          what="':constants'")}
        elif head == ":predicates":
            predicates = _read_predicates(sec, types)
        else:
            action_nodes.append(sec)
    sig = Signature(types, predicates, constants)
    actions: dict[str, PddlAction] = {}
    for sec in action_nodes:
        act = _read_action(sec, sig)
        if act.name in actions:
            raise DomainError(f"action '{act.name}' is defined twice", act.pos)
        actions[act.name] = act
    up_problem = _up_read(path, None)
    pre = {a.name.lower(): _and(up_problem, a.preconditions) for a in up_problem.actions}
    return PddlDomain(name, sig, actions, pre, up_problem)


def _up_read(domain_path: str, problem_path: str | None) -> Any:
    from unified_planning.io import PDDLReader

    try:
        return PDDLReader().parse_problem(domain_path, problem_path)
    except Exception as exc:  # unified-planning raises many unrelated types; keep the message
        where = problem_path or domain_path
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DomainError(f"unified-planning could not read this file: {msg}",
                          Position(where, 1, 1)) from exc


def _and(up_problem: Any, exps: list[Any]) -> Any:
    return up_problem.environment.expression_manager.And(exps)


def _check_requirements(sec: SList) -> None:
    for item in sec.items[1:]:
        if not isinstance(item, Sym) or item.lower not in REQUIREMENTS:
            raise DomainError(
                f"unsupported requirement {describe(item)}; supported: "
                + ", ".join(REQUIREMENTS),
                item.pos,
            )


def _read_types(sec: SList) -> dict[str, str | None]:
    # Types may name their parent before the parent is listed, so collect names first.
    names: set[str] = set()
    for item in sec.items[1:]:
        if isinstance(item, Sym) and item.text != "-":
            names.add(item.lower)
    pairs = parse_typed_list(_sub(sec), variables=False, types=dict.fromkeys(names),
                             what="':types'")
    types: dict[str, str | None] = {}
    for sym, parent in pairs:
        if sym.lower == parent:
            raise DomainError(f"type '{sym.text}' is declared as its own parent", sym.pos)
        types[sym.lower] = None if parent == "object" else parent
    return types


def _read_predicates(sec: SList, types: dict[str, str | None]) -> dict[str, tuple[Param, ...]]:
    out: dict[str, tuple[Param, ...]] = {}
    for item in sec.items[1:]:
        if not isinstance(item, SList) or not item.items or not isinstance(item.items[0], Sym):
            raise DomainError(f"expected a predicate declaration '(name ?x - type ...)', "
                              f"found {describe(item)}", item.pos)
        head = item.items[0]
        assert isinstance(head, Sym)
        if head.lower in out:
            raise DomainError(f"predicate '{head.text}' is declared twice", head.pos)
        pairs = parse_typed_list(_sub(item), variables=True, types=types,
                                 what=f"predicate '{head.text}'")
        out[head.lower] = tuple(Param(s.lower, t) for s, t in pairs)
    return out


def _read_action(sec: SList, sig: Signature) -> PddlAction:
    if len(sec.items) < 2 or not isinstance(sec.items[1], Sym):
        raise DomainError("expected '(:action NAME ...)'", sec.pos)
    name_sym = sec.items[1]
    assert isinstance(name_sym, Sym)
    keys = keyword_sections(sec, 2, {":parameters": "", ":precondition": "", ":effect": ""})
    params: tuple[Param, ...] = ()
    if ":parameters" in keys:
        plist = keys[":parameters"][1]
        if not isinstance(plist, SList):
            raise DomainError("':parameters' takes a list such as (?a - agent)", plist.pos)
        params = tuple(Param(s.lower, t) for s, t in
                       parse_typed_list(plist, variables=True, types=sig.types,
                                        what=f"the parameters of '{name_sym.text}'"))
    scope = {p.name: p.type for p in params}
    if ":precondition" in keys:
        read_formula(keys[":precondition"][1], scope, sig)
    effects: Conj = ()
    if ":effect" in keys:
        effects = read_conjunction(keys[":effect"][1], scope, sig,
                                   what=f"the effect of '{name_sym.text}'")
    return PddlAction(name_sym.lower, params, effects, name_sym.pos)


@dataclass(frozen=True)
class PddlProblem:
    """What a problem file declares, checked, plus unified-planning's reading of it."""

    name: str
    objects: dict[str, str]
    init: frozenset[Atom]
    goal: Any
    up_problem: Any


def read_problem_file(path: str, domain_path: str, domain_name: str,
                      sig: Signature) -> PddlProblem:
    """Check a PDDL problem file against its domain's signature and read it."""
    name, node = _define(parse_file(path), path, "problem")
    objects = dict(sig.objects)
    init_nodes: list[SExp] = []
    goal_node: SExp | None = None
    allowed = (":domain", ":requirements", ":objects", ":init", ":goal")
    for head, sec in _sections(node, allowed):
        if head == ":domain":
            dsym = sec.items[1] if len(sec.items) == 2 else None
            if not isinstance(dsym, Sym) or dsym.lower != domain_name:
                raise DomainError(f"problem is for domain {describe(dsym or sec)}, but the "
                                  f"domain read is '{domain_name}'", (dsym or sec).pos)
        elif head == ":objects":
            for sym, typ in parse_typed_list(_sub(sec), variables=False, types=sig.types,
                                             what="':objects'"):
                if sym.lower in objects:
                    raise DomainError(f"object '{sym.text}' is already declared "
                                      "(objects and domain constants share one namespace)",
                                      sym.pos)
                objects[sym.lower] = typ
        elif head == ":init":
            init_nodes = list(sec.items[1:])
        elif head == ":goal":
            if len(sec.items) != 2:
                raise DomainError("':goal' takes one formula", sec.pos)
            goal_node = sec.items[1]
    psig = Signature(sig.types, sig.predicates, objects)
    init: set[Atom] = set()
    for item in init_nodes:
        if not isinstance(item, SList) or item.head() in (None, "not", "and", "="):
            raise DomainError(f"':init' lists ground atoms '(pred obj ...)', found "
                              f"{describe(item)}", item.pos)
        init.add(read_atom(item, {}, psig))
    if goal_node is None:
        raise DomainError("problem has no ':goal'", node.pos)
    read_formula(goal_node, {}, psig)
    up_problem = _up_read(domain_path, path)
    goal = dnf_of(_and(up_problem, list(up_problem.goals)), up_problem.environment)
    return PddlProblem(name, objects, frozenset(init), goal, up_problem)


def precondition_dnf(pddl: PddlDomain, action: str) -> Any:
    """The DNF of one action's precondition, by unified-planning's walker."""
    return dnf_of(pddl.preconditions[action], pddl.up_problem.environment)
