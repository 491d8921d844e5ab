"""The executors of the domain's primitive actions on the station, and their registry.

Each executor moves the simulated robot with its skills and lets the physics decide what
happened: the interpreter reads the result off the plant (``observe.Observer``). Nothing here
decides success. The sources of failure are physical: where each part lies (randomised at
the reset), the noise of the perceived pose ``find`` returns, the base's localisation error
after every drive, grasps that miss, slip or knock a part over, parts that shake loose while
carried or miss their slot in the caddy.

``REGISTRY`` maps every action name the arena executes to its executor; ``check_registry``
compares it with a domain both ways when the arena loads.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator

import numpy as np
from pydrake.all import RotationMatrix

from selfassess.domains.errors import DomainError, choices
from selfassess.domains.model import Domain
from selfassess.drake_arena.models import caddy_layout
from selfassess.drake_arena.motion import P_GQ, top_grasp_rotation
from selfassess.drake_arena.observe import FLOOR, Observer
from selfassess.drake_arena.scenario import Part
from selfassess.drake_arena.skills import FINGERS, SkillError, Skills
from selfassess.drake_arena.station import ROBOT_JOINTS, Station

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


# --- perception ------------------------------------------------------------------------------

@executor("find")
def find(arena: Arena, args: tuple[str, ...]) -> None:
    """Look at the table in front: a part inside the head camera's view is perceived at its
    true position plus noise, in the robot's own frame (so where the robot believes its base
    is carries over into the estimate); a part out of view, or on the floor, is not seen."""
    _, name = args
    st, s = arena.station, arena.scenario.sensing
    arena.think_perceiving()
    arena.beliefs.seen.pop(name, None)
    part = arena.part(name)
    p_W = st.pose(part.name).translation()
    q = st.robot_positions()
    c, sn = math.cos(q[2]), math.sin(q[2])
    d = p_W[:2] - q[:2]
    p_B = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], p_W[2]])
    bearing = math.atan2(p_B[1], p_B[0])
    if abs(bearing) > s.fov / 2 or math.hypot(p_B[0], p_B[1]) > s.range or p_W[2] < 0.3:
        return
    noisy = p_B + arena.rng.normal(0.0, [s.perception_xy, s.perception_xy, s.perception_z])
    bx, by, byaw = arena.skills.believed(q)[:3]
    cb, sb = math.cos(byaw), math.sin(byaw)
    arena.beliefs.seen[name] = np.array([bx + cb * noisy[0] - sb * noisy[1],
                                         by + sb * noisy[0] + cb * noisy[1], noisy[2]])


# --- the gripper -----------------------------------------------------------------------------

@executor("opengripper")
def open_gripper(arena: Arena, args: tuple[str, ...]) -> None:
    """Open both fingers to their full travel."""
    arena.skills.set_fingers(arena.scenario.robot.finger_travel)


@executor("closegripper")
def close_gripper(arena: Arena, args: tuple[str, ...]) -> None:
    """Close the fingers."""
    arena.skills.set_fingers(0.0)


def _grasp_point(arena: Arena, part: Part, p_seen: np.ndarray, *, top: bool) -> np.ndarray:
    """Where to put the grasp point for a part perceived at ``p_seen``: low enough on it to
    hold it, high enough that the pads clear the table; a long part by its near end."""
    table = arena.scenario.table(part.table).height
    p = np.array(p_seen, dtype=float)
    if top:
        p[2] = max(p[2] + part.size[2] / 2 - PAD_REACH, table + PAD_BELOW)
    else:
        p[2] = max(p[2], table + PAD_BELOW - 0.01)
        length = max(part.size[:2])
        if part.shape == "box" and length / 2 > END_GRASP:
            yaw = float(arena.skills.believed(arena.station.commanded())[2])
            p[:2] -= (length / 2 - END_GRASP) * np.array([math.cos(yaw), math.sin(yaw)])
    return p


def _grasp(arena: Arena, name: str, *, top: bool) -> None:
    part = arena.part(name)
    seen = arena.beliefs.seen.get(name)
    if seen is None:
        raise SkillError(f"the robot has no estimate of where {name} is")
    arena.think_planning()
    if top:
        arena.skills.step(STEP_IN)  # from above, the arm reaches less far
    target = _grasp_point(arena, part, seen, top=top)
    arena.skills.grasp(part, target, top=top)
    # What the robot knows of its grasp: the part's centre below the grasp point.
    # in the gripper's frame, so that it turns with the hand
    R_WG = arena.skills.gripper_pose().rotation()
    arena.beliefs.grasp_offset[name] = np.asarray(R_WG.inverse().multiply(seen - target))
    if top:
        arena.beliefs.top_grasp.add(name)
    else:
        arena.beliefs.top_grasp.discard(name)


def _offset(arena: Arena, name: str) -> np.ndarray:
    """Where the robot believes the held part's centre is from the grasp point, now."""
    R_WG = arena.skills.gripper_pose().rotation()
    return np.asarray(R_WG.multiply(arena.beliefs.grasp_offset.get(name, np.zeros(3))))


