"""Assessing a task: learn from the experience, simulate with an engine, summarise the runs.

:func:`assess` is the entry point of :mod:`selfassess.assess` (re-exported there): from a
problem's initial state, simulate a task (an action, a script or a plan) over the model
learned from the given experience, by the vectorized engine (:mod:`selfassess.assess.
vector`) or by the reference interpreter, and summarise the runs into an
:class:`~selfassess.assess.report.Assessment`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from selfassess.assess.exact import ExactEvaluator
from selfassess.assess.experience import Experience
from selfassess.assess.interpreter import Mode, Target
from selfassess.assess.learning import LearnedModel
from selfassess.assess.report import Assessment, build, summarise
from selfassess.assess.simulate import Simulation, VectorSimulation, simulate, simulate_vector
from selfassess.assess.uncertainty import posterior
from selfassess.assess.warm import keep, learned
from selfassess.domains import limits
from selfassess.domains.errors import ModelError
from selfassess.domains.model import Problem, Script, binding_of

__all__ = ["ENGINES", "Scored", "assess", "require_estimates"]


@dataclass(frozen=True)
class Scored:
    """An assessment together with the runs it summarises."""

    assessment: Assessment
    simulation: Simulation | VectorSimulation


ENGINES = ("vector", "reference")


def require_estimates(model: LearnedModel, target: Target, experience: Experience) -> None:
    """Fail, naming every one of them at once, when some action ``target`` may run has
    neither experience nor a declared prior: nothing can be assessed without them."""
    missing = model.lacking(target)
    if not missing:
        return
    domain = model.domain
    where = domain.companion_path or "a companion file beside the domain (selfassess init " \
        f"{domain.domain_path} writes one)"
    raise ModelError(
        f"cannot assess {target.name}: no experience of {len(missing)} action(s) it may run "
        f"and no ':prior' declared for them: {', '.join(missing)} (experience: "
        f"{experience.description}); record executions of them, or declare a prior for each "
        f"in {where}")


def assess(problem: Problem, target: Target, args: tuple[str, ...], experience: Experience,
           *, runs: int = 1000, seed: int = 0, mode: Mode = "strict", exact: bool = False,
           label: str | None = None, model: LearnedModel | None = None,
           progress: Callable[[int], None] | None = None,
           engine: str = "vector", posterior_draws: int = 0,
           common_random_numbers: bool = False) -> Scored:
    """Assess ``target(args)`` from the problem's initial state. Same seed, same numbers.

    ``engine``: ``vector`` (the default; many runs at once, :mod:`selfassess.assess.vector`)
    or ``reference`` (the reference interpreter, one run at a time, with each run's trace).
    The two agree in distribution, not draw for draw. ``posterior_draws`` > 0 adds the
    interval the experience itself allows (:mod:`selfassess.assess.uncertainty`).
    ``common_random_numbers`` pairs the runs of plans that are compared (a ranking).
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    limits.check(limits.RUNS, runs, "runs")
    fresh = model is None
    model = model or learned(problem.domain, experience, problem.objects)
    require_estimates(model, target, experience)
    ex = ExactEvaluator(model, mode).evaluate(target, args, problem.init) if exact else None
    script = target if isinstance(target, Script) else None
    binding = binding_of(target.params, args)
    task = label or f"{target.name}({', '.join(args)})"
    standin = bool(experience.provenance and experience.provenance.get("standin"))
    post = posterior(model, target, args, problem.init, mode=mode, draws=posterior_draws,
                     seed=seed) if posterior_draws else None
    if engine == "reference":
        sim: Simulation | VectorSimulation = simulate(
            model, target, args, problem.init, runs=runs, seed=seed, mode=mode,
            progress=progress)
        assert isinstance(sim, Simulation)
        if fresh:
            keep(model)  # warmer now: the next command takes these estimates as they are
        a = build(task, script, binding, problem.init, sim.runs, sim.backoffs, mode=mode,
                  seed=seed, experience=experience.description, standin=standin, exact=ex)
        return Scored(replace(a, posterior=post, pooling=model.pooling,
                              borrowed=sim.borrowed), sim)
    vs = simulate_vector(model, target, args, problem.init, runs=runs, seed=seed, mode=mode,
                         progress=progress, common_random_numbers=common_random_numbers)
    if fresh:
        keep(model)
    v = vs.vector
    a = summarise(task, script, binding, problem.init, success=v.success,
                  durations=v.duration, stops=v.located(v.stop), roots=v.located(v.root),
                  states=v.states(),
                  backoffs=vs.backoffs, mode=mode, seed=seed,
                  experience=experience.description, standin=standin, exact=ex,
                  engine="vector")
    return Scored(replace(a, posterior=post, pooling=model.pooling, borrowed=vs.borrowed),
                  vs)
