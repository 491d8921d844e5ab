"""Assessing a task: learn from the experience, simulate with an engine, summarise the runs.

:func:`assess` is the entry point of :mod:`selfassess.assess` (re-exported there): from a
problem's initial state, simulate a task (an action, a script or a plan) over the model
learned from the given experience, by an engine of the registry
(:mod:`selfassess.assess.registry`: the vectorized engine or the reference
interpreter), and summarise the runs into an
:class:`~selfassess.assess.reports.report.Assessment`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.interpreter import Mode, Target
from selfassess.assess.engines.simulate import Simulation, VectorSimulation
from selfassess.assess.engines.uncertainty import posterior
from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.assess.model.warm import keep, learned
from selfassess.assess.registry import ENGINES, Request
from selfassess.assess.registry import engine as engine_of
from selfassess.assess.reports.report import Assessment
from selfassess.domains import limits
from selfassess.domains.errors import ModelError
from selfassess.domains.model import Problem, binding_of

__all__ = ["ENGINES", "Scored", "assess", "require_estimates"]


@dataclass(frozen=True)
class Scored:
    """An assessment together with the runs it summarises."""

    assessment: Assessment
    simulation: Simulation | VectorSimulation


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
           common_random_numbers: bool = False, pooling: Pooling = DEFAULT_POOLING) -> Scored:
    """Assess ``target(args)`` from the problem's initial state. Same seed, same numbers.

    ``engine``: ``vector`` (the default; many runs at once, :mod:`selfassess.assess.engines.vector`)
    or ``reference`` (the reference interpreter, one run at a time, with each run's trace).
    The two agree in distribution, not draw for draw. ``posterior_draws`` > 0 adds the
    interval the experience itself allows (:mod:`selfassess.assess.engines.uncertainty`).
    ``common_random_numbers`` pairs the runs of plans that are compared (a ranking).
    ``pooling`` is how the model is learned (a ``model`` given has its own).
    """
    chosen = engine_of(engine)
    limits.check(limits.RUNS, runs, "runs")
    fresh = model is None
    model = model or learned(problem.domain, experience, problem.objects, pooling)
    require_estimates(model, target, experience)
    ex = ExactEvaluator(model, mode).evaluate(target, args, problem.init) if exact else None
    post = posterior(model, target, args, problem.init, mode=mode, draws=posterior_draws,
                     seed=seed) if posterior_draws else None
    done = chosen.simulate(Request(
        model, target, args, problem.init, runs=runs, seed=seed, mode=mode,
        task=label or f"{target.name}({', '.join(args)})",
        binding=binding_of(target.params, args), experience=experience.description,
        standin=bool(experience.provenance and experience.provenance.get("standin")),
        exact=ex, progress=progress, common_random_numbers=common_random_numbers))
    if fresh:
        keep(model)  # warmer now: the next command takes these estimates as they are
    return Scored(replace(done.assessment, posterior=post, pooling=model.pooling,
                          borrowed=done.borrowed), done.simulation)