@executor("grasp")
def grasp(arena: Arena, args: tuple[str, ...]) -> None:
    """Reach the perceived part from the side and close the fingers on it."""
    _grasp(arena, args[1], top=False)


@executor("grasp-top")
def grasp_top(arena: Arena, args: tuple[str, ...]) -> None:
    """Reach the perceived part from above and close the fingers on it."""
    _grasp(arena, args[1], top=True)


@executor("pickup")
def pickup(arena: Arena, args: tuple[str, ...]) -> None:
    """Lift the part and bring it in for driving; with nothing grasped yet, grasp it from
    the side first (pickup's third pre-condition)."""
    name = args[1]
    if name not in arena.observer.grasped():
        _grasp(arena, name, top=False)
    arena.think_planning()
    part = arena.part(name)
    grip = arena.skills.gripper_pose().multiply(P_GQ)
    bottom = grip[2] + _offset(arena, name)[2] - part.size[2] / 2
    # High enough that turning and driving carry the part clear of tables and the caddy.
    arena.skills.lift(max(CARRY_BOTTOM - bottom, 0.05))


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


# --- driving ---------------------------------------------------------------------------------

DETOUR = {"short": 1.0, "perimeter": 1.5}


def _drive(arena: Arena, to: str, route: str) -> None:
    arena.think_planning()
    arena.skills.drive_to(to, detour=DETOUR[route], error=arena.localisation_error())
    arena.beliefs.location = to
    if arena.arrived is not None:
        arena.arrived(to)


@executor("goto")
def goto(arena: Arena, args: tuple[str, ...]) -> None:
    """Drive to the station of the first location by the short route."""
    _drive(arena, args[1], "short")


@executor("goto-perimeter")
def goto_perimeter(arena: Arena, args: tuple[str, ...]) -> None:
    """Drive to the station of the first location by the route along the tables."""
    _drive(arena, args[1], "perimeter")


@executor("carry")
def carry(arena: Arena, args: tuple[str, ...]) -> None:
    """Drive to the location holding the part, by the short route."""
    _drive(arena, args[2], "short")


@executor("carry-perimeter")
def carry_perimeter(arena: Arena, args: tuple[str, ...]) -> None:
    """Drive to the location holding the part, by the route along the tables."""
    _drive(arena, args[2], "perimeter")


# --- the caddy -------------------------------------------------------------------------------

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


