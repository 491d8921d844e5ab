"""selfassess: a robot's self-assessment of expected task performance, from Python.

The few calls a robot's code needs (docs/guides/api.md):

- :func:`load_domain`, :func:`load_problem`: a domain (PDDL and its companion) and a
  problem of it, from files; :func:`problem_from_up`: from a unified-planning ``Problem``.
- :func:`open_store`, :func:`record`: the experience database, and one observation of an
  executed action into it; :func:`load_experience`: what an assessment learns from.
- :func:`assess_task`, :func:`assess_plan`: how likely the robot is to succeed, where it will
  most likely fail and why, and how long it will take, as an :class:`Assessment`; a plan may
  be a plan file, a :class:`Plan` or a unified-planning ``SequentialPlan``.
- :func:`plan_candidates`, :func:`rank_candidates`: k candidate plans for the problem's goal
  through unified-planning's planners, and their ranking by the assessor.
- :func:`monitor`: a :class:`Monitor` the robot's executive holds while the task runs:
  ``monitor.observe(observation)`` re-assesses the rest of the task and flags deviations.
- :func:`what_if`: a problem with its starting state changed (atoms set or unset, objects
  taken away), which :func:`assess_task` and :func:`assess_plan` take in place of the
  problem; :func:`ask`: a question in the paper's words, answered in sentences.
- :func:`run_job`, :func:`execute`, :func:`train`, :func:`evaluate`, :func:`explain`: the
  executive's jobs, the commands' own: the main job (plan, rank, execute in the Drake arena,
  learn, compare), episodes of a task, a training protocol, expected against actual runs,
  and an executed run explained step by step.

Every call that learns a model takes ``pooling`` (``"partial"``, the default, or
``"none"``) and its experience as ``experience``: an :class:`Experience`, a database file or
URL, an embedded experience's name, or None for the default.

Mistakes in the input raise :class:`SelfAssessError` (its subclasses say which kind), with
the file, line and column where there is one. ``import selfassess`` is cheap: the modules
that simulate and plan are imported when first used.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

from selfassess.domains.errors import (
    DomainError,
    ExperienceError,
    ModelError,
    PlanningError,
    SelfAssessError,
    TaskError,
)
from selfassess.domains.model import Atom, Domain, Problem
from selfassess.domains.tasks import Task
from selfassess.domains.whatif import WhatIf
from selfassess.planner.planfile import Plan

if TYPE_CHECKING:
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.loading import Experience
    from selfassess.assess.experience.observation import Observation
    from selfassess.assess.experience.sqlite import ExperienceStore
    from selfassess.assess.experience.store import Store
    from selfassess.assess.model.pooling import Pooling
    from selfassess.assess.monitor import Alerts, Monitor, Reassessment
    from selfassess.assess.registry import EngineName
    from selfassess.assess.reports.report import Assessment
    from selfassess.executive.assessing import Answer, ask
    from selfassess.executive.candidates import Method, Optimize, PlannerChoice
    from selfassess.executive.evaluate import Evaluation, evaluate
    from selfassess.executive.execution import Executions, execute
    from selfassess.executive.explain import Explanations, explain
    from selfassess.executive.job import RunReport, run_job
    from selfassess.executive.options import By
    from selfassess.executive.rank import Ranking
    from selfassess.executive.training import Trained, train
    from selfassess.planner.candidates import Candidate, Candidates


__all__ = [
    "Alerts", "Answer", "Assessment", "Atom", "Candidate", "Candidates", "Domain",
    "DomainError", "Evaluation", "Executions", "Experience", "ExperienceError",
    "ExperienceStore", "Explanations", "ModelError", "Monitor", "Observation", "Plan",
    "PlannerChoice", "PlanningError", "Problem", "Ranking", "Reassessment", "RunReport",
    "SelfAssessError", "Store", "Task", "TaskError", "Trained", "WhatIf", "__version__", "ask",
    "assess_plan", "assess_task", "evaluate", "execute", "explain", "load_domain",
    "load_experience", "load_problem", "monitor", "open_store", "plan_candidates",
    "problem_from_up", "rank_candidates", "record", "run_job", "train", "what_if",
]

# What lives beside the numpy code that makes it, and the executive's jobs: imported on
# first use, so that ``import selfassess`` stays cheap.
_LAZY = {
    "Alerts": "selfassess.assess.monitor",
    "Monitor": "selfassess.assess.monitor",
    "Reassessment": "selfassess.assess.monitor",
    "Assessment": "selfassess.assess.reports.report",
    "Experience": "selfassess.assess.experience.loading",
    "ExperienceStore": "selfassess.assess.experience.sqlite",
    "Store": "selfassess.assess.experience.store",
    "Observation": "selfassess.assess.experience.observation",
    "open_store": "selfassess.assess.experience.databases",
    "Candidate": "selfassess.planner.candidates",
    "Candidates": "selfassess.planner.candidates",
    "PlannerChoice": "selfassess.executive.candidates",
    "Ranking": "selfassess.executive.rank",
    "Answer": "selfassess.executive.assessing",
    "ask": "selfassess.executive.assessing",
    "Evaluation": "selfassess.executive.evaluate",
    "evaluate": "selfassess.executive.evaluate",
    "Executions": "selfassess.executive.execution",
    "execute": "selfassess.executive.execution",
    "Explanations": "selfassess.executive.explain",
    "explain": "selfassess.executive.explain",
    "RunReport": "selfassess.executive.job",
    "run_job": "selfassess.executive.job",
    "Trained": "selfassess.executive.training",
    "train": "selfassess.executive.training",
}

Path: TypeAlias = str | os.PathLike[str]
Mode: TypeAlias = Literal["strict", "monitor"]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        # importlib.metadata takes a tenth of a second to import: only when asked for.
        from importlib.metadata import PackageNotFoundError, version

        try:
            found = version("selfassess")
        except PackageNotFoundError:  # run from a source tree that was never installed
            found = "0+unknown"
        globals()["__version__"] = found
        return found
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'selfassess' has no attribute '{name}'")
    return getattr(importlib.import_module(module), name)


# --- domains and problems ---------------------------------------------------------------------

def load_domain(path: Path | None = None) -> Domain:
    """Read a domain: a directory holding ``domain.pddl`` (and its companion
    ``domain.assess``), or a ``.pddl`` file; by default the bundled FetchIt! domain."""
    from selfassess import domains

    return domains.load_domain(os.fspath(path) if path is not None
                               else domains.bundled_domain_dir())


def load_problem(domain: Domain, path: Path | None = None) -> Problem:
    """Read a PDDL problem of ``domain``; by default the one its companion names."""
    from selfassess import domains

    chosen = os.fspath(path) if path is not None else domain.default_problem
    if chosen is None:
        raise DomainError(f"domain '{domain.name}' names no default problem: give a path")
    return domains.load_problem(domain, chosen)


def problem_from_up(up_problem: Any, domain: Domain | None = None, *,
                    directory: Path | None = None) -> Problem:
    """A unified-planning ``Problem`` as a :class:`Problem`; with ``domain``, as a problem of
    that domain, so that its companion applies (see :func:`selfassess.up.problem_from_up`)."""
    from selfassess.up import problem_from_up as convert

    return convert(up_problem, domain, directory=directory)


def what_if(problem: Problem, *, set: Iterable[str | Atom] = (),
            unset: Iterable[str | Atom] = (), without: Iterable[str] = ()) -> WhatIf:
    """``problem`` as if its starting state were changed: the objects in ``without`` (or
    every object of a type named there) taken away with every atom that mentions them, the
    atoms in ``unset`` false and those in ``set`` true (``"gripper-open(robot)"`` or
    ``"(gripper-open robot)"``), each checked against the domain and the problem. Give the
    result to :func:`assess_task` or :func:`assess_plan` in place of the problem; its
    ``changes`` say what was changed, as the assessment's ``what_if`` does."""
    from selfassess.domains.whatif import what_if as change

    return change(problem, set=set, unset=unset, without=without)


