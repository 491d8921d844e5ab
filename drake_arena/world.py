"""The arena as the interpreter's world: actions executed physically, outcomes observed.

``ArenaWorld.execute`` runs an action's executor on the station and reads the state after it
off the plant; which success groups held, and which declared failure mode was seen, follow
from that state alone. ``Arenas`` builds one station per set of parts a task handles (an
episode simulates only what it touches) and starts each episode from a seeded reset: the
robot at the caddy station with its arm raised, every part within its jitter on its table.
That reset is also the paper's reset after a failed attempt (arm reset, back to the caddy
station): each attempt starts from it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from selfassess.assess.engines.interpreter import Outcome
from selfassess.domains.errors import DomainError, choices
from selfassess.domains.model import (
    Action,
    Atom,
    Domain,
    Script,
    binding_of,
    ground_conj,
    primitives_of,
)
from selfassess.drake_arena.executors import REGISTRY, Arena, check_registry
from selfassess.drake_arena.motion import ArmIK
from selfassess.drake_arena.scenario import Scenario, load_scenario
from selfassess.drake_arena.skills import SkillError, Skills
from selfassess.drake_arena.station import Station

NEAR = 0.3  # m beyond a table's half length: what lies this close is within reach there
# The failure mode of a step during which the simulator's state stopped being finite (a
# contact solve diverged): the episode's physics ends there, and the command goes on.
FAULT = "simulator-fault"


def non_finite(exc: BaseException) -> bool:
    """Whether ``exc`` is Drake saying the simulated state stopped being finite."""
    # SceneGraph says "non-finite value"; the plant's own checks say "AllFinite(q)" failed.
    return isinstance(exc, RuntimeError) and ("non-finite" in str(exc)
                                              or "AllFinite" in str(exc))
DRIVES = ("goto", "goto-perimeter", "carry", "carry-perimeter")


class ArenaWorld:
    """A World whose primitives run on the Drake station."""

    def __init__(self, domain: Domain, arena: Arena) -> None:
        self.domain = domain
        self.arena = arena
        self.simulated = {p.name for p in arena.station.parts}
        self.errors: list[tuple[str, str]] = []  # (location, why a skill could not start)
        # Where and why the simulator's state stopped being finite; every step from there
        # fails with FAULT at once, and none of them is the robot's experience.
        self.fault: str | None = None

    def observe(self, state: frozenset[Atom]) -> frozenset[Atom]:
        """The state the station shows, keeping from ``state`` what concerns parts this
        station does not simulate (they stay as they were)."""
        parts = {p.name for p in self.arena.scenario.parts}
        kept = {a for a in state if any(x in parts and x not in self.simulated for x in a.args)}
        return self.arena.observer.atoms() | frozenset(kept)

    def freeze_out_of_reach(self, action: str, args: tuple[str, ...]) -> None:
        """Freeze the resting bodies nothing can touch during this action, thaw the rest.

        The robot touches things only at the table of the station it stands at: its base
        meets tables and walls only, and what it carries rides above every table. So while
        it drives, nothing but what it holds can be touched until it arrives (the drive
        thaws what lies at its destination then, see :meth:`arrived`); at a station, only
        what lies at that station's table. A resting part or caddy out of reach would stay
        where it is; frozen, it costs the contact solver nothing. Deliver carries the caddy
        with what is in it: those stay live from the caddy station to the inspection table.
        What rides on the tray (the caddy loaded on it, the parts in it) moves with the
        base: it stays live wherever the robot is, while it drives too. Bodies that touch
        are frozen together or not at all (:meth:`Station.freeze`): a resting caddy stays
        live under a part placed in it that has not come to rest yet.
        """
        here = self.arena.beliefs.location
        if action in DRIVES:
            places: set[str] = set()
        elif action in ("deliver", "deliver-onboard"):
            places = {p for p in (here, "inspection") if p}
        else:
            places = {here} if here else set()
        self._settle_reach(places, freeze=True)

    def arrived(self, location: str) -> None:
        """The robot reached ``location``'s station: what lies at its table comes to life."""
        self._settle_reach({location}, freeze=False)

    def _settle_reach(self, places: set[str], *, freeze: bool) -> None:
        st, sc = self.arena.station, self.arena.scenario
        tables = [sc.table(sc.station(p).table) for p in places]
        held = set(self.arena.observer.grasped())
        rest: set[str] = set()
        for body in [p.name for p in st.parts] + [sc.caddy.name]:
            x, y, _ = st.pose(body).translation()
            near = any(math.hypot(x - t.x, y - t.y) < t.length / 2 + NEAR for t in tables)
            if near or body in held or self.arena.observer.riding(body):
                st.thaw(body)
            elif freeze and (body in st.frozen or st.resting(body)):
                rest.add(body)
        if rest:
            st.freeze(rest)

    def start(self, init: frozenset[Atom]) -> frozenset[Atom]:
        """The state an episode starts from: as observed, with ``init``'s atoms about
        what the station does not simulate."""
        return self.observe(init)

    def execute(self, action: Action, args: tuple[str, ...], state: frozenset[Atom],
                path: str) -> Outcome:
        """Execute ``action(args)`` physically; the outcome is what the plant shows."""
        run = REGISTRY.get(action.name)
        if run is None:
            raise DomainError(f"the arena has no executor for '{action.name}'; executors: "
                              f"{choices(REGISTRY)}")
        failed = (False,) * len(action.groups)
        if self.fault is not None:
            return Outcome(state, 0.0, failed, (FAULT,) * len(action.groups))
        st = self.arena.station
        t0 = st.time
        try:
            # Freezing asks the scene's geometry what touches: a state that stopped being
            # finite since the last step shows there first.
            self.freeze_out_of_reach(action.name, args)
            self.arena.observer.begin()
            try:
                run(self.arena, args)
            except SkillError as exc:
                # No motion reaches (IK found no pose): the robot stops where it is, and
                # what the plant shows decides the outcome like any other failure.
                self.errors.append((path, str(exc)))
            # A solve that diverged in the step's last moments raised nothing yet: what
            # would be observed of it is not the world.
            if not st.finite():
                raise RuntimeError("the plant's state is not finite (non-finite value) "
                                   "at the end of the step")
            after = self.observe(state)
        except RuntimeError as exc:
            if not non_finite(exc):
                raise
            # The plant cannot be observed any more: the state is the last one seen.
            self.fault = f"{path}: {exc}"
            self.errors.append((path, f"{FAULT}: {exc}"))
            return Outcome(state, st.time - t0, failed, (FAULT,) * len(action.groups))
        b = binding_of(action.params, args)
        ok: list[bool] = []
        modes: list[str | None] = []
        for g in action.groups:
            good = all(lit.holds(after) for lit in ground_conj(g.literals, b))
            ok.append(good)
            mode = None
            if not good:
                for fm in action.failures_of(g.name):
                    if all(lit.holds(after) for lit in ground_conj(fm.literals, b)):
                        mode = fm.name
                        break
            modes.append(mode)
        return Outcome(after, st.time - t0, tuple(ok), tuple(modes))