@executor("place")
def place(arena: Arena, args: tuple[str, ...]) -> None:
    """Put the held part into its slot in the caddy: over the slot at the height it was
    carried (clear of the handle), down until the fingers and the palm are just above the
    caddy's walls, open, withdraw. The part drops the last few centimetres into its slot,
    as parts are dropped into bins."""
    _, name, _ = args
    part = arena.part(name)
    skills = arena.skills
    origin, yaw = _caddy_frame(arena)
    c, s = math.cos(yaw), math.sin(yaw)
    sx, sy, _ = part.slot
    slot = origin + np.array([c * sx - s * sy, s * sx + c * sy, 0.0])
    offset = _offset(arena, name)
    arena.think_planning()
    if name in arena.beliefs.top_grasp:
        skills.step(STEP_IN)  # held from above, the arm reaches less far
    X_WG = skills.gripper_pose()
    above = slot - offset
    above[2] = X_WG.multiply(P_GQ)[2]
    skills.move_to(above, X_WG.rotation(), squeeze=True, angle=0.15)
    above[2] = origin[2] + arena.scenario.caddy.size[2] + RELEASE
    skills.move_to(above, X_WG.rotation(), squeeze=True, angle=0.15)
    _let_go(arena, name)


def _handle(arena: Arena) -> tuple[np.ndarray, float]:
    """The caddy handle's grasp point as the robot believes it, and the caddy's heading."""
    origin, yaw = _caddy_frame(arena)
    hx, hy, hz = caddy_layout(arena.scenario.caddy).handle
    c, s = math.cos(yaw), math.sin(yaw)
    return origin + np.array([c * hx - s * hy, s * hx + c * hy, hz]), yaw


def _step_to(arena: Arena, target: np.ndarray) -> float:
    """How far to step in to reach ``target`` (perceived) from above as from the caddy on
    its place on the map: STEP_IN, plus however much farther ahead the target is than the
    caddy's table from its station. The handle is grasped near the arm's reach, and a caddy
    set down a centimetre farther away than the map has it would be out of it."""
    st, sc = arena.station, arena.scenario
    here = arena.skills.believed(st.commanded())
    station = sc.station(arena.caddy)
    table = sc.table(station.table)
    nominal = abs((table.x - station.x) * math.cos(station.yaw)
                  + (table.y - station.y) * math.sin(station.yaw))
    along = (target[0] - here[0]) * math.cos(here[2]) + (target[1] - here[1]) * math.sin(here[2])
    return float(np.clip(STEP_IN + along - nominal, 0.0, 2 * STEP_IN))


@executor("deliver")
def deliver(arena: Arena, args: tuple[str, ...]) -> None:
    """Step in, grasp the caddy by its handle from above, lift it, drive it to the
    inspection station, step in and set it down on the inspection table, let go."""
    skills, st = arena.skills, arena.station
    handle, _ = _handle(arena)
    arena.think_planning()
    stepped = _step_to(arena, handle)
    skills.step(stepped)
    here = skills.believed(st.commanded())
    R = top_grasp_rotation(float(here[2]))
    skills.set_fingers(arena.scenario.robot.finger_travel)
    # Within 0.15 rad of straight down, as place's motions: the handle post is reached with
    # the torso near its top, and a tighter tolerance left poses the arm has a few
    # centimetres away unsolved (2 of 9 full caddies' delivers failed that way).
    skills.move_to(handle + np.array([0.0, 0.0, ABOVE]), R, squeeze=False, angle=0.15)
    skills.move_to(handle, R, squeeze=False, angle=0.15)
    skills.set_fingers(0.0)
    skills.lift(0.10)
    if max(st.robot_positions()[FINGERS]) < EMPTY:
        # The fingers closed on nothing (the robot feels it in their joints): it does not
        # drive off without the caddy, and steps back to its station, as load-caddy does
        # (stepped in farther than a station's reach, it would be at none).
        skills.set_fingers(arena.scenario.robot.finger_travel)
        skills.raise_arm()
        skills.step(-stepped)
        return
    reach = math.hypot(handle[0] - here[0], handle[1] - here[1])
    height = skills.gripper_pose().multiply(P_GQ)[2]
    _drive(arena, "inspection", "short")
    skills.step(STEP_IN)
    # Down onto the inspection table in front, at the reach it was grasped from.
    t = arena.scenario.table("inspection_table")
    here = skills.believed(st.commanded())
    ahead = np.array([math.cos(here[2]), math.sin(here[2]), 0.0])
    down = np.array([here[0], here[1], 0.0]) + reach * ahead
    down[2] = t.height + caddy_layout(arena.scenario.caddy).handle[2] + DROP
    R = top_grasp_rotation(float(here[2]))
    skills.move_to(np.array([down[0], down[1], max(height, down[2] + ABOVE)]), R,
                   squeeze=True, angle=0.15)
    skills.move_to(down, R, squeeze=True, angle=0.15)
    skills.set_fingers(arena.scenario.robot.finger_travel)
    X_WG = skills.gripper_pose()
    skills.move_to(X_WG.multiply(P_GQ) + np.array([0.0, 0.0, ABOVE]), R, squeeze=False,
                   angle=0.2)
    skills.raise_arm()


