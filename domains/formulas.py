"""Formulas: checked against the domain's signature with positions, normalised to DNF by
unified-planning's ``Dnf`` walker.

A formula is first read from its s-expression into a small tree, with every predicate, arity,
object and type checked (so the error can name ``file:line:col``); it is then built as a
unified-planning expression and put into disjunctive normal form by unified-planning itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from selfassess.domains import limits
from selfassess.domains.errors import DomainError, Position, choices
from selfassess.domains.limits import LimitError
from selfassess.domains.model import EQUALITY, Atom, Conj, Dnf, Literal, Param
from selfassess.domains.sexp import SExp, SList, Sym, describe

CONNECTIVES = ("and", "or", "not", "imply")


@dataclass(frozen=True)
class Signature:
    """What a formula may mention: types (with parents), predicates, and objects."""

    types: Mapping[str, str | None]
    predicates: Mapping[str, tuple[Param, ...]]
    objects: Mapping[str, str]

    def is_subtype(self, typ: str, of: str) -> bool:
        """Whether ``typ`` is ``of`` or one of its descendants."""
        seen: set[str] = set()
        cur: str | None = typ
        while cur is not None and cur not in seen:
            if cur == of:
                return True
            seen.add(cur)
            cur = self.types.get(cur)
        return of == "object"


@dataclass(frozen=True)
class FAtom:
    """A checked literal of the formula tree."""

    literal: Literal


@dataclass(frozen=True)
class FOp:
    """A connective of the formula tree: and, or, not, imply."""

    op: str
    args: tuple[Formula, ...]


Formula = FAtom | FOp


def parse_typed_list(node: SList, *, variables: bool, types: Mapping[str, str | None],
                     what: str) -> list[tuple[Sym, str]]:
    """Read ``a b - t c`` (or ``?a ?b - t``) into (name, type) pairs; untyped is ``object``."""
    out: list[tuple[Sym, str]] = []
    pending: list[Sym] = []
    items = list(node.items)
    i = 0
    while i < len(items):
        item = items[i]
        if not isinstance(item, Sym):
            raise DomainError(f"expected a name in {what}, found {describe(item)}", item.pos)
        if item.text == "-":
            if i + 1 >= len(items) or not isinstance(items[i + 1], Sym):
                raise DomainError(f"'-' in {what} must be followed by a type", item.pos)
            tsym = items[i + 1]
            assert isinstance(tsym, Sym)
            if tsym.lower not in types and tsym.lower != "object":
                raise DomainError(
                    f"unknown type '{tsym.text}'; valid types: {choices([*types, 'object'])}",
                    tsym.pos,
                )
            if not pending:
                raise DomainError(f"'-' in {what} has no names before it", item.pos)
            out.extend((s, tsym.lower) for s in pending)
            pending = []
            i += 2
            continue
        if variables != item.text.startswith("?"):
            want = "a variable such as '?x'" if variables else "a name (no '?')"
            raise DomainError(f"expected {want} in {what}, found '{item.text}'", item.pos)
        pending.append(item)
        i += 1
    out.extend((s, "object") for s in pending)
    seen: set[str] = set()
    for sym, _ in out:
        if sym.lower in seen:
            raise DomainError(f"'{sym.text}' is declared twice in {what}", sym.pos)
        seen.add(sym.lower)
    return out


def read_atom(node: SList, scope: Mapping[str, str], sig: Signature) -> Atom:
    """Check one atom ``(pred arg ...)``: the predicate, its arity, and each argument's type."""
    head = node.items[0]
    assert isinstance(head, Sym)
    pred = head.lower
    if pred not in sig.predicates:
        raise DomainError(
            f"unknown predicate '{head.text}'; valid predicates: {choices(sig.predicates)}",
            head.pos,
        )
    params = sig.predicates[pred]
    args = node.items[1:]
    if len(args) != len(params):
        sig_text = " ".join(f"{p.name} - {p.type}" for p in params)
        raise DomainError(
            f"predicate '{pred}' takes {len(params)} argument(s) ({sig_text}), "
            f"given {len(args)}",
            head.pos,
        )
    out: list[str] = []
    for arg, param in zip(args, params, strict=True):
        if not isinstance(arg, Sym):
            raise DomainError(f"argument of '{pred}' must be a name, found {describe(arg)}",
                              arg.pos)
        name = arg.lower
        typ = _term_type(arg, scope, sig)
        if not sig.is_subtype(typ, param.type):
            raise DomainError(
                f"type mismatch: '{arg.text}' is a {typ}, but argument {param.name} of "
                f"'{pred}' must be a {param.type}",
                arg.pos,
            )
        out.append(name)
    return Atom(pred, tuple(out))


