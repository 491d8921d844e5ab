"""Training protocols: which tasks the robot executes to learn, in which order.

The paper's protocol fetches each part 25 times, then assembles 25 times, each attempt from
the starting pose (at the caddy station, arm raised); a failed attempt is followed by a
reset (arm reset, back to the caddy station), which here means the next episode starts from
the problem's initial state again. Episodes are numbered and seeded one by one, so an
interrupted training resumes where it stopped and gives the same observations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import UTC, datetime, timedelta
from typing import Any, Protocol

import numpy as np

from selfassess.assess.engines.interpreter import Interpreter, Mode, Run, World
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.store import Store
from selfassess.assess.kit import KIT
from selfassess.domains.model import Atom, Problem
from selfassess.domains.tasks import Task, parse_task

EPOCH = datetime(2026, 1, 1, tzinfo=UTC)


@dataclass(frozen=True)
class Episode:
    """One attempt of one task, with the id that makes resuming possible."""

    id: str
    index: int
    task: str


VARIANTS = ("fetch-top", "fetch-long", "fetch-direct")
PROTOCOLS = ("paper", "explore")


def paper_protocol(*, fetches: int = 25, assembles: int = 25, agent: str = "robot",
                   caddy: str = "caddy", name: str = "paper",
                   variants: tuple[str, ...] = (),
                   parts: tuple[str, ...] = KIT) -> list[Episode]:
    """Fetch each kit part ``fetches`` times, then assemble ``assembles`` times.

    ``variants`` names more fetch scripts (``explore``: the top grasp, the long routes, the
    pickup that grasps itself), each also run ``fetches`` times per part before the
    assemblies, and then adds ``assembles`` assemblies with the caddy on board, so that the
    alternatives a planner chooses between have experience of their own.
    """
    tasks = [f"{script}({agent}, {part}, {caddy})" for script in ("fetch", *variants)
             for part in parts for _ in range(fetches)]
    tasks += [f"assemble({agent}, {caddy})"] * assembles
    if variants:
        tasks += [f"assemble-onboard({agent}, {caddy})"] * assembles
    return [Episode(f"{name}-{i:05d}", i, t) for i, t in enumerate(tasks)]


def protocol(name: str, *, fetches: int = 25, assembles: int = 25,
             episode_prefix: str | None = None, parts: tuple[str, ...] = KIT) -> list[Episode]:
    """A named protocol: ``paper`` (fetch, then assemble) or ``explore`` (paper plus the
    fetch variants); ``parts`` are the parts fetched (the kit by default)."""
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; valid: {', '.join(PROTOCOLS)}")
    return paper_protocol(fetches=fetches, assembles=assembles, name=episode_prefix or name,
                          variants=VARIANTS if name == "explore" else (), parts=parts)


class SimClock:
    """Observation times on a simulated clock: reproducible, unlike the wall clock."""

    def __init__(self, start: datetime) -> None:
        self.now = start

    def advance(self, seconds: float) -> None:
        """Move the clock on by an action's duration."""
        self.now += timedelta(seconds=seconds)

    def iso(self) -> str:
        """The current simulated time, ISO 8601."""
        return self.now.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def start_state(world: World, init: frozenset[Atom]) -> frozenset[Atom]:
    """The state an episode starts from: what a world that observes (the arena) shows,
    else the problem's initial state."""
    start = getattr(world, "start", None)
    return start(init) if callable(start) else init


def run_episode(problem: Problem, ep: Episode, world: World, record: Callable[[Observation],
                Any], *, source: str, mode: Mode = "strict", tag: str = "train") -> Run:
    """Execute one episode in ``world``, giving ``record`` each observation as it finishes,
    timed on the episode's simulated clock. Observations from a step during which the
    simulator failed (drake_arena.world.FAULT) are the simulator's, not the robot's, and are
    not given."""
    task = parse_task(ep.task, problem)
    clock = SimClock(EPOCH + timedelta(hours=ep.index))

    def timed(obs: Observation) -> None:
        clock.advance(obs.duration)
        if getattr(world, "fault", None) is None:
            record(replace(obs, time=clock.iso()))

    interp = Interpreter(problem.domain, world, mode=mode, record=timed, source=source,
                         episode=ep.id, tag=tag)
    return interp.run(task.target, task.call.args, start_state(world, problem.init))


def to_run(episodes: list[Episode], store: Store) -> list[Episode]:
    """The episodes of a protocol still to run: those with no observation in ``store``, and
    the last one (in protocol order) that has some, which may have been cut short."""
    present = store.episodes()
    started = [ep.id for ep in episodes if ep.id in present]
    done = set(started[:-1])
    return [ep for ep in episodes if ep.id not in done]