# --- the caddy on the robot's tray -----------------------------------------------------------

BACK_OFF = 0.35  # m: the base backs off this far from the table before the arm lowers
# anything to the tray or lifts it from there, so that it passes DESCEND ahead clear of the
# table's edge (a caddy there ends 5 cm short of it)
DESCEND = 0.75  # m ahead of the base: where the hand goes down to the tray's height and up
# again, from above the tables to the tray, in one posture all the way (at 0.70 m a top
# grasp changes posture at 1 m up; nearer in and higher, the arm would have to turn its
# upper arm over)
CLEAR = 0.02  # m: what the hand carries over the caddy on the tray clears its handle post,
# or the tray's lip, by this
SQUARE = ("shoulder_pan", "upperarm_roll", "wrist_roll")  # zero: the arm squared up
SOLVE_STEP = 0.025  # m: a straight motion of the hand is solved this often along it (every
# 15 cm, the solver lost the arm's branch half-way down to the tray)
PIECE = 0.15  # m: and passes through a waypoint this often
JUMP = 1.0  # rad: a joint that moves more than this between two solves has switched branch


def _tray_caddy_frame(arena: Arena) -> tuple[np.ndarray, float]:
    """Where the robot believes the caddy on its tray is (origin at the centre of its floor's
    underside, heading): in the tray's pocket, from where it believes its base is. The tray
    is part of the base, so relative to the base this is exact: an arm motion planned from
    the believed base reaches the tray wherever the base really stands."""
    tray = arena.scenario.robot.tray
    bx, by, byaw = arena.skills.believed(arena.station.commanded())[:3]
    c, s = math.cos(byaw), math.sin(byaw)
    return (np.array([bx + c * tray.x - s * tray.y, by + s * tray.x + c * tray.y, tray.z]),
            float(byaw) + tray.yaw)


def _see_caddy_on_tray(arena: Arena) -> tuple[np.ndarray, float]:
    """Look down at the caddy on the tray: where it is relative to the base plus the
    perception's noise (as ``find`` perceives a part, in the robot's own frame), put where
    the robot believes its base is; its heading the tray's (the lip keeps it square). The
    caddy does not stay where it was set down: it creeps outwards on the tray while the
    base turns, up to the lip."""
    arena.think_perceiving()
    st, s = arena.station, arena.scenario.sensing
    p = arena.observer.as_believed(st.pose(arena.scenario.caddy.name).translation())
    yaw = float(arena.skills.believed(st.commanded())[2])
    n = arena.rng.normal(0.0, s.perception_xy, size=2)
    p[:2] += [math.cos(yaw) * n[0] - math.sin(yaw) * n[1],
              math.sin(yaw) * n[0] + math.cos(yaw) * n[1]]
    p[2] = arena.scenario.robot.tray.z
    return p, yaw + arena.scenario.robot.tray.yaw


