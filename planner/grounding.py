"""A problem grounded and compiled for an engine, with the way back to the domain.

A problem is prepared once per command. It is grounded by the first grounder of
:data:`GROUNDERS` that works: unified-planning's ``up_grounder``, else (when up-fast-downward
is installed) ``fast-downward-grounder``, else none, the engine grounding the lifted problem
itself; each fallback is said in :attr:`Prepared.notes`. unified-planning 1.3's up_grounder
fails with ``list.remove(x): x not in list`` when a parameter occurs in two static
pre-conditions (docs/guides/planning.md has the smallest case): most IPC domains do that.

Where an engine cannot take them, disjunctive and negative pre-conditions are compiled away
(always so when learned costs are set, since a cost belongs to one disjunct of an action's
pre-condition). The domain's own action costs (its ``:metric``, e.g. ``total-cost``) are
kept as integer costs per ground action, for the engines that honour them and for the
``; cost =`` line of plan files; the numeric fluents they were computed from are left out
of the problem the engine sees, since no engine of STRIPS takes them.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from selfassess.domains import cache
from selfassess.domains.errors import PlanningError, choices
from selfassess.domains.model import Deferred, Problem, resolve
from selfassess.domains.pddl import up_environment

if TYPE_CHECKING:
    from selfassess.planner.ground_task import GroundTask
    from selfassess.planner.registry import EngineSpec

Step = tuple[str, tuple[str, ...]]
GROUNDERS = ("up_grounder", "fast-downward-grounder", "engine")
CHOICES = ("auto", *GROUNDERS)


def up_factory() -> Any:
    """unified-planning's engine factory (credits banners off: they clutter reports)."""
    return up_environment().factory


@dataclass
class Prepared:
    """A problem ready for an engine, with the way back to the domain's actions."""

    # unified-planning's compiled problem, or a Deferred one (prepared again on first use:
    # a Prepared taken from the cache has only its task, see prepare_cached).
    up_reading: Any
    original: Mapping[str, Step]  # compiled action name -> (domain action, arguments)
    disjunct: Mapping[str, int] = field(default_factory=dict)  # compiled name -> Π_i index
    source: str = ""
    disjuncts: Mapping[str, int] = field(default_factory=dict)  # domain action -> how many Π_i
    costs: Mapping[str, int] | None = None  # the domain's own cost per compiled action
    notes: tuple[str, ...] = ()  # what was done differently from the usual (fallbacks)
    lifted: tuple[Any, ...] | None = None  # compilations to map back, when not grounded
    task: GroundTask | None = None  # the problem as pyperplan's, for the eliminate method

    @property
    def up_problem(self) -> Any:
        """unified-planning's compiled problem."""
        return resolve(self.up_reading)

    def problem_pre(self, action: str) -> range:
        """The indices of a domain action's pre-condition disjuncts."""
        return range(self.disjuncts.get(action, 1))

    def step_cost(self, steps: tuple[Step, ...]) -> int | None:
        """A plan's cost under the domain's own costs (None when it has none)."""
        if self.costs is None:
            return None
        by_step = {self.original[n]: c for n, c in self.costs.items()}
        return sum(by_step.get(s, 1) for s in steps)

    def _copy(self, problem: Any, task: GroundTask | None = None) -> Prepared:
        return Prepared(problem, self.original, self.disjunct, self.source, self.disjuncts,
                        self.costs, self.notes, self.lifted, task)

    def without_compiled(self, forbidden: frozenset[str]) -> Prepared:
        """The same problem without some compiled actions (by their names; for a lifted
        problem, ground instances named ``action arg ...``)."""
        if self.task is not None:  # unified-planning's problem made only if asked for
            return self._copy(Deferred(_Without(self, forbidden)), self.task.without(forbidden))
        return self._copy(_without(self, forbidden))

    def without_actions(self, actions: frozenset[str]) -> Prepared:
        """The same problem without any ground instance of some domain actions (by name):
        plans for a robot that cannot do them."""
        if self.lifted is not None:
            q = self.up_problem.clone()
            keep = [a for a in q.actions if a.name.lower() not in actions]
            q.clear_actions()
            q.add_actions(keep)
            task = None if self.task is None else self.task.without_schemas(
                frozenset(n for n in self.task.actions if n.lower() in actions))
            return self._copy(q, task)
        # Every compiled action is in ``original`` (it is made from the compiled problem).
        return self.without_compiled(frozenset(
            name for name, step in self.original.items() if step[0] in actions))