# --- experience -------------------------------------------------------------------------------

def record(store: Store, domain: Domain, action: str, args: Sequence[str], *,
           before: Iterable[str | Atom], after: Iterable[str | Atom], duration: float,
           source: str = "api", path: str = "", episode: str | None = None,
           tag: str = "train", time: str | None = None) -> Observation:
    """Record one execution of a primitive action and commit it before returning.

    ``before`` and ``after`` are the atoms that were true (``"at(robot, caddy)"``; closed
    world), ``duration`` its seconds, ``path`` where in a script it ran (``"fetch(robot,
    largegear, caddy) / 5:pickup(robot, largegear)"``). The observation is checked as an
    import checks a record (``<record>:1:1: field 'duration' must be finite and
    non-negative, ...``) and against ``domain`` (action, arity, predicates), and stored as
    that domain's; ``time`` defaults to now. Returns what was stored (an observation already
    stored is stored once).
    """
    from selfassess.assess.experience.observation import now_iso, observation_from_json
    from selfassess.domains.errors import Position
    from selfassess.domains.identity import domain_tag

    record = {"action": action, "args": list(args), "before": sorted(map(str, before)),
              "after": sorted(map(str, after)), "duration": duration,
              "time": time or now_iso(), "source": source, "path": path, "episode": episode,
              "tag": tag}
    obs = observation_from_json(record, domain, Position("<record>", 1, 1),
                                recorded_for=domain_tag(domain))
    store.add(obs)
    return obs