def _column(arena: Arena, p_W: np.ndarray, z: float) -> np.ndarray:
    """``p_W`` moved along the base's heading to DESCEND ahead of where the robot believes
    its base is, at height ``z`` (its offset across the heading kept)."""
    b = arena.skills.believed(arena.station.commanded())
    ahead = np.array([math.cos(b[2]), math.sin(b[2]), 0.0])
    d = np.array([p_W[0] - b[0], p_W[1] - b[1], 0.0])
    out: np.ndarray = np.asarray(p_W, dtype=float) + (DESCEND - float(d @ ahead)) * ahead
    out[2] = z
    return out


def _back_to_station(arena: Arena) -> None:
    """Step back to the station the robot drove to, if it stepped in towards the table (a
    top grasp does), so that backing off starts from the station."""
    b, loc = arena.skills.base_belief, arena.beliefs.location
    if b is None or loc is None:
        return
    s = arena.scenario.station(loc)
    forward = (b[0] - s.x) * math.cos(s.yaw) + (b[1] - s.y) * math.sin(s.yaw)
    if forward > 1e-3:
        arena.skills.step(-forward)


def straight_path(skills: Skills, q: np.ndarray, start: np.ndarray, R_WG: RotationMatrix,
                  *points: np.ndarray) -> list[np.ndarray]:
    """Joint waypoints (every PIECE) that take the grasp point from ``start`` in straight
    lines through ``points``, the gripper at ``R_WG``, from joint positions ``q``: inverse
    kinematics every SOLVE_STEP, each from the last, so that the arm keeps to one branch and
    the hand to the line (one solve for a far point can swing what the hand holds through a
    wide arc). A SkillError when a point is out of reach, or when the arm would have to
    switch branches (turn its upper arm over) on the way."""
    every = max(1, round(PIECE / SOLVE_STEP))
    path: list[np.ndarray] = []
    for p in points:
        n = max(1, math.ceil(float(np.linalg.norm(p - start)) / SOLVE_STEP))
        for k in range(1, n + 1):
            point = start + (p - start) * k / n
            solved = skills.solve(q, point, R_WG, angle=0.15)
            where = ", ".join(f"{x:.3f}" for x in point)
            if solved is None:
                raise SkillError(f"no arm pose reaches ({where}) from here")
            if float(np.max(np.abs(solved[3:10] - q[3:10]))) > JUMP:
                raise SkillError(f"the arm would have to turn over to reach ({where})")
            q = solved
            if k % every == 0 or k == n:
                path.append(q)
        start = p
    return path


def _move_straight(arena: Arena, R_WG: RotationMatrix, *points: np.ndarray,
                   squeeze: bool) -> list[np.ndarray]:
    """Move the grasp point in straight lines through ``points`` (:func:`straight_path`),
    squeezing what it holds or the fingers as they are; the joint path it took. Nothing
    moves when the path cannot be planned."""
    skills = arena.skills
    path = straight_path(skills, arena.station.commanded(), skills.gripper_pose().multiply(P_GQ),
                         R_WG, *points)
    for q in path:
        # squeezing: the fingers' force limit holds on
        q[FINGERS] = 0.0 if squeeze else arena.station.commander.hold[FINGERS]
    skills.move_joints(*path)
    return path


def _retrace(arena: Arena, path: list[np.ndarray]) -> None:
    """Move back along a joint path the arm took, the fingers as they are now: the way the
    hand came is clear, and it ends in the posture the path started from."""
    fingers = arena.station.commander.hold[FINGERS]
    back = [np.array(q) for q in reversed(path)]
    for q in back:
        q[FINGERS] = fingers
    arena.skills.move_joints(*back)


