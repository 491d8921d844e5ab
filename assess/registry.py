"""The engines that simulate a task, by name: one small interface and a registry, as
unified-planning's engine factory has.

An engine takes a :class:`Request` (the learned model, the task, the state it starts in, how
many runs, the seed, the semantics) and returns its :class:`Simulated` runs summarised as an
:class:`~selfassess.assess.reports.report.Assessment`. Both engines read the same model and
agree in distribution, not draw for draw (tests/test_vector.py holds them to each other):

- ``vector``: many runs at once in numpy arrays (:mod:`selfassess.assess.engines.vector`);
- ``reference``: the reference interpreter, one run at a time, each run with its trace
  (:mod:`selfassess.assess.engines.interpreter`).

The exact evaluator (:mod:`selfassess.assess.engines.exact`) and the continuation from a
state (:mod:`selfassess.assess.engines.continuation`) are not simulators: they answer beside
an engine's runs (``exact=True``) and for the monitor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, TypeAlias

from selfassess.assess.engines.interpreter import Mode, Target
from selfassess.domains.errors import choices
from selfassess.domains.model import Atom, Script

if TYPE_CHECKING:
    from selfassess.assess.engines.exact import ExactResult
    from selfassess.assess.engines.simulate import Simulation, VectorSimulation
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.assess.model.pooling import Borrow
    from selfassess.assess.reports.report import Assessment

EngineName: TypeAlias = Literal["vector", "reference"]


@dataclass(frozen=True)
class Request:
    """What an engine is asked to simulate: ``runs`` runs of ``target(args)`` over
    ``model`` from ``init``, seeded, and how the assessment is to be labelled."""

    model: LearnedModel
    target: Target
    args: tuple[str, ...]
    init: frozenset[Atom]
    runs: int
    seed: int
    mode: Mode
    task: str  # the label the assessment carries
    binding: dict[str, str]
    experience: str  # the experience's description
    standin: bool
    exact: ExactResult | None
    progress: Callable[[int], None] | None = None
    common_random_numbers: bool = False

    @property
    def script(self) -> Script | None:
        """The target when it is a script (its steps are located in the assessment)."""
        return self.target if isinstance(self.target, Script) else None


@dataclass(frozen=True)
class Simulated:
    """An engine's answer: the assessment, the runs it summarises, and the estimates that
    borrowed from their parents under partial pooling."""

    assessment: Assessment
    simulation: Simulation | VectorSimulation
    borrowed: tuple[Borrow, ...]


class Engine(Protocol):
    """A simulator of tasks over the learned model."""

    name: str
    about: str

    def simulate(self, request: Request) -> Simulated:
        """Simulate ``request.runs`` runs and summarise them."""
        ...


class VectorEngine:
    """Many runs at once, in numpy arrays."""

    name = "vector"
    about = "many runs at once in numpy arrays (the default)"

    def simulate(self, r: Request) -> Simulated:
        from selfassess.assess.engines.simulate import simulate_vector
        from selfassess.assess.reports.report import summarise

        vs = simulate_vector(r.model, r.target, r.args, r.init, runs=r.runs, seed=r.seed,
                             mode=r.mode, progress=r.progress,
                             common_random_numbers=r.common_random_numbers)
        v = vs.vector
        a = summarise(r.task, r.script, r.binding, r.init, success=v.success,
                      durations=v.duration, stops=v.located(v.stop), roots=v.located(v.root),
                      states=v.states(), backoffs=vs.backoffs, mode=r.mode, seed=r.seed,
                      experience=r.experience, standin=r.standin, exact=r.exact,
                      engine="vector")
        return Simulated(a, vs, vs.borrowed)


class ReferenceEngine:
    """The reference interpreter: one run at a time, each with its trace."""

    name = "reference"
    about = "the reference interpreter, one run at a time, with each run's trace"

    def simulate(self, r: Request) -> Simulated:
        from selfassess.assess.engines.simulate import Simulation, simulate
        from selfassess.assess.reports.report import build

        sim = simulate(r.model, r.target, r.args, r.init, runs=r.runs, seed=r.seed,
                       mode=r.mode, progress=r.progress)
        assert isinstance(sim, Simulation)
        a = build(r.task, r.script, r.binding, r.init, sim.runs, sim.backoffs, mode=r.mode,
                  seed=r.seed, experience=r.experience, standin=r.standin, exact=r.exact)
        return Simulated(a, sim, sim.borrowed)


REGISTRY: dict[str, Engine] = {e.name: e for e in (VectorEngine(), ReferenceEngine())}
ENGINES: tuple[str, ...] = tuple(REGISTRY)


def engine(name: str) -> Engine:
    """The engine called ``name``; an unknown name is a ValueError naming the valid ones."""
    found = REGISTRY.get(name)
    if found is None:
        raise ValueError(f"unknown engine {name!r}; valid: {choices(REGISTRY)}")
    return found
