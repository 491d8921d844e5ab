"""pyperplan's hFF, computed to the same value with less work, and each state's value once.

pyperplan's greedy best-first search evaluates hFF on every successor it generates, before
it looks the state up, so a state reached again is evaluated again; and each evaluation
resets an object per fact and per operator and sums an operator's precondition distances
once per add effect. On the four-kit FetchIt! problem (3,565 operators) that was 5,576
evaluations of 4 ms for 2,126 states: nearly all of a 24 s search.

:class:`FF` is the same computation on lists of numbers: the same Dijkstra pass over the
facts (hAdd's costs), pushing the same entries in the same order with the same tie-breaks,
stopping where pyperplan's stops, and the same count of the cheapest achievers reached back
from the goal; the value is pyperplan's for every state (tests/test_hff.py compares the two
on every state the searches of ten IPC domains and FetchIt! evaluate, and the plans).

What makes the value depend on more than the state is the order of its facts: pyperplan
pushes them in the order ``set(state)`` gives them, and among achievers of equal cost the
first one pushed wins. So a value is remembered under that order, not the state: a state
whose facts come in another order is evaluated again, as pyperplan would.

The eliminate method searches the task again with an operator or two taken out, and those
searches pass through many states the first one evaluated. An operator that lowered no
fact's distance in an evaluation changed nothing in it (no entry, no tie-break, no
achiever): without it the value is the same. So the first search can keep, with each
value, which operators lowered a distance (:class:`Record`), and a search of the task
without some operators takes a value from it wherever none of those did (``prior``). That
holds where the two tasks number their facts and order their operators alike, which the
caller checks (:meth:`selfassess.planner.ground_task.GroundTask.solve`).
"""

from __future__ import annotations

import heapq
from typing import Any

INF = float("inf")
# A record's bound on the values it keeps (each with a byte per operator).
RECORDED = 50_000

# Values of one task by order of a state's facts, each with a byte per operator: 1 where
# the operator lowered a fact's distance in that evaluation.
Record = dict[tuple[int, ...], tuple[float, bytearray]]


class FF:
    """hFF of a numbered pyperplan task (facts ``0 .. n-1``), as pyperplan's hFFHeuristic
    computes it, remembered per order of a state's facts. With ``record``, each value is
    kept in :attr:`record` with the operators that lowered a distance; with ``prior`` (a
    record of the task this one is without the operators ``without``, given by their index
    there), a value is taken from it wherever none of those did."""

    def __init__(self, task: Any, *, record: bool = False, prior: Record | None = None,
                 without: tuple[int, ...] = ()) -> None:
        facts = sorted(task.facts)
        if facts != list(range(len(facts))):
            raise ValueError("FF needs a task whose facts are numbered 0 .. n-1")
        n = len(facts)
        self.start = n  # pyperplan's "start" fact: the operators without preconditions
        ops = list(task.operators)
        # A fact's operators in the order pyperplan lists them (operator order).
        of: list[list[int]] = [[] for _ in range(n + 1)]
        for i, op in enumerate(ops):
            for f in op.preconditions:
                of[f].append(i)
            if not op.preconditions:
                of[n].append(i)
        self.of = [tuple(x) for x in of]
        self.pres = [tuple(op.preconditions) for op in ops]
        # pyperplan's counter starts at the number of preconditions and an operator fires
        # when it reaches zero or below (the start fact takes a precondition-less one to -1).
        self.counts = [len(op.preconditions) for op in ops]
        # The add effects in the order pyperplan iterates them (the frozenset's own).
        self.adds = [tuple(op.add_effects) for op in ops]
        self.names = [op.name for op in ops]
        self.goals = frozenset(task.goals)
        self.memo: dict[tuple[int, ...], float] = {}
        self.evaluations = 0
        self.record: Record | None = {} if record else None
        self.prior, self.without = prior, without
        self.reused = 0  # values taken from ``prior``

    def __call__(self, node: Any) -> float:
        order = tuple(set(node.state))  # the order pyperplan pushes the state's facts in
        value = self.memo.get(order)
        if value is None:
            kept = self.prior.get(order) if self.prior is not None else None
            if kept is not None and not any(kept[1][i] for i in self.without):
                self.reused += 1
                value = self.memo[order] = kept[0]
            else:
                value = self.memo[order] = self._value(order)
        return value

    def _value(self, order: tuple[int, ...]) -> float:
        self.evaluations += 1
        lowered = bytearray(len(self.counts))
        n = self.start
        dist = [INF] * (n + 1)
        dist[n] = 0
        for f in order:
            dist[f] = 0
        achiever = [-1] * n
        count = self.counts[:]
        total = [0] * len(count)  # the sum of an operator's popped preconditions' distances
        expanded = [False] * (n + 1)
        heap: list[tuple[int, int, int]] = [(0, 0, n)]
        tie = 1
        for f in order:
            heap.append((0, tie, f))  # ascending ties at distance 0: already a heap
            tie += 1
        goals = self.goals
        left = len(goals)
        of, adds = self.of, self.adds
        push, pop = heapq.heappush, heapq.heappop
        while left and heap:
            d, _, f = pop(heap)
            if expanded[f]:
                continue
            expanded[f] = True
            if f in goals:
                # A goal's first pop is its expansion: the count of goals popped is the
                # size of pyperplan's achieved_goals.
                left -= 1
            for op in of[f]:
                c = count[op] - 1
                count[op] = c
                t = total[op] + d
                total[op] = t
                if c <= 0:
                    # pyperplan sums the preconditions' distances here, all final: each
                    # was popped, at its least distance, before the operator fired (the
                    # start fact's distance is 0).
                    t += 1
                    for g in adds[op]:
                        if t < dist[g]:
                            dist[g] = t
                            achiever[g] = op
                            lowered[op] = 1
                            push(heap, (t, tie, g))
                            tie += 1
        value = INF if any(dist[g] == INF for g in goals) else self._plan_size(achiever)
        if self.record is not None and len(self.record) < RECORDED:
            self.record[order] = (value, lowered)
        return value

    def _plan_size(self, achiever: list[int]) -> int:
        goals = self.goals
        pres = self.pres
        # The relaxed plan: the cheapest achievers reached back from the goal; pyperplan
        # counts their names, and the value does not depend on the order it walks them in.
        seen = set(goals)
        stack = list(goals)
        plan = set()
        names = self.names
        while stack:
            op = achiever[stack.pop()]
            if op >= 0:
                plan.add(names[op])
                for p in pres[op]:
                    if p not in seen:
                        seen.add(p)
                        stack.append(p)
        return len(plan)
