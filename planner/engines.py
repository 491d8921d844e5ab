"""Planning engines through unified-planning.

Any installed unified-planning ``OneshotPlanner`` engine is used by its name (the factory's
``engines``); :data:`ENGINES` holds what is known of some (the parameters used by default,
whether they honour action costs, enumerate top-k plans, take a timeout). Options given by
the user (``--planner-option KEY=VALUE``) go to the engine as its parameters. The problem is
prepared for the engine by :mod:`selfassess.planner.grounding`; every compiled action is
mapped back to the domain's action and arguments, so the user never sees a compiled name.
Calls run in an isolated worker (:mod:`selfassess.planner.isolate`).

A search that finds no plan ends in :class:`NoPlan` (exit status 3) or, when a limit was
reached (time, memory), :class:`LimitReached` (exit status 4).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from selfassess.domains.errors import PlanningError, Position, choices
from selfassess.domains.model import Call
from selfassess.planner.grounding import (
    Prepared,
    cached_prepared,
    instance_key,
    prepare,
    prepare_cached,
    up_factory,
)
from selfassess.planner.isolate import WorkerTimeout, own_directory, run_isolated
from selfassess.planner.planfile import Plan
from selfassess.planner.registry import ENGINES, EngineSpec

__all__ = ["ENGINES", "EngineSpec", "LimitReached", "NoPlan", "Prepared", "Solved",
           "cached_prepared", "engine_spec", "installed_engines", "known_spec", "no_plan",
           "prepare", "prepare_cached", "solve", "solve_task", "task_solved", "to_plan"]

Step = tuple[str, tuple[str, ...]]




def _factory() -> Any:
    return up_factory()


def installed_engines() -> list[str]:
    """Names of the installed unified-planning engines that plan in one shot."""
    factory = _factory()
    return sorted(n for n in factory.engines if factory.engine(n).is_oneshot_planner())


def known_spec(name: str, *, costs: bool = False, topk: bool = False,
               options: Mapping[str, Any] | None = None) -> EngineSpec | None:
    """The spec :func:`engine_spec` gives for an engine of :data:`ENGINES` that does what
    is asked, without asking unified-planning whether it is installed (which loads every
    engine): for finding a prepared problem in the cache, whose key holds the engine's code.
    None where only :func:`engine_spec` can tell."""
    spec = ENGINES.get(name)
    if spec is None or (costs and not spec.costs) or (topk and not spec.topk):
        return None
    return replace(spec, params=tuple({**dict(spec.params), **options}.items())) \
        if options else spec


def engine_spec(name: str, *, costs: bool = False, topk: bool = False,
                options: Mapping[str, Any] | None = None) -> EngineSpec:
    """The engine called ``name``, checked to be installed and to do what is asked;
    ``options`` are passed to it as parameters, over the defaults of :data:`ENGINES`."""
    installed = installed_engines()
    spec = ENGINES.get(name)
    if name not in installed:
        if spec is not None:
            raise PlanningError(f"planner '{name}' is not installed (pip install "
                                f"{spec.package}); installed: {choices(installed)}")
        raise PlanningError(f"unknown planner '{name}'; installed: {choices(installed)}")
    if spec is None:
        spec = EngineSpec(name, name, "", costs=_honours_costs(name),
                          about="a unified-planning engine")
    if costs and not spec.costs:
        able = [n for n in installed if n in ENGINES and ENGINES[n].costs]
        raise PlanningError(f"planner '{name}' ignores action costs ({spec.about}); for "
                            f"risk-aware planning use one of: {choices(able)}")
    if topk and not spec.topk:
        able = [n for n in installed if n in ENGINES and ENGINES[n].topk]
        raise PlanningError(f"planner '{name}' cannot enumerate the k best plans; use one of: "
                            f"{choices(able)}")
    if options:
        spec = replace(spec, params=tuple({**dict(spec.params), **options}.items()))
    return spec


def _honours_costs(name: str) -> bool:
    from unified_planning.model import ProblemKind

    kind = ProblemKind({"ACTION_BASED", "ACTIONS_COST", "INT_NUMBERS_IN_ACTIONS_COST"})
    return bool(_factory().engine(name).supports(kind))


def parse_options(pairs: tuple[str, ...]) -> dict[str, Any]:
    """``KEY=VALUE`` texts as engine parameters: whole numbers, decimals, true and false
    become numbers and booleans, anything else stays text."""
    out: dict[str, Any] = {}
    for text in pairs:
        key, sep, value = text.partition("=")
        if not sep or not key.strip():
            raise PlanningError(f"a planner option is KEY=VALUE, found '{text}'")
        out[key.strip()] = _value(value.strip())
    return out


def _value(text: str) -> Any:
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


class NoPlan(PlanningError):
    """The planner found no plan: the goal cannot be reached (exit status 3)."""

    exit_code = 3


class LimitReached(PlanningError):
    """The planner stopped at a limit (time, memory) before finding a plan (exit status 4)."""

    exit_code = 4


LIMITS = ("TIMEOUT", "MEMOUT")
UNSOLVABLE = ("UNSOLVABLE_PROVEN", "UNSOLVABLE_INCOMPLETELY")


def no_plan(message: str, status: str) -> PlanningError:
    """The error for a search that ended with unified-planning's ``status`` and no plan."""
    if status in LIMITS:
        return LimitReached(message)
    if status in UNSOLVABLE:
        return NoPlan(message)
    return PlanningError(message)