def load_experience(db: Path | None, domain: Domain, *, tag: str | None = "train"
                    ) -> Experience:
    """The experience an assessment of ``domain`` learns from: a database file, an embedded
    experience by name (``"default"``, ``"arena"``, ``"standin"``), or None for the default
    (``$SELFASSESS_DB``, else the user data directory's database, else the embedded
    training). Only observations with ``tag`` (all with None), and only those recorded for
    ``domain`` (docs/guides/experience.md: experience belongs to a domain)."""
    from selfassess.assess.experience import loading

    # Every call of the API that learns reads its experience here, for its domain.
    return loading.load_experience(os.fspath(db) if db is not None else None, domain, tag=tag)


# --- assessments ------------------------------------------------------------------------------

def assess_task(problem: Problem | WhatIf, task: str | Task, *,
                experience: Experience | Path | None = None, runs: int = 1000,
                seed: int = 0, mode: Mode = "strict", engine: EngineName = "vector",
                posterior_draws: int = 0, exact: bool = False,
                pooling: Pooling = "partial") -> Assessment:
    """Assess a task, ``"fetch(robot, largegear, caddy)"`` (an action or a script, checked
    against the problem), from the problem's initial state: ``runs`` Monte-Carlo runs,
    seeded (same seed, same numbers), under the ``strict`` or ``monitor`` semantics.
    ``posterior_draws`` > 0 adds the interval the experience allows; ``exact`` adds the
    exact evaluator's figures; ``pooling`` is how the model is learned. ``problem`` may be
    a :func:`what_if` of a problem: the task is read in the problem it was made from and
    assessed in the changed one."""
    from selfassess.domains.tasks import parse_task
    from selfassess.executive.assessing import assess_in

    base = problem.base if isinstance(problem, WhatIf) else problem
    parsed = parse_task(task, base) if isinstance(task, str) else task
    return assess_in(problem, parsed, experience=experience, runs=runs, seed=seed, mode=mode,
                     engine=engine, posterior_draws=posterior_draws, exact=exact,
                     pooling=pooling).assessment


def assess_plan(problem: Problem | WhatIf, plan: Path | Plan | Any, *,
                experience: Experience | Path | None = None, runs: int = 1000,
                seed: int = 0, mode: Mode = "strict", engine: EngineName = "vector",
                posterior_draws: int = 0, exact: bool = False,
                pooling: Pooling = "partial") -> Assessment:
    """Assess a plan from the problem's initial state, as :func:`assess_task` does a task.

    ``plan`` is a plan file (one ``(action arg ...)`` a line), a :class:`Plan`, or a
    unified-planning ``SequentialPlan``. Each step must apply in the deterministic model
    and the plan must reach the problem's goal, which its success also requires. With a
    :func:`what_if`, the plan is checked in the problem it was made from and assessed in
    the changed one (whose goal has no literal of an object taken away).
    """
    from selfassess.executive.assessing import assess_in, plan_in
    from selfassess.planner import read_plan
    from selfassess.up import plan_from_up

    base = problem.base if isinstance(problem, WhatIf) else problem
    if isinstance(plan, str | os.PathLike):
        plan = read_plan(os.fspath(plan), base)
    elif not isinstance(plan, Plan):
        plan = plan_from_up(plan, base)
    task, label = plan_in(problem, plan)
    return assess_in(problem, task, label=label, experience=experience, runs=runs, seed=seed,
                     mode=mode, engine=engine, posterior_draws=posterior_draws, exact=exact,
                     pooling=pooling).assessment