def _square_to(arena: Arena, p_WQ: np.ndarray, R_WG: RotationMatrix, *,
               squeeze: bool) -> np.ndarray:
    """Move the grasp point to ``p_WQ`` in the arm's usual posture, solved from the arm
    squared up (shoulder pan, upper arm roll and wrist roll at zero) rather than from where it
    is: a grasp can leave the arm turned, and the straight lines from here on keep whatever
    posture they start in. Returns the joint positions it moved to."""
    skills, st = arena.skills, arena.station
    square = st.commanded()
    square[[ROBOT_JOINTS.index(j) for j in SQUARE]] = 0.0
    solved = skills.solve(square, p_WQ, R_WG, angle=0.15)
    if solved is None:
        raise SkillError("no arm pose reaches ({}) from here".format(
            ", ".join(f"{x:.3f}" for x in p_WQ)))
    solved[FINGERS] = 0.0 if squeeze else st.commander.hold[FINGERS]
    skills.move_joints(solved)
    return solved


def _take_handle(arena: Arena, handle: np.ndarray, *via: np.ndarray) -> bool:
    """Grasp the caddy's handle post at ``handle`` from above and close on it; whether the
    fingers closed on something (the robot feels it in their joints). When they did not,
    the hand opens again and the arm rises. With ``via``, the hand reaches the first point
    with its upper arm squared up and goes on through the rest to above the handle in
    straight lines (to the tray: down in front of it and in over the caddy low; from the
    raised arm straight there, the arm would turn its upper arm over)."""
    skills, st = arena.skills, arena.station
    R = top_grasp_rotation(float(skills.believed(st.commanded())[2]))
    pre = handle + np.array([0.0, 0.0, ABOVE])
    skills.set_fingers(arena.scenario.robot.finger_travel)
    if via:
        _square_to(arena, via[0], R, squeeze=False)
        _move_straight(arena, R, *via[1:], pre, handle, squeeze=False)
    else:
        skills.move_to(pre, R, squeeze=False)
        skills.move_to(handle, R, squeeze=False)
    skills.set_fingers(0.0)
    if max(st.robot_positions()[FINGERS]) >= EMPTY:
        return True
    skills.set_fingers(arena.scenario.robot.finger_travel)
    skills.raise_arm()
    return False


def _low(arena: Arena) -> float:
    """The height of the handle's grasp point while the caddy passes over the tray's lip."""
    tray, layout = arena.scenario.robot.tray, caddy_layout(arena.scenario.caddy)
    return tray.z + tray.lip + CLEAR + layout.handle[2]


@contextlib.contextmanager
def _returning(arena: Arena, forward: float = BACK_OFF) -> Iterator[None]:
    """Step ``forward`` when the body is done, backed off from the table, also when a
    motion in it cannot be planned: the robot ends at its station."""
    try:
        yield
    finally:
        arena.skills.step(forward)


@executor("load-caddy")
def load_caddy(arena: Arena, args: tuple[str, ...]) -> None:
    """At the caddy station: step in, grasp the caddy's handle post from above (as deliver
    does) and lift the caddy, back off from the table, lower the caddy in front and bring it
    in over the tray, set it down in the pocket, let go, withdraw the way the hand came,
    raise the arm and return to the station."""
    skills = arena.skills
    handle, _ = _handle(arena)
    arena.think_planning()
    skills.step(STEP_IN)
    if not _take_handle(arena, handle):
        skills.step(-STEP_IN)
        return
    skills.lift(0.10)
    R = skills.gripper_pose().rotation()
    lifted = skills.gripper_pose().multiply(P_GQ)
    skills.step(-(STEP_IN + BACK_OFF))
    with _returning(arena):
        origin, _ = _tray_caddy_frame(arena)
        top = origin + np.array(caddy_layout(arena.scenario.caddy).handle)
        high, low = _column(arena, top, float(lifted[2])), _column(arena, top, _low(arena))
        over = top.copy()
        over[2] = low[2]
        path = [_square_to(arena, high, R, squeeze=True)]
        path += _move_straight(arena, R, low, over, squeeze=True)
        _move_straight(arena, R, top + np.array([0.0, 0.0, DROP]), squeeze=True)
        skills.set_fingers(arena.scenario.robot.finger_travel)
        _retrace(arena, path)
        skills.raise_arm()