def _without(prepared: Prepared, forbidden: frozenset[str]) -> Any:
    q = prepared.up_problem.clone()
    if prepared.lifted is not None:
        for key in forbidden:
            _forbid_instance(q, key)
        return q
    keep = [a for a in q.actions if a.name not in forbidden]
    q.clear_actions()
    q.add_actions(keep)
    return q


@dataclass(frozen=True)
class _Without:
    """unified-planning's problem of ``prepared`` without ``forbidden``, made on first use."""

    prepared: Prepared
    forbidden: frozenset[str]

    def read(self) -> Any:
        return _without(self.prepared, self.forbidden)


def _forbid_instance(q: Any, key: str) -> None:
    """Add to a lifted action the pre-condition that its parameters are not these objects."""
    name, *args = key.split(" ")
    em = q.environment.expression_manager
    act = q.action(name)
    same = [em.Equals(em.ParameterExp(p), em.ObjectExp(q.object(o)))
            for p, o in zip(act.parameters, args, strict=True)]
    act.add_precondition(em.Not(em.And(same)))


def instance_key(inst: Any) -> str:
    """The name of a ground action instance of a lifted problem: ``action arg ...``."""
    return " ".join([inst.action.name, *(str(x) for x in inst.actual_parameters)])


def prepare(problem: Problem, spec: EngineSpec, *, split_disjuncts: bool = False,
            grounder: str = "auto") -> Prepared:
    """Ground the problem (``grounder``: one of :data:`CHOICES`) and compile away what the
    engine cannot take."""
    if grounder not in CHOICES:
        raise PlanningError(f"unknown grounder '{grounder}'; valid: {choices(CHOICES)}")
    order = [g for g in GROUNDERS if grounder in ("auto", g)]
    notes: list[str] = []
    failed: list[str] = []
    for g in order:
        if g != "engine" and g not in up_factory().engines:
            continue
        try:
            compiled = _compile(problem.up_problem, spec, g, split_disjuncts)
        except Exception as exc:  # unified-planning's compilers raise many types
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            failed.append(f"{g} failed ({msg})")
            continue
        if failed:
            notes.append("; ".join(failed) + ": " + (
                f"grounded with {g}" if g != "engine" else
                f"the lifted problem goes to '{spec.name}', which grounds it itself"))
        return _prepared(problem, spec, compiled, g == "engine", notes)
    raise PlanningError(f"unified-planning could not compile the problem for "
                        f"'{spec.name}': {'; '.join(failed)}")


def _prepared_key(problem: Problem, spec: EngineSpec, split_disjuncts: bool,
                  grounder: str) -> str | None:
    """What a prepared problem is cached under: the problem's own cache key (its files, its
    domain's, the reading code), the engine and its parameters, the preparation asked for,
    and the code that prepares and converts it."""
    source = problem.up_reading.source if isinstance(problem.up_reading, Deferred) else None
    key = getattr(source, "key", None)
    if key is None:
        return None
    return cache.key("prepared", key, spec.name, spec.up_name, spec.params, split_disjuncts,
                     grounder, cache.code_digest("selfassess.planner", "unified_planning",
                                                 "up_pyperplan", "pyperplan"))


def cached_prepared(problem: Problem, spec: EngineSpec, *, split_disjuncts: bool = False,
                    grounder: str = "auto") -> Prepared | None:
    """The prepared problem of :func:`prepare_cached` if the cache holds it, else None;
    neither unified-planning nor the engine is loaded to find out."""
    k = _prepared_key(problem, spec, split_disjuncts, grounder)
    hit = cache.load("prepared", k) if k is not None else None
    if not isinstance(hit, Prepared) or hit.task is None or hit.task.key != k:
        return None
    hit.up_reading = Deferred(_Again(problem, spec, split_disjuncts, grounder,
                                     tuple(hit.original)))
    return hit


