"""k candidate plans that differ in what the robot does.

How the k plans are chosen (docs/guides/planning.md):

1. A pool of plans comes from one of three methods:
   - ``eliminate`` (default; any engine, pyperplan included): plan, then for each ground
     action the plan uses (one disjunct of its pre-condition at a time), plan again with that
     action forbidden, breadth first, until k distinct plans are found or the budget of
     searches is spent. Each new plan avoids something an earlier one did.
   - ``topk``: SymK's top-k enumeration (loopless), k × 4 plans by cost.
   - ``diverse``: the ``forbiditerative`` package's diverse planner, k × 3 plans.
2. Each plan is *reduced*: a step whose removal leaves the plan valid in the deterministic
   model (a second pickup of a held part, a closeGripper at the end) is removed.
3. Plans are compared in a *canonical order*: the partial order of their steps (a step must
   follow an earlier one it interferes with: it needs, adds or deletes an atom the other
   adds, deletes or needs) linearised lexicographically. Plans that differ only in the order
   of independent steps have the same canonical order and count once.
4. The first k distinct plans, in the order found, are the candidates.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import islice

from selfassess.domains.errors import PlanningError
from selfassess.domains.model import (
    Atom,
    Grounded,
    Problem,
    apply,
    binding_of,
    dnf_holds,
    ground_conj,
    ground_dnf,
)
from selfassess.planner.ahead import Ahead
from selfassess.planner.engines import (
    EngineSpec,
    Prepared,
    Solved,
    Step,
    solve_here,
)
from selfassess.planner.isolate import WorkerTimeout, own_directory, run_isolated

METHODS = ("eliminate", "topk", "diverse")


@dataclass(frozen=True)
class Candidate:
    """A candidate plan and how it was found."""

    steps: tuple[Step, ...]
    origin: str


@dataclass(frozen=True)
class Candidates:
    """The candidates, the planner's status and the numbers behind the search."""

    plans: tuple[Candidate, ...]
    status: str
    searches: int
    seconds: float
    duplicates: int
    costs: tuple[int | None, ...] = ()  # each plan's cost under the domain's own costs


def trace(steps: Sequence[Step], problem: Problem,
          ground: Grounded | None = None) -> list[frozenset[int]] | None:
    """The set of Π disjuncts that holds at each step in the deterministic model, or None
    when the plan does not run or does not reach the goal. ``ground`` keeps the ground
    formulas of the steps between calls (reducing a plan traces it once a step)."""
    from selfassess.domains.ground import pre_set

    ground = ground if ground is not None else Grounded()
    state = problem.init
    out = []
    for name, args in steps:
        action = problem.domain.actions[name]
        piset = pre_set(action, args, state)
        if not piset or not dnf_holds(ground.conditions(action, args)[1], state):
            return None
        out.append(piset)
        state = apply(state, ground.effect(action, args))
    return out if dnf_holds(problem.goal, state) else None


def valid(steps: Sequence[Step], problem: Problem) -> bool:
    """Whether a plan runs and reaches the goal in the deterministic model."""
    return trace(steps, problem) is not None


def reduce(steps: Sequence[Step], problem: Problem) -> tuple[Step, ...]:
    """Remove steps, last first, while the plan stays valid and every other step still starts
    under the same pre-condition disjuncts (a grasp before a pickup is not redundant: without
    it the pickup must grasp by itself, another way of acting)."""
    out = list(steps)
    ground = Grounded()
    base = trace(out, problem, ground)
    if base is None:
        return tuple(out)
    i = len(out) - 1
    while i >= 0:
        trial = out[:i] + out[i + 1:]
        t = trace(trial, problem, ground)
        if t is not None and t == base[:i] + base[i + 1:]:
            out, base = trial, t
        i -= 1
    return tuple(out)


def _touch(problem: Problem, step: Step) -> tuple[set[Atom], set[Atom]]:
    """Atoms a step reads (Π, Ω) and writes (Σ)."""
    action = problem.domain.actions[step[0]]
    b = binding_of(action.params, step[1])
    reads = {lit.atom for dnf in (action.pre, action.operating) for c in ground_dnf(dnf, b)
             for lit in c}
    writes = {lit.atom for lit in ground_conj(action.effects, b)}
    return reads, writes


