"""Planning engines through unified-planning, and the problem prepared for them.

Engines are chosen by name from :data:`ENGINES`; each is a unified-planning engine provided
by a package of its own (pyperplan, the default, by ``up-pyperplan``). A problem is prepared
once per command: grounded with unified-planning's grounder and, where the engine cannot take
them, with disjunctive and negative pre-conditions compiled away (always so when action costs
are set, since a cost belongs to one disjunct of an action's pre-condition). Every compiled
ground action is mapped back to the domain's action and arguments, so the user never sees a
compiled name. Calls run in an isolated worker (:mod:`selfassess.planner.isolate`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from selfassess.domains.errors import PlanningError, Position, choices
from selfassess.domains.model import Call, Problem
from selfassess.planner.isolate import WorkerTimeout, run_isolated
from selfassess.planner.planfile import Plan

Step = tuple[str, tuple[str, ...]]


@dataclass(frozen=True)
class EngineSpec:
    """A planning engine: its unified-planning name, parameters and what it honours."""

    name: str
    up_name: str
    package: str
    params: tuple[tuple[str, Any], ...] = ()
    costs: bool = False
    topk: bool = False
    timeout: bool = True  # takes a timeout of its own (else the worker's limit alone)
    about: str = ""


ENGINES: dict[str, EngineSpec] = {
    spec.name: spec for spec in (
        EngineSpec("pyperplan", "pyperplan", "up-pyperplan",
                   (("search", "gbf"), ("heuristic", "hff")), timeout=False,
                   about="greedy best-first search with hFF (no action costs)"),
        EngineSpec("fast-downward", "fast-downward", "up-fast-downward",
                   about="LAMA-first, satisficing (ignores action costs)"),
        EngineSpec("fast-downward-opt", "fast-downward-opt", "up-fast-downward", costs=True,
                   about="A* with an admissible heuristic: cost-optimal"),
        EngineSpec("symk", "symk", "up-symk", costs=True, topk=True,
                   about="symbolic search: top-k plans by cost"),
        EngineSpec("symk-opt", "symk-opt", "up-symk", costs=True, topk=True,
                   about="symbolic search, cost-optimal"),
    )
}
DEFAULT_ENGINE = "pyperplan"


def _factory() -> Any:
    from unified_planning.shortcuts import get_environment

    env = get_environment()
    env.credits_stream = None  # engines' banners would clutter reports
    return env.factory


def installed_engines() -> list[str]:
    """Names of the engines whose packages are installed."""
    available = set(_factory().engines)
    return [name for name, spec in ENGINES.items() if spec.up_name in available]


def engine_spec(name: str, *, costs: bool = False, topk: bool = False) -> EngineSpec:
    """The engine called ``name``, checked to be installed and to do what is asked."""
    spec = ENGINES.get(name)
    if spec is None:
        raise PlanningError(f"unknown planner '{name}'; valid: {choices(ENGINES)}")
    if spec.up_name not in _factory().engines:
        raise PlanningError(f"planner '{name}' is not installed (pip install {spec.package}); "
                            f"installed: {choices(installed_engines())}")
    if costs and not spec.costs:
        able = [n for n in installed_engines() if ENGINES[n].costs]
        raise PlanningError(f"planner '{name}' ignores action costs ({spec.about}); for "
                            f"risk-aware planning use one of: {choices(able)}")
    if topk and not spec.topk:
        able = [n for n in installed_engines() if ENGINES[n].topk]
        raise PlanningError(f"planner '{name}' cannot enumerate the k best plans; use one of: "
                            f"{choices(able)}")
    return spec


@dataclass
class Prepared:
    """A problem grounded and compiled for an engine, with the way back to the domain."""

    up_problem: Any
    original: Mapping[str, Step]  # compiled action name -> (domain action, arguments)
    disjunct: Mapping[str, int] = field(default_factory=dict)  # compiled name -> Π_i index
    source: str = ""
    disjuncts: Mapping[str, int] = field(default_factory=dict)  # domain action -> how many Π_i

    def problem_pre(self, action: str) -> range:
        """The indices of a domain action's pre-condition disjuncts."""
        return range(self.disjuncts.get(action, 1))

    def without_compiled(self, forbidden: frozenset[str]) -> Prepared:
        """The same problem without some compiled actions (by their names)."""
        q = self.up_problem.clone()
        keep = [a for a in q.actions if a.name not in forbidden]
        q.clear_actions()
        q.add_actions(keep)
        return Prepared(q, self.original, self.disjunct, self.source, self.disjuncts)

    def without_actions(self, actions: frozenset[str]) -> Prepared:
        """The same problem without any ground instance of some domain actions (by name):
        plans for a robot that cannot do them."""
        return self.without_compiled(frozenset(
            a.name for a in self.up_problem.actions
            if a.name in self.original and self.original[a.name][0] in actions))


