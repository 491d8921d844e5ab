"""Reading PDDL domain and problem files.

unified-planning's ``PDDLReader`` is the reader of record: what it reads is read, and the
domain's signature, effects, initial state and goal are taken from its reading. When it
refuses a file, the file is checked here token by token (:mod:`selfassess.domains.pddl_check`)
so that the mistake is reported at its ``file:line:col`` with the valid choices; when that
check finds nothing, unified-planning's own message is reported at the file.

What unified-planning reads but the assessor cannot take (quantified or numeric conditions,
conditional effects) is refused with the position of the construct. Numeric effects such as
``(increase (total-cost) 1)`` are not STRIPS literals: the assessor leaves them out, and the
planners see them in unified-planning's problem (its ``:metric``).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from selfassess.domains.errors import DomainError, Position
from selfassess.domains.formulas import Signature, arg_name, dnf_of
from selfassess.domains.model import Atom, Conj, Literal, Param
from selfassess.domains.pddl_check import check_domain, check_problem, first_symbol
from selfassess.domains.sexp import SExp, SList, Sym, parse_file


@dataclass(frozen=True)
class PddlAction:
    """An action as read: its parameters, its STRIPS effects and where it stands."""

    name: str
    params: tuple[Param, ...]
    effects: Conj
    pos: Position


@dataclass(frozen=True)
class PddlDomain:
    """What the domain file declares, as unified-planning read it."""

    name: str
    signature: Signature
    actions: dict[str, PddlAction]
    preconditions: dict[str, Any]
    up_problem: Any
    functions: tuple[str, ...] = ()


@dataclass(frozen=True)
class PddlProblem:
    """What a problem file declares, as unified-planning read it."""

    name: str
    objects: dict[str, str]
    init: frozenset[Atom]
    goal: Any
    up_problem: Any


def up_environment() -> Any:
    """unified-planning's environment, set up once for reading PDDL: no credits banner, and
    names shared by a type and an object allowed (PDDL keeps them in separate name spaces;
    IPC's tidybot has a type and an object both called ``cart``)."""
    # Not unified_planning.shortcuts: it imports every engine's package (seconds).
    from unified_planning.environment import get_environment

    env = get_environment()
    env.credits_stream = None
    env.error_used_name = False
    return env


def _up_read(domain_path: str, problem_path: str | None) -> Any:
    """unified-planning's reading, or the exception it raised."""
    from unified_planning.io import PDDLReader

    env = up_environment()
    with warnings.catch_warnings():
        # With error_used_name off, unified-planning warns instead of raising for a shared
        # name: PDDL allows it, so the warning says nothing to act on.
        warnings.filterwarnings("ignore", message="Name .* already defined")
        return PDDLReader(env).parse_problem(domain_path, problem_path)


@dataclass(frozen=True)
class UpSource:
    """The texts unified-planning reads a domain (and one of its problems) from: what a
    domain or problem taken from the cache is read from again when a planner needs
    unified-planning's problem (:class:`selfassess.domains.model.Deferred`). They are the
    very bytes the cache's key was made of, so the reading is of what was cached."""

    domain_text: str
    problem_text: str | None = None
    key: str | None = None  # the cache key of what was read (domains/cache.py)
    domain_bytes: bytes | None = field(default=None, repr=False)  # the file, as read

    def read(self) -> Any:
        """unified-planning's reading of the texts."""
        from unified_planning.io import PDDLReader

        env = up_environment()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Name .* already defined")
            return PDDLReader(env).parse_problem_string(self.domain_text, self.problem_text)


def _refused(exc: Exception, where: str) -> DomainError:
    msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return DomainError(f"unified-planning could not read this file: {msg}",
                       Position(where, 1, 1))


def _define_name(nodes: list[SExp], kind: str) -> str | None:
    """The NAME of ``(define (KIND NAME) ...)``, when the file has that shape."""
    if len(nodes) == 1 and isinstance(nodes[0], SList) and len(nodes[0].items) > 1:
        head = nodes[0].items[1]
        if isinstance(head, SList) and head.head() == kind and len(head.items) == 2 \
                and isinstance(head.items[1], Sym):
            return head.items[1].lower
    return None


def _action_nodes(nodes: list[SExp]) -> dict[str, SList]:
    """Each ``(:action NAME ...)`` of the domain file, by lower-case name."""
    out: dict[str, SList] = {}
    if nodes and isinstance(nodes[0], SList):
        for item in nodes[0].items[2:]:
            if isinstance(item, SList) and item.head() == ":action" and len(item.items) > 1 \
                    and isinstance(item.items[1], Sym):
                out.setdefault(item.items[1].lower, item)
    return out


def read_domain_file(path: str) -> PddlDomain:
    """Read a PDDL domain file with unified-planning; point at the mistake if it refuses."""
    nodes = parse_file(path)
    try:
        up_problem = _up_read(path, None)
    except Exception as exc:  # unified-planning raises many unrelated types
        check_domain(nodes, path)
        raise _refused(exc, path) from exc
    name = _define_name(nodes, "domain") or str(up_problem.name).lower()
    sig = Signature(_types(up_problem), _predicates(up_problem), _objects(up_problem))
    where = _action_nodes(nodes)
    actions: dict[str, PddlAction] = {}
    pre: dict[str, Any] = {}
    for a in up_problem.actions:
        aname = a.name.lower()
        node = where.get(aname)
        pos = node.items[1].pos if node is not None else Position(path, 1, 1)
        params = tuple(Param("?" + p.name.lower(), p.type.name.lower()) for p in a.parameters)
        actions[aname] = PddlAction(aname, params, _effects(a, node, pos), pos)
        pre[aname] = _and(up_problem, a.preconditions)
        _check_condition(pre[aname], node, pos, f"the pre-condition of '{aname}'")
    functions = tuple(sorted(f.name.lower() for f in up_problem.fluents
                             if not f.type.is_bool_type()))
    return PddlDomain(name, sig, actions, pre, up_problem, functions)


def _types(up_problem: Any) -> dict[str, str | None]:
    types: dict[str, str | None] = {}
    for t in up_problem.user_types:
        if t.name.lower() == "object":  # the root, named in PDDL only to be a parent
            continue
        father = t.father.name.lower() if t.father is not None else None
        types[t.name.lower()] = None if father == "object" else father
    return types


def _predicates(up_problem: Any) -> dict[str, tuple[Param, ...]]:
    return {f.name.lower(): tuple(Param("?" + p.name.lower(), _type_name(p.type))
                                  for p in f.signature)
            for f in up_problem.fluents if f.type.is_bool_type()}


def _type_name(t: Any) -> str:
    return str(t.name).lower() if t.is_user_type() else str(t)


def _objects(up_problem: Any) -> dict[str, str]:
    return {o.name.lower(): _type_name(o.type) for o in up_problem.all_objects}


def _unsupported(node: SList | None, pos: Position, words: tuple[str, ...],
                 message: str) -> DomainError:
    """An error at the first of ``words`` in ``node`` (else at ``pos``)."""
    sym = first_symbol(node, words) if node is not None else None
    if sym is not None:
        return DomainError(message.format(word=sym.text), sym.pos)
    return DomainError(message.format(word=words[0]), pos)


QUANTIFIED = "'{word}' is not supported here; valid connectives: and, or, not, imply"


def _effects(action: Any, node: SList | None, pos: Position) -> Conj:
    """The STRIPS literals among an action's effects; numeric effects (action costs) are
    left to the planners."""
    out: list[Literal] = []
    for e in action.effects:
        if e.is_conditional() or e.is_forall():
            raise _unsupported(node, pos, ("when", "forall"),
                               f"'{{word}}' in the effect of '{action.name}': the assessor "
                               "takes STRIPS effects (conjunctions of literals)")
        fl = e.fluent
        if not fl.type.is_bool_type():
            continue
        if not e.value.is_bool_constant():
            raise DomainError(f"an effect of '{action.name}' assigns '{fl}' a value that is "
                              "not true or false", pos)
        atom = Atom(fl.fluent().name.lower(), tuple(arg_name(x) for x in fl.args))
        out.append(Literal(atom, e.value.bool_constant_value()))
    return tuple(out)


def _walk(exp: Any) -> Iterator[Any]:
    yield exp
    for a in exp.args:
        yield from _walk(a)


def _check_condition(exp: Any, node: SList | None, pos: Position, what: str) -> None:
    """Refuse what the assessor's DNF cannot hold: quantifiers and numeric comparisons."""
    for sub in _walk(exp):
        if sub.is_exists() or sub.is_forall():
            raise _unsupported(node, pos, ("exists", "forall"), QUANTIFIED)
        if sub.is_lt() or sub.is_le() or (sub.is_equals() and
                                          not sub.arg(0).type.is_user_type()):
            raise _unsupported(node, pos, ("<", "<=", ">", ">=", "="),
                               f"'{{word}}' in {what}: numeric comparisons are not "
                               "supported by the assessor (literals and equality of objects)")


def _and(up_problem: Any, exps: list[Any]) -> Any:
    return up_problem.environment.expression_manager.And(exps)


def read_problem_file(path: str, domain_path: str, domain_name: str,
                      sig: Signature) -> PddlProblem:
    """Read a PDDL problem of a domain with unified-planning; point at the mistake if it
    refuses."""
    nodes = parse_file(path)
    try:
        up_problem = _up_read(domain_path, path)
    except Exception as exc:  # unified-planning raises many unrelated types
        check_problem(nodes, path, domain_name, sig)
        raise _refused(exc, path) from exc
    name = _define_name(nodes, "problem") or str(up_problem.name).lower()
    init = frozenset(
        Atom(f.fluent().name.lower(), tuple(arg_name(x) for x in f.args))
        for f, v in up_problem.explicit_initial_values.items()
        if f.type.is_bool_type() and v.is_true())
    goal_exp = _and(up_problem, list(up_problem.goals))
    goal_node = _goal_node(nodes)
    _check_condition(goal_exp, goal_node, Position(path, 1, 1), "the goal")
    goal = dnf_of(goal_exp, up_problem.environment,
                  goal_node.pos if goal_node is not None else Position(path, 1, 1))
    return PddlProblem(name, _objects(up_problem), init, goal, up_problem)


def _goal_node(nodes: list[SExp]) -> SList | None:
    if nodes and isinstance(nodes[0], SList):
        for item in nodes[0].items:
            if isinstance(item, SList) and item.head() == ":goal":
                return item
    return None


def precondition_dnf(pddl: PddlDomain, action: str) -> Any:
    """The DNF of one action's precondition, by unified-planning's walker."""
    return dnf_of(pddl.preconditions[action], pddl.up_problem.environment,
                  pddl.actions[action].pos)
