"""A prepared problem as pyperplan's own problem, converted once and searched many times.

The ``eliminate`` method (:mod:`selfassess.planner.candidates`) plans again and again with
compiled actions taken out. Through unified-planning each of those searches clones the
ground problem, works out its kind, converts it to pyperplan's classes action by action,
and only then grounds and searches: most of a search's time, where the search itself is
pyperplan's greedy best-first with hFF. A :class:`GroundTask` is the prepared problem
converted once (by up-pyperplan's own converter, so what pyperplan reads is what it reads
through unified-planning); a search with some actions forbidden drops them from its
actions and grounds and searches as up-pyperplan's engine does (``_ground``, the
heuristic, ``_search``; its hFF computed by :mod:`selfassess.planner.hff`, to pyperplan's
values), so every plan is the one the engine returns for the problem with those actions
removed. It holds no unified-planning object, so it is kept in the cache
(:func:`selfassess.planner.grounding.prepare_cached`) and searched without
unified-planning loaded at all; and since a search's plan depends on nothing but the task
and what it forbids, each is kept in the cache too, under those.

A lifted problem (which pyperplan grounds itself) is searched as a task too, its ground
actions put in order of name; what it forbids are ground instances, dropped from the
ground task after pyperplan's grounding, so after its relevance analysis: an operator
relevant only through a forbidden instance stays in the task (it cannot reach the goal,
and the plan does not use it). It is not kept in the cache.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from itertools import pairwise
from typing import Any

from selfassess.domains import cache

# The engine parameters a task searches with (up-pyperplan's EngineImpl takes these two).
PARAMETERS = ("search", "heuristic")


@dataclass(frozen=True)
class GroundTask:
    """A prepared ground problem in pyperplan's classes, and how to search it."""

    name: str
    types: Any
    predicates: Mapping[str, Any]
    actions: Mapping[str, Any]  # compiled action name -> pyperplan Action, in order
    objects: Mapping[str, Any]
    init: tuple[Any, ...]
    goal: tuple[Any, ...]
    search: str
    heuristic: str
    # The cache key of exactly this task (None: not kept): each search's plan is kept in
    # the cache under it and the forbidden actions, since it is a function of the two.
    key: str | None = None
    # A lifted problem, which pyperplan grounds: its actions have parameters, and what is
    # forbidden are ground instances, named ``action arg ...`` (those of ``banned`` always).
    lifted: bool = False
    banned: frozenset[str] = frozenset()

    def without(self, names: frozenset[str]) -> GroundTask:
        """The task without the compiled actions ``names`` (of a lifted task: without the
        ground instances ``names``)."""
        if self.lifted:
            return replace(self, key=self._key("without", names), banned=self.banned | names)
        return self.without_schemas(names, "without")

    def without_schemas(self, names: frozenset[str], tag: str = "without-schemas"
                        ) -> GroundTask:
        """The task without the actions ``names`` and every ground instance of them."""
        kept = {n: a for n, a in self.actions.items() if n not in names}
        return replace(self, actions=kept, key=self._key(tag, names))

    def _key(self, tag: str, names: frozenset[str]) -> str | None:
        return None if self.key is None else cache.key(tag, self.key, sorted(names))

    def solve(self, forbidden: frozenset[str] = frozenset(), prior: Prior | None = None
              ) -> tuple[str, ...] | None:
        """The compiled action names of the plan pyperplan finds without ``forbidden``
        (None: none exists, which greedy best-first search proves); of a lifted task, the
        ground instances, ``action arg ...``. ``prior`` (:meth:`recording`) lends hFF
        values where they are this search's too (planner/hff.py): the same plan, sooner."""
        return self._solve(forbidden, prior, False)[0]

    def recording(self) -> tuple[tuple[str, ...] | None, Prior | None]:
        """:meth:`solve` without anything forbidden, and what its search evaluated, for
        the searches of this task without some actions (None: the plan came from the
        cache, or the heuristic is not hFF)."""
        return self._solve(frozenset(), None, True)

    def _solve(self, forbidden: frozenset[str], prior: Prior | None, record: bool
               ) -> tuple[tuple[str, ...] | None, Prior | None]:
        k = None if self.key is None else cache.key("search", self.key, sorted(forbidden))
        hit = cache.load("search", k) if k is not None else None
        if isinstance(hit, tuple) and hit and hit[0] == "found":
            return tuple(hit[1]), None
        if hit == ("none",):
            return None, None
        found, made = self._search(forbidden, prior, record)
        if k is not None:
            cache.store("search", k, ("none",) if found is None else ("found", found))
        return found, made

    def numbered(self, forbidden: frozenset[str] = frozenset()) -> Any:
        """pyperplan's ground task without ``forbidden``, its facts numbered (:func:`_numbered`):
        what a search searches."""
        from pyperplan.pddl.pddl import Domain, Problem
        from pyperplan.planner import _ground

        domain = Domain(f"domain_{self.name}", self.types, dict(self.predicates),
                        {n: a for n, a in self.actions.items() if n not in forbidden})
        # Fresh containers: pyperplan's grounding adds the constants to the objects.
        problem = Problem(self.name, domain, dict(self.objects), list(self.init),
                          list(self.goal))
        task = _numbered(_ground(problem))
        if self.lifted:
            # pyperplan grounds a lifted action over sets of object names, so its operators
            # come out in an order that changes with the process's hash seed, and with them
            # the search's ties (which operator's successor comes first, which achiever is
            # pushed first): in order of name, the order is the same in every process.
            banned = self.banned | forbidden  # ground instances: "(action arg ...)"
            task.operators = sorted((op for op in task.operators
                                     if op.name[1:-1] not in banned), key=lambda op: op.name)
        return task

    def _search(self, forbidden: frozenset[str], prior: Prior | None, record: bool
                ) -> tuple[tuple[str, ...] | None, Prior | None]:
        from pyperplan.planner import HEURISTICS, SEARCHES, _search

        from selfassess.planner.hff import FF

        task = self.numbered(forbidden)
        made = None
        if self.heuristic == "hff":
            # hFF, the default, by planner/hff.py: pyperplan's values, each state's once.
            without = prior.without(task) if prior is not None else None
            lent = prior.record if prior is not None and without is not None else None
            heuristic = FF(task, record=record, prior=lent, without=without or ())
            if heuristic.record is not None:
                made = Prior(task.fact_names, tuple(op.name for op in task.operators),
                             heuristic.record)
        else:
            heuristic = HEURISTICS[self.heuristic](task)
        found = _search(task, SEARCHES[self.search], heuristic)
        if found is None:
            return None, made
        if self.lifted:
            return tuple(op.name[1:-1] for op in found), made
        return tuple(op.name[1:-1].split(" ")[0] for op in found), made