@executor("place-onboard")
def place_onboard(arena: Arena, args: tuple[str, ...]) -> None:
    """At the part's station holding it, put it into its slot of the caddy on the tray, as
    place does into the caddy on its table: back off from the table, look at the caddy on
    the tray, lower the part in front until it clears the caddy's handle post, bring it over
    its slot, down until the fingers and the palm are just above the caddy's walls, open,
    withdraw the way the hand came, raise the arm and return to the station."""
    _, name, _ = args
    part = arena.part(name)
    skills, caddy = arena.skills, arena.scenario.caddy
    _back_to_station(arena)
    arena.think_planning()
    skills.step(-BACK_OFF)
    with _returning(arena):
        origin, yaw = _see_caddy_on_tray(arena)
        c, s = math.cos(yaw), math.sin(yaw)
        sx, sy, _ = part.slot
        offset = _offset(arena, name)
        R = skills.gripper_pose().rotation()
        at = origin + np.array([c * sx - s * sy, s * sx + c * sy, 0.0]) - offset
        # The part's underside CLEAR above the post's top (it hangs below the grasp point
        # by the offset's height and half its own).
        at[2] = origin[2] + caddy.size[2] + caddy.handle_height + CLEAR + part.size[2] / 2 \
            - offset[2]
        carried = float(skills.gripper_pose().multiply(P_GQ)[2])
        high, low = _column(arena, at, carried), _column(arena, at, float(at[2]))
        release = at.copy()
        release[2] = origin[2] + caddy.size[2] + RELEASE
        path = [_square_to(arena, high, R, squeeze=True)]
        path += _move_straight(arena, R, low, at, squeeze=True)
        down = _move_straight(arena, R, release, squeeze=True)
        # Just wide enough to let go, as release does.
        skills.set_fingers(min(arena.scenario.robot.finger_travel,
                               min(part.size[:2]) / 2 + LET_GO))
        _retrace(arena, path + down[:-1])
        skills.raise_arm()
        arena.beliefs.grasp_offset.pop(name, None)
        arena.beliefs.top_grasp.discard(name)


@executor("deliver-onboard")
def deliver_onboard(arena: Arena, args: tuple[str, ...]) -> None:
    """Drive to the inspection station with the caddy riding on the tray, back off from the
    table, look at the caddy, grasp its handle post from above, bring the caddy out in front
    of the tray and lift it above the tabletop, step in and set it down on the inspection
    table, let go."""
    skills = arena.skills
    _drive(arena, "inspection", "short")
    arena.think_planning()
    skills.step(-BACK_OFF)
    layout = np.array(caddy_layout(arena.scenario.caddy).handle)
    t = arena.scenario.table(arena.scenario.station("inspection").table)
    lifted = t.height + layout[2] + DROP + ABOVE
    with _returning(arena):
        origin, _ = _see_caddy_on_tray(arena)
        top = origin + layout
        over = top.copy()
        over[2] = _low(arena)
        high, low = _column(arena, top, lifted), _column(arena, top, float(top[2]) + ABOVE)
        if not _take_handle(arena, top, high, low):
            return
        R = skills.gripper_pose().rotation()
        _move_straight(arena, R, over, _column(arena, top, over[2]), high, squeeze=True)
    skills.step(STEP_IN)
    # Down onto the table's centre line in front, as deliver sets it down.
    here = skills.believed(arena.station.commanded())
    ahead = np.array([math.cos(here[2]), math.sin(here[2]), 0.0])
    reach = (t.x - here[0]) * ahead[0] + (t.y - here[1]) * ahead[1]
    down = np.array([here[0], here[1], 0.0]) + reach * ahead
    down[2] = t.height + layout[2] + DROP
    via = down.copy()
    via[2] = lifted
    path = _move_straight(arena, R, via, squeeze=True)
    down_path = _move_straight(arena, R, down, squeeze=True)
    skills.set_fingers(arena.scenario.robot.finger_travel)
    _retrace(arena, path[-1:] + down_path[:-1])
    skills.raise_arm()