def train(problem: Problem, episodes: list[Episode], store: Store,
          make_world: Callable[[np.random.Generator, Task], World] | None = None, *,
          seed: int, source: str, mode: Mode = "strict", tag: str = "train",
          progress: Callable[[Episode, Run | None], None] | None = None,
          workers: int = 1, worlds: WorldSource | None = None, ray: str | None = None) -> int:
    """Execute the episodes not yet in ``store``, committing each observation as it comes.

    Returns how many episodes added observations now. Episode ``i`` uses the generator
    seeded by ``(seed, i)`` and a simulated clock, so a resumed training gives the same
    data. ``make_world(rng, task)`` gives the world of one episode (an arena resets its
    station for the task there).

    Episodes run in order, so only the last one in the store can have been cut short (by
    Ctrl-C or a crash): it runs again. Being seeded it repeats its observations exactly, and
    those already stored are recognised by their content and not stored twice.

    With ``workers`` > 1, ``worlds`` says how each of that many processes makes its worlds
    (it builds them once, a Drake arena's stations included) and episodes run in parallel;
    each episode's observations are committed in one transaction as it ends, so a store
    never holds part of an episode from a worker, and any number of workers gives the same
    observations, uid for uid, as one process. ``ray`` runs them on a Ray cluster instead
    (``auto``: the cluster ``$RAY_ADDRESS`` names, else a local one on this machine; or the
    cluster's address), in ``workers`` actors (1: one a CPU the cluster has), each building
    its worlds once; the store stays in this process.
    """
    todo = to_run(episodes, store)
    todo_ids = {ep.id for ep in todo}
    if progress is not None:
        for ep in episodes:
            if ep.id not in todo_ids:
                progress(ep, None)
    if ray is not None or workers > 1:
        if worlds is None:
            raise ValueError("parallel training needs the worlds each worker makes")
        return _train_workers(todo, store, worlds, workers, ray, seed=seed, source=source,
                              mode=mode, tag=tag, progress=progress)
    if make_world is None:
        if worlds is None:
            raise ValueError("training needs make_world or worlds")
        make_world = worlds.maker()
    ran = 0
    for ep in todo:
        rng = np.random.default_rng([seed, ep.index])
        world = make_world(rng, parse_task(ep.task, problem))
        added = [0]

        def record(obs: Observation, added: list[int] = added) -> None:
            added[0] += store.add(obs)

        run = run_episode(problem, ep, world, record, source=source, mode=mode, tag=tag)
        ran += added[0] > 0
        if progress is not None:
            progress(ep, run)
    return ran


class WorldSource(Protocol):
    """How a process makes the worlds of its episodes, sent to each worker process (so it
    must pickle): the problem the episodes run on, and ``make_world(rng, task)`` built
    once a process. :class:`selfassess.drake_arena.worlds.Worlds` is one, by backend name."""

    def load(self) -> Problem:
        """The problem (and through it the domain) the episodes run on."""
        ...

    def maker(self, problem: Problem | None = None
              ) -> Callable[[np.random.Generator, Task], World]:
        """``make_world(rng, task)`` for this process."""
        ...


@dataclass(frozen=True)
class _Worker:
    """One worker's state: its problem and world maker, built once (:func:`_init_worker`)."""

    problem: Problem
    make: Callable[[np.random.Generator, Task], World]
    seed: int
    source: str
    mode: Mode
    tag: str


def _init_worker(worlds: WorldSource, seed: int, source: str, mode: Mode, tag: str) -> _Worker:
    problem = worlds.load()
    return _Worker(problem, worlds.maker(problem), seed, source, mode, tag)


def _work(w: _Worker, ep: Episode) -> tuple[Episode, list[Observation], Run]:
    rng = np.random.default_rng([w.seed, ep.index])
    world = w.make(rng, parse_task(ep.task, w.problem))
    out: list[Observation] = []
    run = run_episode(w.problem, ep, world, out.append, source=w.source, mode=w.mode,
                      tag=w.tag)
    return ep, out, run


def _train_workers(todo: list[Episode], store: Store, worlds: WorldSource, workers: int,
                   ray: str | None, *, seed: int, source: str, mode: Mode, tag: str,
                   progress: Callable[[Episode, Run | None], None] | None) -> int:
    from selfassess.assess.training.parallel import run_parallel

    ran = [0]

    def commit(done: tuple[Episode, list[Observation], Run]) -> None:
        # A finished episode's observations, in one transaction.
        ep, observations, run = done
        inserted, _ = store.add_many(observations)
        ran[0] += inserted > 0
        if progress is not None:
            progress(ep, run)

    run_parallel(todo, _work, commit, init=_init_worker,
                 initargs=(worlds, seed, source, mode, tag), workers=workers, ray=ray)
    return ran[0]