def canonical(steps: Sequence[Step], problem: Problem) -> tuple[Step, ...]:
    """The lexicographically least linearisation of the plan's partial order."""
    n = len(steps)
    touch = [_touch(problem, s) for s in steps]
    preds: list[set[int]] = [set() for _ in range(n)]
    for j in range(n):
        rj, wj = touch[j]
        for i in range(j):
            ri, wi = touch[i]
            if wi & (rj | wj) or ri & wj:
                preds[j].add(i)
    indeg = [len(p) for p in preds]
    succ: list[list[int]] = [[] for _ in range(n)]
    for j, ps in enumerate(preds):
        for i in ps:
            succ[i].append(j)
    heap = [(_key(steps[i]), i) for i in range(n) if indeg[i] == 0]
    heapq.heapify(heap)
    order: list[Step] = []
    while heap:
        _, i = heapq.heappop(heap)
        order.append(steps[i])
        for j in succ[i]:
            indeg[j] -= 1
            if indeg[j] == 0:
                heapq.heappush(heap, (_key(steps[j]), j))
    return tuple(order)


def _key(step: Step) -> str:
    return f"{step[0]} {' '.join(step[1])}"


class _Pool:
    def __init__(self, problem: Problem, k: int) -> None:
        self.problem = problem
        self.k = k
        self.seen: set[tuple[Step, ...]] = set()
        self.plans: list[Candidate] = []
        self.duplicates = 0

    def offer(self, steps: Sequence[Step], origin: str) -> bool:
        reduced = reduce(steps, self.problem)
        key = canonical(reduced, self.problem)
        if key in self.seen:
            self.duplicates += 1
            return False
        self.seen.add(key)
        self.plans.append(Candidate(reduced, origin))
        return True

    @property
    def full(self) -> bool:
        return len(self.plans) >= self.k


def _eliminate(spec: EngineSpec, prepared: Prepared, problem: Problem, k: int,
               timeout: float | None, budget: int, costs: Mapping[str, int] | None
               ) -> tuple[list[Candidate], str, int, int]:
    pool = _Pool(problem, k)
    queue: list[frozenset[str]] = [frozenset()]
    tried: set[frozenset[str]] = set()
    status = "UNSOLVABLE_INCOMPLETELY"
    searches = 0
    known: dict[str, Step] = dict(prepared.original)  # grows for a lifted problem
    # The same plans, searched on one task, the queue's next sets run ahead on the other
    # cores once the searches are slow enough to be worth it (planner/ahead.py).
    ahead = Ahead(prepared) if prepared.task is not None and costs is None else None
    try:
        while queue and not pool.full and searches < budget:
            forbidden = queue.pop(0)
            if forbidden in tried:
                continue
            tried.add(forbidden)
            if ahead is not None:
                upcoming = (s for s in queue if s not in tried)
                res = ahead.solve(forbidden, islice(upcoming, budget - searches - 1))
            elif forbidden:
                try:  # a lifted problem forbids by equality, which some engines refuse
                    res = solve_here(spec, prepared.without_compiled(forbidden), timeout, costs,
                                     1)
                except Exception:
                    searches += 1
                    continue
            else:
                res = solve_here(spec, prepared, timeout, costs, 1)
            searches += 1
            if not forbidden:
                status = res.status
            if not res.compiled:
                continue
            known.update(res.original)
            names = res.compiled[0]
            what = "first plan" if not forbidden else \
                "avoiding " + ", ".join(sorted(_show(prepared, known[n], n) for n in forbidden))
            pool.offer(res.plans[0], what)
            for name in dict.fromkeys(names):
                queue.append(forbidden | {name})
    finally:
        if ahead is not None:
            ahead.close()
    return pool.plans, status, searches, pool.duplicates