def prepare_cached(problem: Problem, spec: EngineSpec, *, split_disjuncts: bool = False,
                   grounder: str = "auto") -> Prepared:
    """:func:`prepare`, kept in the cache where the engine searches a ground task
    (:mod:`selfassess.planner.ground_task`): the task, the way back to the domain and the
    notes; unified-planning's problem is prepared again only if something asks for it."""
    found = cached_prepared(problem, spec, split_disjuncts=split_disjuncts, grounder=grounder)
    if found is not None:
        return found
    prepared = prepare(problem, spec, split_disjuncts=split_disjuncts, grounder=grounder)
    k = _prepared_key(problem, spec, split_disjuncts, grounder)
    if k is not None and prepared.task is not None and prepared.lifted is None:
        prepared.task = dataclasses.replace(prepared.task, key=k)
        cache.store("prepared", k, dataclasses.replace(prepared, up_reading=None))
    return prepared


@dataclass(frozen=True)
class _Again:
    """unified-planning's problem of a cached prepared problem, prepared again on first use
    (it must come out with the same compiled actions, which the cached one maps back)."""

    problem: Problem
    spec: EngineSpec
    split_disjuncts: bool
    grounder: str
    names: tuple[str, ...]

    def read(self) -> Any:
        again = prepare(self.problem, self.spec, split_disjuncts=self.split_disjuncts,
                        grounder=self.grounder)
        if tuple(again.original) != self.names:
            raise PlanningError("the problem prepared again differs from the one in the "
                                f"cache; run again with ${cache.ENV}=off")
        return again.up_problem


@dataclass
class _Compiled:
    results: list[Any]
    problem: Any
    split: bool = False  # the disjunctive remover ran
    negative_at: int = -1  # index of the negative-condition remover's result, if it ran


def _compile(p: Any, spec: EngineSpec, grounder: str, split: bool) -> _Compiled:
    from unified_planning.engines import CompilationKind
    from unified_planning.shortcuts import Compiler

    engine_cls = up_factory().engine(spec.up_name)
    out = _Compiled([], p)

    def run(kind: Any, name: str | None = None) -> None:
        with warnings.catch_warnings():
            # "We cannot establish whether grounder can handle this problem!": it tries.
            warnings.filterwarnings("ignore", message="We cannot establish")
            with (Compiler(name=name) if name else
                  Compiler(problem_kind=out.problem.kind, compilation_kind=kind)) as c:
                res = c.compile(out.problem, kind)
        out.results.append(res)
        out.problem = res.problem

    # Decided on the lifted problem, as it was read: what the engine takes of it.
    out.split = split or not engine_cls.supports(_strips(p).kind)
    if grounder != "engine":
        run(CompilationKind.GROUNDING, grounder)
    # unified-planning's own removers, by name: the ones it picks for these kinds of
    # compilation, without working out the ground problem's kind to pick them (half a
    # second each for 3,600 ground actions).
    if out.split:
        run(CompilationKind.DISJUNCTIVE_CONDITIONS_REMOVING, "up_disjunctive_conditions_remover")
    if not engine_cls.supports(_strips(out.problem).kind):
        out.negative_at = len(out.results)
        run(CompilationKind.NEGATIVE_CONDITIONS_REMOVING, "up_negative_conditions_remover")
    return out