@dataclass(frozen=True)
class Prior:
    """What a search of a task evaluated (:class:`selfassess.planner.hff.Record`), with
    the task's facts and operators by name."""

    facts: tuple[str, ...]
    operators: tuple[str, ...]
    record: Any

    def without(self, task: Any) -> tuple[int, ...] | None:
        """The indices of this task's operators that ``task`` does not have, where
        ``task`` is this one without them: the same facts, numbered alike, and the other
        operators in the same order (else None: its values are not this task's)."""
        if task.fact_names != self.facts:
            return None
        names = [op.name for op in task.operators]
        at = {n: i for i, n in enumerate(self.operators)}
        if len(at) != len(self.operators) or len(set(names)) != len(names):
            return None  # operators by name are not one to one
        index = [at.get(n, -1) for n in names]
        if -1 in index or any(a >= b for a, b in pairwise(index)):
            return None
        kept = set(index)
        return tuple(i for i in range(len(self.operators)) if i not in kept)


def _numbered(task: Any) -> Any:
    """``task`` with its facts numbered in sorted order, searched as it is searched.

    pyperplan's facts are strings in sets, and its heuristics break ties between equally
    distant facts in the order they come out of those sets; a string's hash, and with it
    that order, changes from one Python process to the next (``PYTHONHASHSEED``). With
    string facts one process in six found another set of candidates for the large gear;
    an integer hashes to itself, so numbered facts come out of their sets in one order in
    every process, and the same problem gives the same plans everywhere.
    """
    from pyperplan.task import Operator, Task

    number = {f: i for i, f in enumerate(sorted(task.facts))}

    def facts(of: Any) -> frozenset[int]:
        return frozenset(sorted(number[f] for f in of))

    ops = [Operator(op.name, facts(op.preconditions), facts(op.add_effects),
                    facts(op.del_effects)) for op in task.operators]
    out = Task(task.name, set(range(len(number))), facts(task.initial_state),
               facts(task.goals), ops)
    out.fact_names = tuple(number)  # fact i's name: what another task's numbering is held to
    return out


def searchable(params: Mapping[str, Any]) -> bool:
    """Whether a pyperplan engine with these parameters searches as a task does: a known
    search with a heuristic (the blind searches and anything else go through
    unified-planning)."""
    from pyperplan.planner import HEURISTICS, SEARCHES

    return set(params) <= set(PARAMETERS) and params.get("search") in SEARCHES and \
        params.get("search") not in ("bfs", "ids", "sat") and \
        params.get("heuristic") in HEURISTICS


def convert(up_problem: Any, params: Mapping[str, Any], lifted: bool = False) -> GroundTask:
    """The unified-planning problem ``up_problem`` (ground, or ``lifted``) as a task,
    converted by up-pyperplan's engine (its converters, which its ``_solve`` calls on every
    search)."""
    from up_pyperplan.engine import EngineImpl

    engine = EngineImpl(**dict(params))
    engine.pyp_types = {}
    domain = engine._convert_domain(up_problem)
    problem = engine._convert_problem(domain, up_problem)
    # The types as a list (up-pyperplan gives pyperplan a view of its dict, which pickle
    # cannot write; pyperplan's grounding reads the types off the objects and parameters).
    return GroundTask(problem.name, list(engine.pyp_types.values()), domain.predicates,
                      domain.actions,
                      problem.objects, tuple(problem.initial_state), tuple(problem.goal),
                      str(params["search"]), str(params["heuristic"]), lifted=lifted)
