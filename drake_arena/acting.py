"""The arena as the executors act in it: the :class:`Arena` (station, skills, observer), the
registry of executors by action name, the distances they share, and the moves both the
table's executors (:mod:`selfassess.drake_arena.executors`) and the tray's
(:mod:`selfassess.drake_arena.tray`) make: driving, letting go, the caddy's frame and handle.

``REGISTRY`` maps every action name the arena executes to its executor (importing
:mod:`selfassess.drake_arena.executors` fills it); ``check_registry`` compares it with a
domain both ways when the arena loads.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

import numpy as np

from selfassess.domains.errors import DomainError, choices
from selfassess.domains.model import Domain
from selfassess.drake_arena.models import caddy_layout
from selfassess.drake_arena.motion import P_GQ
from selfassess.drake_arena.observe import FLOOR, Observer
from selfassess.drake_arena.scenario import Part
from selfassess.drake_arena.skills import SkillError, Skills
from selfassess.drake_arena.station import Station

# The actions of the paper's Table I: the arena must execute every one of them.
TABLE_I = ("find", "opengripper", "closegripper", "grasp", "pickup", "release", "goto",
           "carry", "place", "deliver")


CARRY_BOTTOM = 1.10  # m: a carried part's underside, above the caddy's handle (1.01 m) with room


# for a long part drooping in its grasp
PAD_REACH = 0.025  # m: a finger pad reaches this far either side of the grasp point


PAD_BELOW = 0.03  # m: the lowest a grasp point may be above the table, clearing the pads


END_GRASP = 0.035  # m: a long part is taken this far in from its near end


DROP = 0.015  # m: the caddy is let go this far above the inspection table


EMPTY = 0.004  # m: fingers closer than this to the centre hold nothing


LET_GO = 0.01  # m: each finger opens this far beyond the part to let go of it


WITHDRAW = 0.12  # m: the hand rises this far after letting go


STEP_IN = 0.12  # m: the base steps this far in towards a table to reach over it from above


RELEASE = 0.04  # m: the grasp point above the caddy's rim where a part is let go: the pads


# and the palm (2.5 cm below it) clear the walls
ABOVE = 0.06  # m: the approach to a slot or a table passes this far above where it ends


TILTED = math.radians(20)  # a caddy tilted more than this is not standing on its floor


class Arena:
    """The robot on the station: its skills, its beliefs, the generator of its errors."""

    def __init__(self, station: Station, rng: np.random.Generator, *, agent: str = "robot",
                 caddy: str = "caddy", skills: Skills | None = None) -> None:
        self.station = station
        self.scenario = station.scenario
        self.rng = rng
        self.skills = skills or Skills(station)
        self.observer = Observer(station, agent, caddy,
                                 base_belief=lambda: self.skills.base_belief)
        self.agent = agent
        self.caddy = caddy
        # Told when a drive reaches a station (the world wakes what lies there).
        self.arrived: Callable[[str], None] | None = None

    @property
    def beliefs(self):  # type: ignore[no-untyped-def]
        """The robot's beliefs (where it is, what it saw, how it grasped)."""
        return self.observer.beliefs

    def part(self, name: str) -> Part:
        """The scenario's part ``name``, which must be on the station."""
        for p in self.station.parts:
            if p.name == name:
                return p
        raise SkillError(f"part '{name}' is not on this station")

    def think(self, seconds: float) -> float:
        """Time the robot spends perceiving or planning; the world goes on meanwhile."""
        self.station.wait(seconds)
        return seconds

    def _cost(self, mean: float) -> float:
        # A gamma-distributed time with the scenario's shape: never negative, a long tail
        # (a perception or a motion plan now and then takes much longer than usual).
        shape = self.scenario.sensing.time_shape
        return float(self.rng.gamma(shape, mean / shape))

    def think_perceiving(self) -> float:
        """The time one perception takes."""
        return self.think(self._cost(self.scenario.sensing.perception_time))

    def think_planning(self) -> float:
        """The time planning one motion takes."""
        return self.think(self._cost(self.scenario.sensing.planning_time))

    def localisation_error(self) -> tuple[float, float, float]:
        """Where the base will really stop, against the station it aims for."""
        s = self.scenario.sensing
        dx, dy = self.rng.normal(0.0, s.localization_xy, size=2)
        return float(dx), float(dy), float(self.rng.normal(0.0, s.localization_yaw))


Executor = Callable[[Arena, tuple[str, ...]], None]


REGISTRY: dict[str, Executor] = {}


def executor(name: str) -> Callable[[Executor], Executor]:
    """Register the executor of the domain action ``name``."""
    def deco(fn: Executor) -> Executor:
        REGISTRY[name] = fn
        return fn
    return deco


