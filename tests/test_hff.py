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
