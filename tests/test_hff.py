"""planner/hff.py against pyperplan's own hFF: the same value for every state a greedy
best-first search evaluates, and for random sets of facts, and the same plans."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import pytest

from selfassess.domains.model import Domain, Problem
from selfassess.planner.engines import engine_spec, prepare
from selfassess.planner.ground_task import _numbered
from selfassess.planner.hff import FF

from conftest import HERE

IPC = Path(HERE) / "data" / "ipc"
# The IPC problems pyperplan's own parser reads (the others have :functions or a predicate
# it refuses); tests/data/ipc/README.md says where each is from.
READABLE = ("blocks", "depot", "driverlog", "gripper", "logistics98", "miconic", "satellite")


class _Node:
    def __init__(self, state: frozenset[int]) -> None:
        self.state = state


class _Both:
    """pyperplan's hFF, with planner/hff.py's value for the same node beside it."""

    def __init__(self, task: Any) -> None:
        from pyperplan.heuristics.relaxation import hFFHeuristic

        self.theirs = hFFHeuristic(task)
        self.ours = FF(task)
        self.pairs: list[tuple[float, float]] = []

    def __call__(self, node: Any) -> float:
        value = self.theirs(node)
        self.pairs.append((value, self.ours(node)))
        return value


def _ipc_task(name: str) -> Any:
    from pyperplan.planner import _ground, _parse

    files = sorted((IPC / name).glob("*.pddl"))
    domain = next(f for f in files if "domain" in f.name)
    problem = next(f for f in files if f != domain)
    return _numbered(_ground(_parse(str(domain), str(problem))))


def _same_search(task: Any) -> list[tuple[float, float]]:
    from pyperplan.planner import SEARCHES, _search

    both = _Both(task)
    theirs = _search(task, SEARCHES["gbf"], both)
    ours = _search(task, SEARCHES["gbf"], FF(task))
    assert theirs is not None
    assert [op.name for op in ours or ()] == [op.name for op in theirs]
    return both.pairs


def _random_states(task: Any, n: int, seed: int) -> list[frozenset[int]]:
    """Sets of facts of every size, not only reachable states: ties between achievers, and
    goals out of reach (an infinite value), come up among them."""
    rng = random.Random(seed)
    facts = sorted(task.facts)
    out = []
    for _ in range(n):
        size = rng.randint(0, len(facts))
        out.append(frozenset(rng.sample(facts, size)))
    return out


@pytest.mark.parametrize("name", READABLE)
def test_ipc_search_evaluates_the_same_values_and_finds_the_same_plan(name: str) -> None:
    task = _ipc_task(name)
    pairs = _same_search(task)
    assert pairs and all(a == b for a, b in pairs)


@pytest.mark.parametrize("name", READABLE)
def test_random_sets_of_facts_have_pyperplans_value(name: str) -> None:
    from pyperplan.heuristics.relaxation import hFFHeuristic

    task = _ipc_task(name)
    theirs, ours = hFFHeuristic(task), FF(task)
    states = _random_states(task, 300, seed=len(name))
    values = [(theirs(_Node(s)), ours(_Node(s))) for s in states]
    assert all(a == b for a, b in values)
    # Both kinds of value were compared: finite ones, and goals out of reach.
    assert any(a == float("inf") for a, _ in values) or name == "miconic"
    assert any(a != float("inf") for a, _ in values)


def test_fetchit_search_evaluates_the_same_values(fetchit: Domain, fetchit_problem: Problem
                                                  ) -> None:
    prepared = prepare(fetchit_problem, engine_spec("pyperplan"))
    assert prepared.task is not None
    pairs = _same_search(prepared.task.numbered())
    assert len(pairs) > 100 and all(a == b for a, b in pairs)


def test_a_state_is_evaluated_once_per_order_of_its_facts(fetchit_problem: Problem) -> None:
    from pyperplan.planner import SEARCHES, _search

    prepared = prepare(fetchit_problem, engine_spec("pyperplan"))
    assert prepared.task is not None
    task = prepared.task.numbered()
    both, ff = _Both(task), FF(task)
    _search(task, SEARCHES["gbf"], both)
    _search(task, SEARCHES["gbf"], ff)
    # pyperplan evaluates a state each time it is generated; FF once per order of its facts.
    assert ff.evaluations == len(ff.memo) < len(both.pairs)


def test_a_task_must_be_numbered() -> None:
    from pyperplan.task import Operator, Task

    task = Task("t", {"a", "b"}, frozenset({"a"}), frozenset({"b"}),
                [Operator("(go)", frozenset({"a"}), frozenset({"b"}), frozenset())])
    with pytest.raises(ValueError, match="numbered"):
        FF(task)


def _lent_values_give_the_same_plans(task: Any) -> tuple[int, int]:
    """For each action of the first plan: the search without it, with and without the
    first search's values lent; (values lent, searches that could take them)."""
    from pyperplan.planner import SEARCHES, _search

    from selfassess.planner.ground_task import Prior

    full = task.numbered()
    first = FF(full, record=True)
    plan = _search(full, SEARCHES["gbf"], first)
    assert plan is not None and first.record is not None
    prior = Prior(full.fact_names, tuple(op.name for op in full.operators), first.record)
    names = dict.fromkeys(op.name[1:-1] if task.lifted else op.name[1:-1].split(" ")[0]
                          for op in plan)
    lent = usable = 0
    for name in names:
        less = task.numbered(frozenset({name}))
        without = prior.without(less)
        if without is None:
            continue
        usable += 1
        assert without  # the forbidden action's operator is one of them
        theirs = _search(less, SEARCHES["gbf"], FF(less))
        helped = FF(less, prior=prior.record, without=without)
        ours = _search(less, SEARCHES["gbf"], helped)
        assert [op.name for op in ours or ()] == [op.name for op in theirs or ()]
        lent += helped.reused
    return lent, usable