def read_equality(node: SList, scope: Mapping[str, str], sig: Signature) -> Atom:
    """Check ``(= a b)`` (PDDL's ``:equality``): two variables in scope or objects."""
    head = node.items[0]
    args = node.items[1:]
    if len(args) != 2:
        raise DomainError(f"'=' takes 2 arguments, given {len(args)}", head.pos)
    out: list[str] = []
    for arg in args:
        if not isinstance(arg, Sym):
            raise DomainError(f"argument of '=' must be a name, found {describe(arg)}",
                              arg.pos)
        _term_type(arg, scope, sig)
        out.append(arg.lower)
    return Atom(EQUALITY, tuple(out))


def _term_type(arg: Sym, scope: Mapping[str, str], sig: Signature) -> str:
    """The type of a variable in scope or of an object; an error names the valid ones."""
    name = arg.lower
    if name.startswith("?"):
        if name not in scope:
            raise DomainError(
                f"unknown variable '{arg.text}'; variables in scope: {choices(scope)}",
                arg.pos,
            )
        return scope[name]
    if name not in sig.objects:
        raise DomainError(
            f"unknown object '{arg.text}'; valid objects: {choices(sig.objects)}",
            arg.pos,
        )
    return sig.objects[name]


def read_formula(node: SExp, scope: Mapping[str, str], sig: Signature) -> Formula:
    """Check a formula built of atoms and and/or/not/imply; return its tree."""
    if isinstance(node, Sym):
        raise DomainError(
            f"expected a formula such as '(pred ...)' or '(and ...)', found {describe(node)}",
            node.pos,
        )
    if not node.items:
        return FOp("and", ())
    head = node.items[0]
    if not isinstance(head, Sym):
        raise DomainError("a formula must start with a connective or a predicate name",
                          node.pos)
    op = head.lower
    if op in ("and", "or"):
        return FOp(op, tuple(read_formula(a, scope, sig) for a in node.items[1:]))
    if op in ("not", "imply"):
        want = 1 if op == "not" else 2
        if len(node.items) - 1 != want:
            raise DomainError(f"'{op}' takes {want} formula(s), given {len(node.items) - 1}",
                              head.pos)
        return FOp(op, tuple(read_formula(a, scope, sig) for a in node.items[1:]))
    if op == "=":
        return FAtom(Literal(read_equality(node, scope, sig)))
    if op in ("exists", "forall", "when", "increase", "decrease", "assign"):
        raise DomainError(
            f"'{head.text}' is not supported here; valid connectives: "
            + ", ".join(CONNECTIVES),
            head.pos,
        )
    return FAtom(Literal(read_atom(node, scope, sig)))


def read_conjunction(node: SExp, scope: Mapping[str, str], sig: Signature, *,
                     what: str) -> Conj:
    """Read a formula that must be a conjunction of literals (effects, failure modes)."""
    tree = read_formula(node, scope, sig)
    lits = _literals(tree)
    if lits is not None and any(lit.atom.pred == EQUALITY for lit in lits):
        raise DomainError(f"{what} cannot be an equality: '=' is a condition", node.pos)
    if lits is None:
        raise DomainError(f"{what} must be a conjunction of literals ('and', 'not' and atoms)",
                          node.pos)
    return lits


def _literals(tree: Formula) -> Conj | None:
    if isinstance(tree, FAtom):
        return (tree.literal,)
    if tree.op == "not" and isinstance(tree.args[0], FAtom):
        lit = tree.args[0].literal
        return (Literal(lit.atom, not lit.positive),)
    if tree.op == "and":
        out: list[Literal] = []
        for a in tree.args:
            sub = _literals(a)
            if sub is None:
                return None
            out.extend(sub)
        return tuple(out)
    return None


def to_up(tree: Formula, problem: Any, params: Mapping[str, Any]) -> Any:
    """Build a unified-planning expression of a checked formula.

    ``params`` maps variable names (``?x``) to unified-planning ``Parameter`` objects.
    """
    em = problem.environment.expression_manager
    if isinstance(tree, FAtom):
        lit = tree.literal
        args = [em.ParameterExp(params[a]) if a.startswith("?") else
                em.ObjectExp(problem.object(a)) for a in lit.atom.args]
        exp = em.Equals(*args) if lit.atom.pred == EQUALITY else \
            problem.fluent(lit.atom.pred)(*args)
        return exp if lit.positive else em.Not(exp)
    args = [to_up(a, problem, params) for a in tree.args]
    if tree.op == "and":
        return em.And(args)
    if tree.op == "or":
        return em.Or(args)
    if tree.op == "not":
        return em.Not(args[0])
    return em.Implies(args[0], args[1])


