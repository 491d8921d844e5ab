"""Typed objects of a self-assessment domain: literals in DNF, actions, scripts, problems.

Names are kept lower-case (PDDL is case-insensitive). Variables keep their leading ``?``;
anything else in an argument position is an object (a constant of the domain or an object of
the problem). A DNF is a tuple of conjunctions: ``()`` is *false*, ``((),)`` is *true*.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from selfassess.domains.errors import Position


@dataclass(frozen=True, order=True)
class Atom:
    """A predicate applied to arguments (variables or objects)."""

    pred: str
    args: tuple[str, ...] = ()
    # Atoms are hashed all the time (every state is a frozenset of them): hashed once.
    _hash: int = field(default=0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_hash", hash((self.pred, self.args)))

    def __hash__(self) -> int:
        return self._hash

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt, not restored: string hashes differ between processes.
        return (Atom, (self.pred, self.args))

    def __str__(self) -> str:
        return f"{self.pred}({', '.join(self.args)})"

    def ground(self, binding: Mapping[str, str]) -> Atom:
        """Replace variables by the objects ``binding`` maps them to."""
        return Atom(self.pred, tuple(binding.get(a, a) for a in self.args))


@dataclass(frozen=True, order=True)
class Literal:
    """An atom or its negation."""

    atom: Atom
    positive: bool = True
    _hash: int = field(default=0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_hash", hash((self.atom._hash, self.positive)))

    def __hash__(self) -> int:
        return self._hash

    def __reduce__(self) -> tuple[Any, ...]:
        return (Literal, (self.atom, self.positive))

    def __str__(self) -> str:
        return str(self.atom) if self.positive else f"¬{self.atom}"

    def ground(self, binding: Mapping[str, str]) -> Literal:
        """Replace variables by objects."""
        return Literal(self.atom.ground(binding), self.positive)

    def holds(self, state: frozenset[Atom] | set[Atom]) -> bool:
        """Closed world: a positive literal holds iff its atom is in the state."""
        return (self.atom in state) == self.positive


Conj = tuple[Literal, ...]
Dnf = tuple[Conj, ...]
TRUE: Dnf = ((),)


def conj_holds(conj: Iterable[Literal], state: frozenset[Atom] | set[Atom]) -> bool:
    """Whether every literal of a conjunction holds in ``state``."""
    return all(lit.holds(state) for lit in conj)


def dnf_holds(dnf: Dnf, state: frozenset[Atom] | set[Atom]) -> bool:
    """Whether some disjunct of a DNF holds in ``state``."""
    return any(conj_holds(c, state) for c in dnf)


EQUALITY = "="  # the predicate of PDDL's (= a b); no state ever holds an atom of it


def ground_conj(conj: Conj, binding: Mapping[str, str]) -> Conj:
    """Ground every literal of a conjunction.

    An equality of two objects is decided here: one that holds is left out, one that does
    not becomes the positive literal ``=(a, b)`` with a ≠ b, or ``=(a, a)`` for a negated
    one, which no state holds (states hold predicates' atoms only), so the conjunction is
    false in every state and keeps its place in its DNF.
    """
    out = tuple(lit.ground(binding) for lit in conj)
    if not any(lit.atom.pred == EQUALITY for lit in out):
        return out
    return tuple(_decided(out))


def _decided(conj: Conj) -> list[Literal]:
    out: list[Literal] = []
    for lit in conj:
        if lit.atom.pred != EQUALITY or any(a.startswith("?") for a in lit.atom.args):
            out.append(lit)
            continue
        a, b = lit.atom.args
        if (a == b) != lit.positive:
            out.append(Literal(Atom(EQUALITY, (a, b)), True))
    return out


def ground_dnf(dnf: Dnf, binding: Mapping[str, str]) -> Dnf:
    """Ground every literal of a DNF."""
    return tuple(ground_conj(c, binding) for c in dnf)


def apply(state: frozenset[Atom], literals: Iterable[Literal]) -> frozenset[Atom]:
    """STRIPS update: deletions first, then additions (PDDL's add-after-delete)."""
    lits = list(literals)
    dels = {lit.atom for lit in lits if not lit.positive}
    adds = {lit.atom for lit in lits if lit.positive}
    return frozenset((state - dels) | adds)


def dnf_str(dnf: Dnf) -> str:
    """Readable text of a DNF formula."""
    if not dnf:
        return "false"
    parts = [" ∧ ".join(str(lit) for lit in c) or "true" for c in dnf]
    return " ∨ ".join(f"({p})" if len(dnf) > 1 and "∧" in p else p for p in parts)


@dataclass(frozen=True)
class Param:
    """A typed parameter, e.g. ``?a - agent``."""

    name: str
    type: str


@dataclass(frozen=True)
class SuccessGroup:
    """A conditionally independent group Σ_c of an action's success literals."""

    name: str
    literals: Conj


@dataclass(frozen=True)
class FailureMode:
    """A named failure Φ: the literals that hold when ``group`` fails in this way."""

    name: str
    group: str
    literals: Conj


@dataclass(frozen=True)
class Prior:
    """A declared prior: the last level of back-off when no experience exists.

    ``weight`` is the number of pseudo-observations the success probability is worth, which
    sets how wide its uncertainty is.
    """

    success: float
    weight: float
    duration_mean: float
    duration_std: float


@dataclass(frozen=True)
class Action:
    """A primitive action: Π from PDDL, Ω, Σ groups, Φ modes and prior from the companion."""

    name: str
    params: tuple[Param, ...]
    pre: Dnf
    operating: Dnf
    groups: tuple[SuccessGroup, ...]
    failures: tuple[FailureMode, ...]
    prior: Prior | None
    pos: Position

    @property
    def effects(self) -> Conj:
        """All success literals Σ, in group order."""
        return tuple(lit for g in self.groups for lit in g.literals)

    def failures_of(self, group: str) -> tuple[FailureMode, ...]:
        """The failure modes declared for one success group."""
        return tuple(f for f in self.failures if f.group == group)


@dataclass(frozen=True)
class Call:
    """A step of a script body that calls an action or a script."""

    name: str
    args: tuple[str, ...]
    pos: Position

    def __str__(self) -> str:
        return f"{self.name}({', '.join(self.args)})"


@dataclass(frozen=True)
class Goto:
    """``IF φ GOTO n``: resume at body entry ``target`` (1-based) when φ holds."""

    condition: Dnf
    target: int
    pos: Position

    def __str__(self) -> str:
        return f"IF {dnf_str(self.condition)} GOTO {self.target}"


Step = Call | Goto


@dataclass(frozen=True)
class Script:
    """An action script ⟨args, body, Π, Ω, Σ, Φ⟩ with the bounds that keep every run finite."""

    name: str
    params: tuple[Param, ...]
    pre: Dnf
    operating: Dnf
    effect: Conj
    failures: tuple[FailureMode, ...]
    body: tuple[Step, ...]
    max_steps: int
    max_depth: int | None
    pos: Position
    goal: Dnf | None = None


class Deferred:
    """A value made on first use and kept: unified-planning's reading of a file, which a
    domain or problem taken from the cache does without until something asks for it.
    ``source`` is what it is made from (see :class:`selfassess.domains.pddl.UpSource`)."""

    __slots__ = ("_made", "_value", "source")

    def __init__(self, source: Any, value: Any = None) -> None:
        self.source = source
        self._value = value
        self._made = value is not None

    def get(self) -> Any:
        """The value, made now if it has not been."""
        if not self._made:
            self._value = self.source.read()
            self._made = True
        return self._value

    def __reduce__(self) -> tuple[Any, ...]:
        # The source travels (to a forked or spawned worker), the value is made again there.
        return (Deferred, (self.source,))


def resolve(reading: Any) -> Any:
    """``reading`` itself, or the value of a :class:`Deferred` one."""
    return reading.get() if isinstance(reading, Deferred) else reading


def ancestors(types: Mapping[str, str | None], typ: str) -> list[str]:
    """``typ`` and its super-types in the hierarchy ``types`` (type → parent), nearest
    first."""
    out: list[str] = []
    cur: str | None = typ
    while cur is not None and cur not in out:
        out.append(cur)
        cur = types.get(cur)
    return out


@dataclass(frozen=True)
class Domain:
    """A domain: PDDL signature and actions, plus the companion's scripts and extras."""

    name: str
    types: Mapping[str, str | None]
    predicates: Mapping[str, tuple[Param, ...]]
    constants: Mapping[str, str]
    actions: Mapping[str, Action]
    scripts: Mapping[str, Script]
    domain_path: str
    companion_path: str | None
    default_problem: str | None = None
    # unified-planning's reading of the domain file (its Problem), or a Deferred one: a
    # domain taken from the cache (domains/cache.py) reads it only when a planner needs it.
    up_reading: Any = field(default=None, compare=False, repr=False)

    @property
    def up_problem(self) -> Any:
        """unified-planning's reading of the domain file (None where there is none)."""
        return resolve(self.up_reading)

    def ancestors(self, typ: str) -> list[str]:
        """``typ`` and its super-types, nearest first."""
        return ancestors(self.types, typ)

    def is_subtype(self, typ: str, of: str) -> bool:
        """Whether an object of type ``typ`` may stand where ``of`` is expected."""
        return of == "object" or of in self.ancestors(typ)

    def callables(self) -> list[str]:
        """Names of every action and script, for error messages."""
        return sorted([*self.actions, *self.scripts])


@dataclass(frozen=True)
class Problem:
    """A problem of a domain: its objects (constants included), initial state and goal."""

    name: str
    domain: Domain
    objects: Mapping[str, str]
    init: frozenset[Atom]
    goal: Dnf
    path: str
    # unified-planning's reading of the domain and problem files, or a Deferred one.
    up_reading: Any = field(default=None, compare=False, repr=False)

    @property
    def up_problem(self) -> Any:
        """unified-planning's reading of the domain and problem files (None where there is
        none, as for a what-if's changed problem)."""
        return resolve(self.up_reading)


def binding_of(params: tuple[Param, ...], args: tuple[str, ...]) -> dict[str, str]:
    """Map parameter names to the call's arguments (arity checked by the caller)."""
    return {p.name: a for p, a in zip(params, args, strict=True)}


def action_atoms(action: Action, binding: Mapping[str, str]) -> frozenset[Atom]:
    """The ground atoms an action's Π, Ω, Σ and Φ mention: the *relevant* atoms it records."""
    lits: list[Literal] = []
    for dnf in (action.pre, action.operating):
        lits.extend(lit for c in dnf for lit in c)
    lits.extend(action.effects)
    lits.extend(lit for f in action.failures for lit in f.literals)
    return frozenset(lit.atom.ground(binding) for lit in lits if lit.atom.pred != EQUALITY)


class Grounded:
    """The ground formulas of the calls an evaluator makes, each grounded once: conditions,
    effects and GOTO conditions of a call are the same every time it is reached, and
    grounding them anew is much of an evaluator's work otherwise."""

    def __init__(self) -> None:
        self._bindings: dict[tuple[str, tuple[str, ...]], dict[str, str]] = {}
        self._conditions: dict[tuple[str, tuple[str, ...]], tuple[Dnf, Dnf]] = {}
        self._effects: dict[tuple[str, tuple[str, ...]], Conj] = {}
        self._gotos: dict[tuple[str, tuple[str, ...], int], Dnf] = {}
        self._touched: dict[tuple[str, tuple[str, ...]], tuple[Atom, ...]] = {}

    def binding(self, target: Action | Script, args: tuple[str, ...]) -> dict[str, str]:
        """``target``'s parameters bound to ``args`` (shared: not to be changed)."""
        key = (target.name, args)
        b = self._bindings.get(key)
        if b is None:
            b = self._bindings[key] = binding_of(target.params, args)
        return b

    def conditions(self, target: Action | Script, args: tuple[str, ...]) -> tuple[Dnf, Dnf]:
        """The ground pre-condition Π and operating condition Ω of ``target(args)``."""
        key = (target.name, args)
        c = self._conditions.get(key)
        if c is None:
            b = self.binding(target, args)
            c = self._conditions[key] = (ground_dnf(target.pre, b),
                                         ground_dnf(target.operating, b))
        return c

    def effect(self, target: Action | Script, args: tuple[str, ...]) -> Conj:
        """The ground effects of an action, or the success condition Σ of a script."""
        key = (target.name, args)
        e = self._effects.get(key)
        if e is None:
            e = self._effects[key] = ground_conj(
                target.effects if isinstance(target, Action) else target.effect,
                self.binding(target, args))
        return e

    def touched(self, target: Action | Script, args: tuple[str, ...]) -> tuple[Atom, ...]:
        """Every ground atom that ``target(args)``'s own conditions, effects or Σ, failure
        modes and goal mention, in a fixed order (not those of the steps it calls)."""
        key = (target.name, args)
        t = self._touched.get(key)
        if t is None:
            b = self.binding(target, args)
            pre, op = self.conditions(target, args)
            conjs: list[Conj] = [*pre, *op]
            if isinstance(target, Action):
                conjs += [ground_conj(g.literals, b) for g in target.groups]
                conjs += [ground_conj(f.literals, b) for f in target.failures]
            else:
                conjs.append(self.effect(target, args))
                conjs += [ground_conj(f.literals, b) for f in target.failures]
                conjs += list(target.goal or ())
            t = self._touched[key] = tuple(lit.atom for c in conjs for lit in c)
        return t

    def goto(self, script: Script, args: tuple[str, ...], pc: int) -> Dnf:
        """The ground condition of the ``IF φ GOTO n`` at step ``pc`` of ``script(args)``."""
        key = (script.name, args, pc)
        c = self._gotos.get(key)
        if c is None:
            step = script.body[pc]
            assert isinstance(step, Goto)
            c = self._gotos[key] = ground_dnf(step.condition, self.binding(script, args))
        return c


def primitives_of(domain: Domain, target: Action | Script, args: tuple[str, ...]
                  ) -> tuple[set[str], set[str]]:
    """The primitive actions and the objects a ground task can reach, through every script
    it calls."""
    actions: set[str] = set()
    objects: set[str] = set(args)
    seen: set[tuple[str, tuple[str, ...]]] = set()
    todo: list[tuple[Action | Script, tuple[str, ...]]] = [(target, args)]
    while todo:
        t, a = todo.pop()
        if (t.name, a) in seen:
            continue
        seen.add((t.name, a))
        objects.update(a)
        if isinstance(t, Action):
            actions.add(t.name)
            continue
        b = binding_of(t.params, a)
        for step in t.body:
            if isinstance(step, Goto):
                continue
            assert isinstance(step, Call)
            inner = tuple(b.get(x, x) for x in step.args)
            todo.append((domain.actions.get(step.name) or domain.scripts[step.name], inner))
    return actions, objects