def monitor(problem: Problem, task: str | Task, *,
            experience: Experience | Path | None = None, runs: int = 10_000, seed: int = 0,
            mode: Mode = "strict", alerts: Alerts | None = None,
            pooling: Pooling = "partial") -> Monitor:
    """A :class:`Monitor` of ``task`` (a task such as ``"fetch(robot, largegear, caddy)"``,
    or a :class:`Task`, e.g. a plan's) from the problem's initial state: its ``start`` is
    the assessment before anything runs, and each ``observe(observation)`` re-assesses the
    rest of the task from where the robot now is (``runs`` Monte-Carlo runs by the
    vectorized engine, seeded) and returns a :class:`Reassessment` with its deviations."""
    from selfassess.assess import LearnedModel, require_estimates
    from selfassess.assess.monitor import Monitor
    from selfassess.domains.tasks import parse_task
    from selfassess.executive.candidates import experience_of

    parsed = parse_task(task, problem) if isinstance(task, str) else task
    exp = experience_of(experience, problem)
    model = LearnedModel(problem.domain, exp.statistics, problem.objects, pooling=pooling)
    require_estimates(model, parsed.target, exp)
    return Monitor(problem, parsed.target, parsed.call.args, model, mode=mode, runs=runs,
                   seed=seed, alerts=alerts)


# --- planning ---------------------------------------------------------------------------------

def plan_candidates(problem: Problem, *, k: int = 5, planner: str | PlannerChoice = "pyperplan",
                    method: Method = "eliminate", optimize: Optimize = "none",
                    timeout: float = 60.0, without: Iterable[str] = (),
                    experience: Experience | Path | None = None,
                    pooling: Pooling = "partial") -> Candidates:
    """Up to ``k`` candidate plans for the problem's goal that differ in what the robot does
    (docs/guides/planning.md), through a unified-planning engine (``pyperplan``,
    ``fast-downward``, ``symk``, ...; a :class:`PlannerChoice` gives its options and the
    grounder). ``without``: domain actions the robot cannot do. ``optimize``
    (``reliability`` or ``time``) plans with costs learned from ``experience``. The
    result's ``status`` says why there are fewer than ``k`` plans (or none)."""
    from selfassess.executive.candidates import plan_candidates as plan

    return plan(problem, k=k, planner=planner, method=method, optimize=optimize,
                timeout=timeout, without=without, experience=experience,
                pooling=pooling).candidates


def rank_candidates(problem: Problem, candidates: Candidates | Sequence[Candidate], *,
                    experience: Experience | Path | None = None, by: By = "success",
                    deadline: float | None = None, reward: float = 100.0,
                    time_cost: float = 0.1, runs: int = 1000, seed: int = 0,
                    mode: Mode = "strict", engine: EngineName = "vector",
                    pooling: Pooling = "partial") -> Ranking:
    """Assess every candidate from the same initial state, with paired random numbers, and
    rank them by ``success``, ``time``, ``deadline`` (P(success within ``deadline`` s)) or
    ``reward`` (``reward`` × P(success) − ``time_cost`` × E[duration]); the ranking's
    ``reason`` says why the winner wins."""
    from selfassess.executive.candidates import experience_of
    from selfassess.executive.rank import Options, rank
    from selfassess.planner.candidates import Candidates

    plans = list(candidates.plans if isinstance(candidates, Candidates) else candidates)
    info: dict[str, Any] = {}
    if isinstance(candidates, Candidates):
        info = {"status": candidates.status, "searches": candidates.searches,
                "seconds": round(candidates.seconds, 3),
                "duplicates_dropped": candidates.duplicates}
    return rank(problem, plans, experience_of(experience, problem),
                opts=Options(by, deadline, reward, time_cost), runs=runs, seed=seed,
                mode=mode, task=f"the goal of {os.path.basename(problem.path)}",
                planner=info, engine=engine, pooling=pooling)
