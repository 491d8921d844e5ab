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
from typing import Any

import numpy as np

from selfassess.assess.experience import ExperienceStore, Observation
from selfassess.assess.interpreter import Interpreter, Mode, Run, World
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


def train(problem: Problem, episodes: list[Episode], store: ExperienceStore,
          make_world: Callable[[np.random.Generator, Task], World], *, seed: int,
          source: str, mode: Mode = "strict", tag: str = "train",
          progress: Callable[[Episode, Run | None], None] | None = None) -> int:
    """Execute the episodes not yet in ``store``, committing each observation as it comes.

    Returns how many episodes added observations now. Episode ``i`` uses the generator
    seeded by ``(seed, i)`` and a simulated clock, so a resumed training gives the same
    data. ``make_world(rng, task)`` gives the world of one episode (an arena resets its
    station for the task there).

    Episodes run in order, so only the last one in the store can have been cut short (by
    Ctrl-C or a crash): it runs again. Being seeded it repeats its observations exactly, and
    those already stored are recognised by their content and not stored twice.
    """
    present = store.episodes()
    started = [ep.id for ep in episodes if ep.id in present]
    done = set(started[:-1])
    ran = 0
    for ep in episodes:
        if ep.id in done:
            if progress is not None:
                progress(ep, None)
            continue
        rng = np.random.default_rng([seed, ep.index])
        task = parse_task(ep.task, problem)
        clock = SimClock(EPOCH + timedelta(hours=ep.index))

        added = [0]

        world = make_world(rng, task)

        def record(obs: Observation, clock: SimClock = clock, added: list[int] = added,
                   world: Any = world) -> None:
            clock.advance(obs.duration)
            if getattr(world, "fault", None) is not None:
                return  # the simulator's failure (drake_arena.world.FAULT), not the robot's
            added[0] += store.add(replace(obs, time=clock.iso()))

        interp = Interpreter(problem.domain, world, mode=mode, record=record,
                             source=source, episode=ep.id, tag=tag)
        run = interp.run(task.target, task.call.args, start_state(world, problem.init))
        ran += added[0] > 0
        if progress is not None:
            progress(ep, run)
    return ran