def check_registry(domain: Domain, required: tuple[str, ...] = TABLE_I) -> None:
    """Both ways: every action in ``required`` has an executor and every executor names an
    action of ``domain``; a DomainError otherwise."""
    missing = [a for a in required if a not in REGISTRY]
    if missing:
        raise DomainError(f"the arena has no executor for {', '.join(missing)}; "
                          f"executors: {choices(REGISTRY)}")
    unknown = [a for a in REGISTRY if a not in domain.actions]
    if unknown:
        raise DomainError(f"the arena's executors {', '.join(unknown)} name no action of "
                          f"domain '{domain.name}'; its actions: {choices(domain.actions)}")


def _offset(arena: Arena, name: str) -> np.ndarray:
    """Where the robot believes the held part's centre is from the grasp point, now."""
    R_WG = arena.skills.gripper_pose().rotation()
    return np.asarray(R_WG.multiply(arena.beliefs.grasp_offset.get(name, np.zeros(3))))


@executor("release")
def release(arena: Arena, args: tuple[str, ...]) -> None:
    """Open the fingers where the hand is, back off upwards and raise the arm."""
    _let_go(arena, args[1])


def _let_go(arena: Arena, name: str) -> None:
    skills = arena.skills
    # Just wide enough to let go: opened all the way, a finger pressing on a caddy wall
    # would lift the caddy by friction as the hand rises.
    part = arena.part(name)
    skills.set_fingers(min(arena.scenario.robot.finger_travel,
                           min(part.size[:2]) / 2 + LET_GO))
    X_WG = skills.gripper_pose()
    # Straight up out of the way before the arm swings up: withdrawing along the approach
    # or swinging at once would sweep the open fingers through the part just let go.
    with contextlib.suppress(SkillError):  # no room above: raising the arm still clears it
        skills.move_to(X_WG.multiply(P_GQ) + np.array([0.0, 0.0, WITHDRAW]),
                       X_WG.rotation(), squeeze=False, angle=0.2)
    skills.raise_arm()
    arena.beliefs.grasp_offset.pop(name, None)
    arena.beliefs.top_grasp.discard(name)


DETOUR = {"short": 1.0, "perimeter": 1.5}


def _drive(arena: Arena, to: str, route: str) -> None:
    arena.think_planning()
    arena.skills.drive_to(to, detour=DETOUR[route], error=arena.localisation_error())
    arena.beliefs.location = to
    if arena.arrived is not None:
        arena.arrived(to)


def _caddy_frame(arena: Arena) -> tuple[np.ndarray, float]:
    """Where the robot perceives the caddy (the centre of its floor, and its heading): one
    perception of its pose in the robot's own frame, with the perception noise, put where
    the robot believes its base is (so, as for ``find``, the base's localisation error
    cancels, and a caddy that was moved is found where it is). A caddy out of the head
    camera's view, or off its table, is not perceived, and the motion is not attempted."""
    st, s = arena.station, arena.scenario.sensing
    arena.think_perceiving()
    X_WC = st.pose(arena.scenario.caddy.name)
    p_W = X_WC.translation()
    R = X_WC.rotation().matrix()
    q = st.robot_positions()
    c, sn = math.cos(q[2]), math.sin(q[2])
    d = p_W[:2] - q[:2]
    p_B = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], p_W[2]])
    if abs(math.atan2(p_B[1], p_B[0])) > s.fov / 2 or math.hypot(p_B[0], p_B[1]) > s.range \
            or p_W[2] < FLOOR or R[2, 2] < math.cos(TILTED):
        raise SkillError("the robot does not perceive the caddy upright in front of it")
    noisy = p_B + arena.rng.normal(0.0, [s.perception_caddy_xy, s.perception_caddy_xy,
                                         s.perception_z])
    yaw_B = math.atan2(R[1, 0], R[0, 0]) - q[2] + float(arena.rng.normal(0.0,
                                                                         s.perception_yaw))
    bx, by, byaw = arena.skills.believed(q)[:3]
    cb, sb = math.cos(byaw), math.sin(byaw)
    origin = np.array([bx + cb * noisy[0] - sb * noisy[1], by + sb * noisy[0] + cb * noisy[1],
                       noisy[2]])
    return origin, float(byaw + yaw_B)


def _handle(arena: Arena) -> tuple[np.ndarray, float]:
    """The caddy handle's grasp point as the robot believes it, and the caddy's heading."""
    origin, yaw = _caddy_frame(arena)
    hx, hy, hz = caddy_layout(arena.scenario.caddy).handle
    c, s = math.cos(yaw), math.sin(yaw)
    return origin + np.array([c * hx - s * hy, s * hx + c * hy, hz]), yaw