def _prepared(problem: Problem, spec: EngineSpec, compiled: _Compiled, lifted: bool,
              notes: list[str]) -> Prepared:
    from unified_planning.plans import ActionInstance

    results, p = compiled.results, compiled.problem
    counts = {name: len(a.pre) for name, a in problem.domain.actions.items()}
    metric = _action_costs_metric(problem.up_problem)
    if lifted:
        if metric is not None and not spec.costs:
            notes.append(_ignored(spec))
        return Prepared(p, {}, {}, problem.path, counts, None, tuple(notes), tuple(results),
                        task=_task(p, spec, lifted=True))
    original: dict[str, Step] = {}
    disjunct: dict[str, int] = {}
    costs: dict[str, int] = {}
    negative_at = compiled.negative_at
    for a in p.actions:
        inst = ActionInstance(a)
        split_action = a  # the action as the disjunctive remover made it, negations intact
        for i in range(len(results) - 1, -1, -1):
            inst = results[i].map_back_action_instance(inst)
            if i == negative_at:
                split_action = inst.action
        name = inst.action.name.lower()
        original[a.name] = (name, tuple(str(x).lower() for x in inst.actual_parameters))
        if compiled.split:
            disjunct[a.name] = _disjunct_of(problem, name, original[a.name][1], split_action)
        if metric is not None:
            costs[a.name] = _ground_cost(problem.up_problem, metric, inst)
    p = _strips(p)
    if metric is not None and spec.costs:
        p.add_quality_metric(_metric(p, costs))
    elif metric is not None:
        notes.append(_ignored(spec))
    return Prepared(p, original, disjunct, problem.path, counts,
                    costs if metric is not None else None, tuple(notes),
                    task=_task(p, spec))


def _task(p: Any, spec: EngineSpec, lifted: bool = False) -> GroundTask | None:
    """The ground problem as pyperplan's, where the engine is up-pyperplan's searching with
    a heuristic (planner/ground_task.py); None otherwise, or where it does not convert."""
    from selfassess.planner import ground_task

    params = dict(spec.params)
    if spec.up_name != "pyperplan" or not ground_task.searchable(params):
        return None
    try:
        return ground_task.convert(p, params, lifted)
    except Exception:  # whatever up-pyperplan's converter refuses goes through its engine
        return None


def _ignored(spec: EngineSpec) -> str:
    return (f"planner '{spec.name}' does not take the domain's action costs (its :metric): "
            "its plans are not cost-optimal")


def _action_costs_metric(up_problem: Any) -> Any:
    for m in up_problem.quality_metrics:
        if m.is_minimize_action_costs():
            return m
    return None


def _ground_cost(up_problem: Any, metric: Any, inst: Any) -> int:
    """The cost of a ground action: its cost expression with the arguments put in and the
    static numeric fluents (``road-length``) read from the initial state."""
    env = up_problem.environment
    em = env.expression_manager
    exp = metric.get_action_cost(inst.action)
    if exp is None:
        return 1
    exp = exp.substitute({em.ParameterExp(par): em.auto_promote(arg)[0]
                          for par, arg in zip(inst.action.parameters, inst.actual_parameters,
                                              strict=True)})
    values = {f: up_problem.initial_value(f) for f in env.free_vars_extractor.get(exp)}
    value = env.simplifier.simplify(exp.substitute(values))
    number = value.constant_value()
    return int(number) if int(number) == number else round(float(number))


def _metric(p: Any, costs: Mapping[str, int]) -> Any:
    import unified_planning.model.metrics as metrics
    from unified_planning.shortcuts import Int

    return metrics.MinimizeActionCosts({a: Int(costs.get(a.name, 1)) for a in p.actions},
                                       environment=p.environment)


def with_costs(p: Any, costs: Mapping[str, int]) -> Any:
    """A copy of a prepared problem whose only metric is ``costs`` (compiled names)."""
    q = p.clone()
    q.clear_quality_metrics()
    q.add_quality_metric(_metric(q, costs))
    return q


def _strips(p: Any) -> Any:
    """The ground problem without its numeric fluents and metrics, when no action reads or
    changes one any more (the costs were taken from them already)."""
    numeric = [f for f in p.fluents if not f.type.is_bool_type()]
    if not numeric and not p.quality_metrics:
        return p
    if any(not e.fluent.type.is_bool_type() for a in p.actions for e in a.effects):
        return p
    from unified_planning.model import Problem as UpProblem

    q = UpProblem(p.name, p.environment)
    for f in p.fluents:
        if f.type.is_bool_type():
            q.add_fluent(f, default_initial_value=p.fluents_defaults.get(f))
    q.add_objects(p.all_objects)
    q.add_actions(p.actions)
    for f, v in p.explicit_initial_values.items():
        if f.type.is_bool_type():
            q.set_initial_value(f, v)
    for g in p.goals:
        q.add_goal(g)
    return q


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
