"""Token-by-token checks of PDDL files, run when unified-planning refuses one, to find where.

unified-planning reports most semantic mistakes without a position ("Undefined parameter's
type: robto."); these checks walk the s-expressions with their positions and raise the first
mistake found at its ``file:line:col``, naming the valid choices. They accept everything
unified-planning's reader does (equality, constants, functions and numeric effects,
quantifiers, conditional effects, ``object`` listed as a type), so that the mistake they find is the
one that made it refuse; when they find none, the caller reports unified-planning's message.
"""

from __future__ import annotations

from collections.abc import Mapping

from selfassess.domains.errors import DomainError, Position
from selfassess.domains.formulas import Signature, parse_typed_list, read_atom, read_equality
from selfassess.domains.model import Param
from selfassess.domains.sexp import SExp, SList, Sym, describe, keyword_sections

# unified-planning 1.3's PDDL grammar (io/pddl_reader.py) accepts exactly these.
REQUIREMENTS = (
    ":strips", ":typing", ":negative-preconditions", ":disjunctive-preconditions",
    ":equality", ":existential-preconditions", ":universal-preconditions",
    ":quantified-preconditions", ":conditional-effects", ":fluents", ":numeric-fluents",
    ":adl", ":durative-actions", ":duration-inequalities", ":timed-initial-literals",
    ":timed-initial-effects", ":action-costs", ":hierarchy", ":method-preconditions",
    ":constraints", ":contingent", ":preferences", ":time", ":continuous-effects",
)
CONNECTIVES = ("and", "or", "not", "imply")
QUANTIFIERS = ("exists", "forall")
NUMERIC = ("<", "<=", ">", ">=", "increase", "decrease", "assign", "scale-up", "scale-down")
DOMAIN_SECTIONS = (":requirements", ":types", ":constants", ":predicates", ":functions",
                   ":action")
PROBLEM_SECTIONS = (":domain", ":requirements", ":objects", ":init", ":goal", ":metric")


def first_symbol(node: SExp, words: tuple[str, ...]) -> Sym | None:
    """The first symbol of ``node`` (depth first) that is one of ``words``."""
    if isinstance(node, Sym):
        return node if node.lower in words else None
    for item in node.items:
        found = first_symbol(item, words)
        if found is not None:
            return found
    return None


def _define(nodes: list[SExp], path: str, kind: str) -> tuple[str, SList]:
    """Find ``(define (KIND name) ...)`` and return the name and the define list."""
    if len(nodes) != 1 or not isinstance(nodes[0], SList) or nodes[0].head() != "define":
        pos = nodes[0].pos if nodes else Position(path, 1, 1)
        raise DomainError(f"expected one '(define ({kind} NAME) ...)'", pos)
    node = nodes[0]
    head = node.items[1] if len(node.items) > 1 else None
    if not isinstance(head, SList) or head.head() != kind or len(head.items) != 2 \
            or not isinstance(head.items[1], Sym):
        raise DomainError(f"expected '({kind} NAME)' after 'define'", node.pos)
    name = head.items[1]
    return (name.lower if isinstance(name, Sym) else ""), node


def _sections(node: SList, allowed: tuple[str, ...]) -> list[tuple[str, SList]]:
    out: list[tuple[str, SList]] = []
    for item in node.items[2:]:
        head = item.head() if isinstance(item, SList) else None
        if not isinstance(item, SList) or head not in allowed:
            raise DomainError(
                f"unexpected {describe(item)}; valid sections: {', '.join(allowed)}", item.pos
            )
        out.append((str(head), item))
    return out


def _sub(node: SList) -> SList:
    return SList(node.items[1:], node.pos, node.end)


def check_domain(nodes: list[SExp], path: str) -> None:
    """Raise the first mistake of a domain file, at its position; return if none is found."""
    _, node = _define(nodes, path, "domain")
    types: dict[str, str | None] = {}
    constants: dict[str, str] = {}
    predicates: dict[str, tuple[Param, ...]] = {}
    functions: set[str] = set()
    actions: list[SList] = []
    for head, sec in _sections(node, DOMAIN_SECTIONS):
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
        elif head == ":functions":
            functions = {f.items[0].lower for f in sec.items[1:]
                         if isinstance(f, SList) and f.items and isinstance(f.items[0], Sym)}
        else:
            actions.append(sec)
    sig = Signature(types, predicates, constants)
    seen: set[str] = set()
    for sec in actions:
        name = _check_action(sec, sig, functions)
        if name.lower in seen:
            raise DomainError(f"action '{name.lower}' is defined twice", name.pos)
        seen.add(name.lower)


def _check_requirements(sec: SList) -> None:
    for item in sec.items[1:]:
        if not isinstance(item, Sym) or item.lower not in REQUIREMENTS:
            raise DomainError(
                f"unsupported requirement {describe(item)}; supported: "
                + ", ".join(REQUIREMENTS),
                item.pos,
            )