def test_a_search_without_an_action_takes_the_first_searchs_values_where_they_hold(
        fetchit_problem: Problem) -> None:
    prepared = prepare(fetchit_problem, engine_spec("pyperplan"))
    assert prepared.task is not None
    lent, usable = _lent_values_give_the_same_plans(prepared.task)
    assert usable > 5 and lent > 100


@pytest.mark.parametrize("name", ["gripper", "satellite"])
def test_values_lent_to_a_lifted_task_give_the_same_plans(name: str) -> None:
    from selfassess.domains import load_domain, load_problem

    files = sorted((IPC / name).glob("*.pddl"))
    domain_file = next(f for f in files if "domain" in f.name)
    domain = load_domain(str(domain_file))
    problem = load_problem(domain, str(next(f for f in files if f != domain_file)))
    prepared = prepare(problem, engine_spec("pyperplan"), grounder="engine")
    assert prepared.task is not None and prepared.task.lifted
    lent, usable = _lent_values_give_the_same_plans(prepared.task)
    assert usable > 5 and lent > 0


def test_a_task_numbered_otherwise_takes_no_values() -> None:
    from types import SimpleNamespace

    from selfassess.planner.ground_task import Prior

    prior = Prior(("a", "b"), ("(x)", "(y)", "(z)"), {})
    def task(facts: tuple[str, ...], ops: list[str]) -> Any:
        return SimpleNamespace(fact_names=facts, operators=[SimpleNamespace(name=n)
                                                            for n in ops])
    assert prior.without(task(("a", "b"), ["(x)", "(z)"])) == (1,)
    assert prior.without(task(("a",), ["(x)", "(z)"])) is None  # other facts
    assert prior.without(task(("a", "b"), ["(z)", "(x)"])) is None  # another order
    assert prior.without(task(("a", "b"), ["(x)", "(w)"])) is None  # an operator it lacks