def _show(prepared: Prepared, step: Step, name: str) -> str:
    text = f"{step[0]}({', '.join(step[1])})"
    i = prepared.disjunct.get(name)
    several = len(prepared.problem_pre(step[0])) > 1
    return f"{text} under Π_{i + 1}" if i is not None and several else text


def _topk(spec: EngineSpec, prepared: Prepared, problem: Problem, k: int,
          timeout: float | None, costs: Mapping[str, int] | None
          ) -> tuple[list[Candidate], str, int, int]:
    res: Solved = solve_here(spec, prepared, timeout, costs, 4 * k)
    pool = _Pool(problem, k)
    for i, steps in enumerate(res.plans, start=1):
        if pool.full:
            break
        pool.offer(steps, f"top-k plan {i}")
    return pool.plans, res.status, 1, pool.duplicates


def _diverse(problem: Problem, k: int, timeout: float | None
             ) -> tuple[list[Candidate], str, int, int]:
    from pathlib import Path

    try:
        from forbiditerative import planners
    except ImportError:
        raise PlanningError("the 'diverse' method needs the forbiditerative package "
                            "(pip install forbiditerative)") from None
    domain_file, problem_file = Path(problem.domain.domain_path).resolve(), \
        Path(problem.path).resolve()
    # forbiditerative leaves its work (found_plans/, sas_plan.*) in the working directory:
    # give it one of its own (this runs in an isolated worker process).
    with own_directory("selfassess-diverse-"):
        out = planners.plan_diverse_agl(domain_file, problem_file, 3 * k,
                                        timeout=int(timeout) if timeout else None)
    pool = _Pool(problem, k)
    for i, plan in enumerate((out or {}).get("plans", []), start=1):
        steps = []
        for text in plan["actions"]:
            name, *args = text.lower().split()
            steps.append((name, tuple(args)))
        if valid(steps, problem) and not pool.full:
            pool.offer(steps, f"diverse plan {i}")
    status = "SOLVED_SATISFICING" if pool.plans else "UNSOLVABLE_INCOMPLETELY"
    return pool.plans, status, 1, pool.duplicates


def _run(method: str, spec: EngineSpec, prepared: Prepared, problem: Problem, k: int,
         timeout: float | None, budget: int, costs: Mapping[str, int] | None
         ) -> tuple[list[Candidate], str, int, int]:
    if method == "eliminate":
        return _eliminate(spec, prepared, problem, k, timeout, budget, costs)
    if method == "topk":
        return _topk(spec, prepared, problem, k, timeout, costs)
    return _diverse(problem, k, timeout)


def candidates(problem: Problem, spec: EngineSpec, prepared: Prepared, *, k: int,
               method: str = "eliminate", timeout: float | None = 60.0,
               budget: int | None = None, costs: Mapping[str, int] | None = None
               ) -> Candidates:
    """Up to ``k`` distinct candidate plans (see the module docstring for how)."""
    import time

    if method not in METHODS:
        raise PlanningError(f"unknown method '{method}'; valid: {', '.join(METHODS)}")
    if k < 1:
        raise PlanningError("k must be at least 1")
    t0 = time.perf_counter()
    # top-k is one anytime search, the engine's own timeout its bound; the other methods run
    # up to a budget of searches, each with the timeout. (An anytime planner whose process
    # died leaves unified-planning waiting on its queue: the worker's limit is what ends it.)
    limit = None if timeout is None else \
        timeout if method == "topk" else timeout * (budget or 4 * k + 8)
    try:
        plans, status, searches, dups = run_isolated(
            _run, method, spec, prepared, problem, k, timeout, budget or 4 * k + 8, costs,
            timeout=limit)
    except WorkerTimeout:
        plans, status, searches, dups = [], "TIMEOUT", 0, 0
    except MemoryError:
        plans, status, searches, dups = [], "MEMOUT", 0, 0
    except PlanningError:
        raise
    except Exception as exc:  # an engine's own failure: say which and what it said
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PlanningError(f"planner '{spec.name}' failed: {msg}") from exc
    return Candidates(tuple(plans), status, searches, time.perf_counter() - t0, dups,
                      tuple(prepared.step_cost(c.steps) for c in plans))