@dataclass(frozen=True)
class Solved:
    """What an engine returned: unified-planning's status name and the plans, mapped back."""

    status: str
    plans: tuple[tuple[Step, ...], ...]
    seconds: float
    compiled: tuple[tuple[str, ...], ...] = ()  # the same plans as compiled action names
    original: Mapping[str, Step] = field(default_factory=dict)  # compiled name -> step


POSITIVE = ("SOLVED_SATISFICING", "SOLVED_OPTIMALLY", "INTERMEDIATE")


def solve_here(spec: EngineSpec, prepared: Prepared, timeout: float | None,
               costs: Mapping[str, int] | None, k: int) -> Solved:
    """Run the engine in this process (callers run it in an isolated worker); ``costs``
    (learned) take the place of the domain's own."""
    from unified_planning.shortcuts import AnytimePlanner, OneshotPlanner

    from selfassess.planner.grounding import with_costs

    _factory()
    q = prepared.up_problem if costs is None else with_costs(prepared.up_problem, costs)
    t0 = time.perf_counter()
    found: list[Any] = []
    status = "UNSOLVABLE_INCOMPLETELY"
    # Engines that write their work into the working directory (Fast Downward's output.sas)
    # get one of their own, so that two searches never read each other's files.
    with own_directory():
        if k > 1:
            params = {"number_of_plans": k, "loopless": True, **dict(spec.params)}
            with AnytimePlanner(name=spec.up_name, params=params) as planner:
                for res in planner.get_solutions(q, timeout=timeout):
                    status = res.status.name
                    if res.plan is not None:
                        found.append(res.plan)
        else:
            with OneshotPlanner(name=spec.up_name, params=dict(spec.params)) as planner:
                res = planner.solve(q, timeout=timeout if spec.timeout else None)
            status = res.status.name
            if res.plan is not None:
                found.append(res.plan)
    if found and status not in POSITIVE:
        status = "SOLVED_SATISFICING"
    names = tuple(tuple(_name(prepared, a) for a in plan.actions) for plan in found)
    back = dict(prepared.original)
    for plan in found:
        for a in plan.actions:
            if _name(prepared, a) not in back:
                back[_name(prepared, a)] = _step_of(prepared, a)
    steps = tuple(tuple(back[n] for n in plan) for plan in names)
    return Solved(status, steps, time.perf_counter() - t0, names, back)


def solve_task(prepared: Prepared, forbidden: frozenset[str] = frozenset()) -> Solved:
    """What :func:`solve_here` returns for pyperplan on ``prepared`` without ``forbidden``,
    searched on its ground task (:mod:`selfassess.planner.ground_task`): the same plan,
    without unified-planning's clone, kind and conversion of the problem each time."""
    assert prepared.task is not None
    t0 = time.perf_counter()
    return task_solved(prepared, prepared.task.solve(forbidden), time.perf_counter() - t0)


def task_solved(prepared: Prepared, names: tuple[str, ...] | None, seconds: float) -> Solved:
    """What :func:`solve_task` returns for the compiled action names a search of the ground
    task found (None: it proved there is no plan)."""
    if names is None:  # greedy best-first search is complete: no plan exists
        return Solved("UNSOLVABLE_PROVEN", (), seconds)
    back = dict(prepared.original)
    if prepared.lifted is not None:  # ground instances, "action arg ...", mapped back
        from unified_planning.plans import ActionInstance

        q = prepared.up_problem
        for key in names:
            if key not in back:
                name, *args = key.split(" ")
                inst = ActionInstance(q.action(name), [q.object(x) for x in args])
                back[key] = _step_of(prepared, inst)
    return Solved("SOLVED_SATISFICING", (tuple(back[n] for n in names),), seconds, (names,),
                  back)


def _name(prepared: Prepared, inst: Any) -> str:
    """A compiled action's name; for a lifted problem, the ground instance's."""
    return instance_key(inst) if prepared.lifted is not None else str(inst.action.name)


def _step_of(prepared: Prepared, inst: Any) -> Step:
    """The domain action and arguments of an action instance of a lifted problem."""
    for res in reversed(prepared.lifted or ()):
        inst = res.map_back_action_instance(inst)
    return (inst.action.name.lower(), tuple(str(x).lower() for x in inst.actual_parameters))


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