def dnf_of(expression: Any, environment: Any, where: Position | None = None) -> Dnf:
    """Normalise a unified-planning expression with its ``Dnf`` walker; read the disjuncts.

    Disjuncts that contain a literal and its negation are dropped; duplicate disjuncts too.
    A formula whose DNF may have more disjuncts than :data:`limits.DISJUNCTS` is refused
    (at ``where``) before it is expanded: the expansion is exponential in its size.
    """
    from unified_planning.model.walkers import Dnf as DnfWalker
    from unified_planning.model.walkers import Simplifier

    # Simplified first: the walker turns a conjunction whose parts simplify to true, such as
    # (and (and) (and)), into false (unified-planning 1.x), and leaves the negated constant
    # of (not (and)); a simplified formula has no constants left inside it.
    simple = Simplifier(environment).simplify(expression)
    size = dnf_size(simple)
    if size > limits.DISJUNCTS.value():
        raise LimitError(f"this formula's DNF has up to {_magnitude(size)} disjuncts, beyond "
                         f"the limit of {limits.DISJUNCTS.value():,} "
                         f"({limits.DISJUNCTS.how()})", where)
    exp = DnfWalker(environment).get_dnf_expression(simple)
    disjuncts = list(exp.args) if exp.is_or() else [exp]
    # A dict keeps the first of equal disjuncts, in order, in linear time.
    out: dict[Conj, None] = {}
    for d in disjuncts:
        conj = _conj_of_up(d)
        if conj is not None:
            out.setdefault(conj, None)
    return tuple(out)


def dnf_size(expression: Any) -> int:
    """An upper bound on the disjuncts of ``expression``'s DNF, in time linear in its DAG:
    a disjunction adds its parts' counts, a conjunction multiplies them, and a negation
    swaps to the count of the negated formula's CNF (De Morgan)."""
    # For every node, (disjuncts of its DNF, conjuncts of its CNF), children first; a stack
    # rather than recursion, since unified-planning's own walkers take any depth.
    memo: dict[Any, tuple[int, int]] = {}
    stack = [expression]
    while stack:
        exp = stack[-1]
        if exp in memo:
            stack.pop()
            continue
        if not _connective(exp):
            memo[stack.pop()] = (1, 1)
            continue
        pending = [a for a in exp.args if a not in memo]
        if pending:
            stack.extend(pending)
            continue
        stack.pop()
        memo[exp] = _sizes(exp, memo)
    return memo[expression][0]


def _sizes(exp: Any, memo: dict[Any, tuple[int, int]]) -> tuple[int, int]:
    """(DNF disjuncts, CNF conjuncts) of one node from its children's."""
    parts = [memo[a] for a in exp.args]
    if exp.is_not():
        return parts[0][1], parts[0][0]
    if exp.is_implies():  # (or (not a) b)
        (a_dnf, a_cnf), (b_dnf, b_cnf) = parts
        return a_cnf + b_dnf, a_dnf * b_cnf
    if exp.is_and():
        return math.prod(d for d, _ in parts), sum(c for _, c in parts)
    if exp.is_or():
        return sum(d for d, _ in parts), math.prod(c for _, c in parts)
    raise ValueError(f"not a connective: {exp}")


def _connective(exp: Any) -> bool:
    return bool(exp.is_and() or exp.is_or() or exp.is_not() or exp.is_implies())


def _magnitude(n: int) -> str:
    """A count for a message: in full when short, else as a power of ten."""
    return f"{n:,}" if n < 10**15 else f"10^{len(str(n)) - 1}"


def _conj_of_up(exp: Any) -> Conj | None:
    """One disjunct of a DNF as literals; None if it is unsatisfiable."""
    if exp.is_bool_constant():
        return () if exp.bool_constant_value() else None
    parts = list(exp.args) if exp.is_and() else [exp]
    lits: dict[Atom, bool] = {}
    for p in parts:
        if p.is_bool_constant():
            if not p.bool_constant_value():
                return None
            continue
        positive = not p.is_not()
        fl = p if positive else p.arg(0)
        pred = EQUALITY if fl.is_equals() else fl.fluent().name.lower()
        atom = Atom(pred, tuple(arg_name(a) for a in fl.args))
        if lits.get(atom, positive) != positive:
            return None
        lits[atom] = positive
    return tuple(Literal(a, v) for a, v in lits.items())


def arg_name(exp: Any) -> str:
    """The name of a unified-planning argument: ``?x`` for a parameter, else the object."""
    if exp.is_parameter_exp():
        return "?" + str(exp.parameter().name).lower()
    if exp.is_variable_exp():
        return "?" + str(exp.variable().name).lower()
    return str(exp.object().name).lower()
