"""Learning from experience, simulating tasks, and scoring them.

The public entry point is :func:`assess`: from a problem's initial state, simulate a task (an
action, a script or a plan) with the reference interpreter over the model learned from the
given experience, and summarise the runs into an :class:`Assessment`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from selfassess.assess.exact import ExactEvaluator
from selfassess.assess.experience import Experience, load_experience
from selfassess.assess.interpreter import MODES, Mode, Target
from selfassess.assess.learning import LearnedModel
from selfassess.assess.report import Assessment, build
from selfassess.assess.simulate import Simulation, simulate
from selfassess.domains.model import Problem, Script, binding_of

__all__ = ["MODES", "Assessment", "Experience", "LearnedModel", "Mode",
           "Scored", "assess", "load_experience"]


@dataclass(frozen=True)
class Scored:
    """An assessment together with the runs it summarises."""

    assessment: Assessment
    simulation: Simulation


def assess(problem: Problem, target: Target, args: tuple[str, ...], experience: Experience,
           *, runs: int = 1000, seed: int = 0, mode: Mode = "strict", exact: bool = False,
           label: str | None = None, model: LearnedModel | None = None,
           progress: Callable[[int], None] | None = None) -> Scored:
    """Assess ``target(args)`` from the problem's initial state. Same seed, same numbers."""
    model = model or LearnedModel(problem.domain, experience.observations, problem.objects)
    sim = simulate(model, target, args, problem.init, runs=runs, seed=seed, mode=mode,
                   progress=progress)
    ex = ExactEvaluator(model, mode).evaluate(target, args, problem.init) if exact else None
    script = target if isinstance(target, Script) else None
    binding = binding_of(target.params, args)
    task = label or f"{target.name}({', '.join(args)})"
    standin = bool(experience.provenance and experience.provenance.get("standin"))
    a = build(task, script, binding, problem.init, sim.runs, sim.backoffs, mode=mode, seed=seed,
              experience=experience.description, standin=standin, exact=ex)
    return Scored(a, sim)