def _read_types(sec: SList) -> dict[str, str | None]:
    # Types may name their parent before the parent is listed, so collect names first. A
    # type listed twice is refused by unified-planning 1.3 ("Type t is declared more than
    # once"): the error points at the second.
    names = {item.lower for item in sec.items[1:] if isinstance(item, Sym) and item.text != "-"}
    pairs = parse_typed_list(_sub(sec), variables=False, types=dict.fromkeys(names),
                             what="':types'")
    types: dict[str, str | None] = {}
    for sym, parent in pairs:
        if sym.lower == parent:
            raise DomainError(f"type '{sym.text}' is declared as its own parent", sym.pos)
        types[sym.lower] = None if parent == "object" else parent
    return types


def _read_predicates(sec: SList, types: Mapping[str, str | None]
                     ) -> dict[str, tuple[Param, ...]]:
    out: dict[str, tuple[Param, ...]] = {}
    for item in sec.items[1:]:
        if not isinstance(item, SList) or not item.items or not isinstance(item.items[0], Sym):
            raise DomainError(f"expected a predicate declaration '(name ?x - type ...)', "
                              f"found {describe(item)}", item.pos)
        head = item.items[0]
        if head.lower in out:
            raise DomainError(f"predicate '{head.text}' is declared twice", head.pos)
        pairs = parse_typed_list(_sub(item), variables=True, types=types,
                                 what=f"predicate '{head.text}'")
        out[head.lower] = tuple(Param(s.lower, t) for s, t in pairs)
    return out


def _check_action(sec: SList, sig: Signature, functions: set[str]) -> Sym:
    if len(sec.items) < 2 or not isinstance(sec.items[1], Sym):
        raise DomainError("expected '(:action NAME ...)'", sec.pos)
    name = sec.items[1]
    keys = keyword_sections(sec, 2, {":parameters": "", ":precondition": "", ":effect": ""})
    scope: dict[str, str] = {}
    if ":parameters" in keys:
        plist = keys[":parameters"][1]
        if not isinstance(plist, SList):
            raise DomainError("':parameters' takes a list such as (?a - agent)", plist.pos)
        scope = {s.lower: t for s, t in
                 parse_typed_list(plist, variables=True, types=sig.types,
                                  what=f"the parameters of '{name.text}'")}
    for key in (":precondition", ":effect"):
        if key in keys:
            check_formula(keys[key][1], scope, sig, functions)
    return name


def check_formula(node: SExp, scope: Mapping[str, str], sig: Signature,
                  functions: set[str]) -> None:
    """Check a condition or an effect as unified-planning reads it: literals, equality,
    connectives, quantifiers, ``when``; numeric parts are left to unified-planning."""
    if isinstance(node, Sym):
        raise DomainError(
            f"expected a formula such as '(pred ...)' or '(and ...)', found {describe(node)}",
            node.pos,
        )
    if not node.items:
        return
    head = node.items[0]
    if not isinstance(head, Sym):
        raise DomainError("a formula must start with a connective or a predicate name",
                          node.pos)
    op = head.lower
    args = node.items[1:]
    if op in ("not", "imply") and len(args) != (1 if op == "not" else 2):
        raise DomainError(f"'{op}' takes {1 if op == 'not' else 2} formula(s), given "
                          f"{len(args)}", head.pos)
    if op in (*CONNECTIVES, "when"):
        for a in args:
            check_formula(a, scope, sig, functions)
    elif op in QUANTIFIERS and len(args) == 2 and isinstance(args[0], SList):
        bound = parse_typed_list(args[0], variables=True, types=sig.types,
                                 what=f"the variables of '{op}'")
        check_formula(args[1], {**scope, **{s.lower: t for s, t in bound}}, sig, functions)
    elif op == "=" and not any(isinstance(a, SList) for a in args):
        read_equality(node, scope, sig)
    elif op not in (*NUMERIC, "=") and op not in functions:
        read_atom(node, scope, sig)


def check_problem(nodes: list[SExp], path: str, domain_name: str, sig: Signature) -> None:
    """Raise the first mistake of a problem file, at its position; return if none is found."""
    _, node = _define(nodes, path, "problem")
    objects = dict(sig.objects)
    init: list[SExp] = []
    goal: SExp | None = None
    for head, sec in _sections(node, PROBLEM_SECTIONS):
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
            init = list(sec.items[1:])
        elif head == ":goal":
            if len(sec.items) != 2:
                raise DomainError("':goal' takes one formula", sec.pos)
            goal = sec.items[1]
    psig = Signature(sig.types, sig.predicates, objects)
    for item in init:
        if not isinstance(item, SList) or item.head() in (None, "not", "and"):
            raise DomainError(f"':init' lists ground atoms '(pred obj ...)', found "
                              f"{describe(item)}", item.pos)
        if item.head() != "=":  # a function's value, (= (f a) 3), is unified-planning's
            read_atom(item, {}, psig)
    if goal is None:
        raise DomainError("problem has no ':goal'", node.pos)
    check_formula(goal, {}, psig, set())