@dataclass
class Episode:
    """One episode's world, ready to run: the station reset, the robot's beliefs fresh."""

    world: ArenaWorld
    state: frozenset[Atom]


class Arenas:
    """Stations by the parts they hold, reused from episode to episode (building one is
    the slow part); one IK plant for all."""

    def __init__(self, domain: Domain, scenario: Scenario | None = None, *,
                 agent: str = "robot", caddy: str = "caddy", meshcat: object = None) -> None:
        check_registry(domain)
        self.domain = domain
        self.scenario = scenario or load_scenario()
        self.agent = agent
        self.caddy = caddy
        self.meshcat = meshcat
        self._stations: dict[frozenset[str], Station] = {}
        self._ik = ArmIK(self.scenario.robot)

    @staticmethod
    def check(domain: Domain, target: Action | Script, args: tuple[str, ...]) -> set[str]:
        """The objects a task handles; a DomainError when the registry does not match the
        domain or the task uses an action the arena cannot execute."""
        check_registry(domain)
        actions, objects = primitives_of(domain, target, args)
        missing = sorted(a for a in actions if a not in REGISTRY)
        if missing:
            raise DomainError(f"the arena cannot execute {', '.join(missing)} (in "
                              f"{target.name}); executors: {choices(REGISTRY)}")
        return objects

    def check_task(self, target: Action | Script, args: tuple[str, ...]) -> frozenset[str]:
        """The parts a task handles (see :meth:`check`)."""
        objects = self.check(self.domain, target, args)
        return frozenset(p.name for p in self.scenario.parts if p.name in objects)

    def station(self, parts: Iterable[str]) -> Station:
        """The station with exactly ``parts`` (built on first use)."""
        key = frozenset(parts)
        if key not in self._stations:
            self._stations[key] = Station(self.scenario, parts=sorted(key),
                                          meshcat=self.meshcat)
        return self._stations[key]

    def episode(self, target: Action | Script, args: tuple[str, ...],
                init: frozenset[Atom], rng: np.random.Generator) -> Episode:
        """Reset the station for a task and return its world and observed start state."""
        parts = self.check_task(target, args)
        st = self.station(parts)
        st.reset(rng)
        arena = Arena(st, rng, agent=self.agent, caddy=self.caddy,
                      skills=Skills(st, self._ik))
        for atom in init:
            if atom.pred == "at" and atom.args[0] == self.agent:
                arena.beliefs.location = atom.args[1]
        world = ArenaWorld(self.domain, arena)
        arena.arrived = world.arrived
        return Episode(world, world.start(init))