def prepare(problem: Problem, spec: EngineSpec, *, split_disjuncts: bool = False) -> Prepared:
    """Ground the problem and compile away what the engine cannot take."""
    from unified_planning.engines import CompilationKind
    from unified_planning.plans import ActionInstance
    from unified_planning.shortcuts import Compiler

    _factory()
    p = problem.up_problem
    steps: list[tuple[Any, str | None]] = [(CompilationKind.GROUNDING, "up_grounder")]
    engine_cls = _factory().engine(spec.up_name)
    needs_removal = split_disjuncts or not engine_cls.supports(p.kind)
    if needs_removal:
        steps.append((CompilationKind.DISJUNCTIVE_CONDITIONS_REMOVING, None))
    results: list[Any] = []
    negative_at = -1  # index of the negative-condition remover's result, if it ran
    try:
        for kind, name in steps:
            with (Compiler(name=name) if name else
                  Compiler(problem_kind=p.kind, compilation_kind=kind)) as c:
                res = c.compile(p, kind)
            results.append(res)
            p = res.problem
        if not engine_cls.supports(p.kind):
            with Compiler(problem_kind=p.kind,
                          compilation_kind=CompilationKind.NEGATIVE_CONDITIONS_REMOVING) as c:
                res = c.compile(p, CompilationKind.NEGATIVE_CONDITIONS_REMOVING)
            negative_at = len(results)
            results.append(res)
            p = res.problem
    except Exception as exc:  # unified-planning's compilers raise many types
        raise PlanningError(f"unified-planning could not compile the problem for "
                            f"'{spec.name}': {exc}") from exc
    original: dict[str, Step] = {}
    disjunct: dict[str, int] = {}
    for a in p.actions:
        inst = ActionInstance(a)
        split = a  # the action as the disjunctive remover made it, negations intact
        for i in range(len(results) - 1, -1, -1):
            inst = results[i].map_back_action_instance(inst)
            if i == negative_at:
                split = inst.action
        name = inst.action.name.lower()
        original[a.name] = (name, tuple(str(x).lower() for x in inst.actual_parameters))
        if needs_removal:
            disjunct[a.name] = _disjunct_of(problem, name, original[a.name][1], split)
    counts = {name: len(a.pre) for name, a in problem.domain.actions.items()}
    return Prepared(p, original, disjunct, problem.path, counts)


def _disjunct_of(problem: Problem, name: str, args: tuple[str, ...], compiled: Any) -> int:
    """Which Π_i of the domain action a compiled action stands for (by its pre-condition)."""
    from selfassess.domains.formulas import dnf_of
    from selfassess.domains.model import binding_of, ground_conj

    action = problem.domain.actions[name]
    if len(action.pre) <= 1:
        return 0
    env = compiled.environment
    mine = dnf_of(env.expression_manager.And(compiled.preconditions), env)
    want = {str(lit) for lit in (mine[0] if mine else ())}
    b = binding_of(action.params, args)
    for i, conj in enumerate(action.pre):
        if {str(lit) for lit in ground_conj(conj, b)} <= want:
            return i
    return 0


@dataclass(frozen=True)
class Solved:
    """What an engine returned: unified-planning's status name and the plans, mapped back."""

    status: str
    plans: tuple[tuple[Step, ...], ...]
    seconds: float
    compiled: tuple[tuple[str, ...], ...] = ()  # the same plans as compiled action names


POSITIVE = ("SOLVED_SATISFICING", "SOLVED_OPTIMALLY", "INTERMEDIATE")


def solve_here(spec: EngineSpec, prepared: Prepared, timeout: float | None,
               costs: Mapping[str, int] | None, k: int) -> Solved:
    """Run the engine in this process (callers run it in an isolated worker)."""
    import unified_planning.model.metrics as metrics
    from unified_planning.shortcuts import AnytimePlanner, Int, OneshotPlanner

    _factory()
    q = prepared.up_problem
    if costs is not None:
        q = q.clone()
        q.add_quality_metric(metrics.MinimizeActionCosts(
            {a: Int(costs.get(a.name, 1)) for a in q.actions}))
    t0 = time.perf_counter()
    plans: list[tuple[str, ...]] = []
    status = "UNSOLVABLE_INCOMPLETELY"
    if k > 1:
        params = {"number_of_plans": k, "loopless": True}
        with AnytimePlanner(name=spec.up_name, params=params) as planner:
            for res in planner.get_solutions(q, timeout=timeout):
                status = res.status.name
                if res.plan is not None:
                    plans.append(tuple(a.action.name for a in res.plan.actions))
    else:
        with OneshotPlanner(name=spec.up_name, params=dict(spec.params)) as planner:
            res = planner.solve(q, timeout=timeout if spec.timeout else None)
        status = res.status.name
        if res.plan is not None:
            plans.append(tuple(a.action.name for a in res.plan.actions))
    if plans and status not in POSITIVE:
        status = "SOLVED_SATISFICING"
    steps = tuple(tuple(prepared.original[n] for n in plan) for plan in plans)
    return Solved(status, steps, time.perf_counter() - t0, tuple(plans))


def solve(spec: EngineSpec, prepared: Prepared, *, timeout: float | None = 60.0,
          costs: Mapping[str, int] | None = None, k: int = 1) -> Solved:
    """Run the engine (``k`` > 1: its top-k enumeration) in an isolated worker; ``costs``
    maps compiled action names to integer costs."""
    try:
        return run_isolated(solve_here, spec, prepared, timeout, costs, k, timeout=timeout)
    except WorkerTimeout:
        return Solved("TIMEOUT", (), float(timeout or 0))
    except PlanningError:
        raise
    except Exception as exc:  # an engine's own failure: say which and what it said
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PlanningError(f"planner '{spec.name}' failed: {msg}") from exc


def to_plan(steps: tuple[Step, ...], source: str) -> Plan:
    """Steps as a :class:`Plan` (positions name the planner that produced it)."""
    return Plan(tuple(Call(n, a, Position(source, i, 1)) for i, (n, a) in
                      enumerate(steps, start=1)), source)
