"""The executors of the domain's primitive actions on the station, and their registry.

Each executor moves the simulated robot with its skills and lets the physics decide what
happened: the interpreter reads the result off the plant (``observe.Observer``). Nothing here
decides success. The sources of failure are physical: where each part lies (randomised at
the reset), the noise of the perceived pose ``find`` returns, the base's localisation error
after every drive, grasps that miss, slip or knock a part over, parts that shake loose while
carried or miss their slot in the caddy.

``REGISTRY`` (:mod:`selfassess.drake_arena.acting`) maps every action name the arena executes
to its executor: importing this module fills it, with the table's executors here and the
tray's (:mod:`selfassess.drake_arena.tray`).
"""

from __future__ import annotations

import math

import numpy as np

from selfassess.drake_arena.acting import (
    ABOVE,
    CARRY_BOTTOM,
    DROP,
    EMPTY,
    END_GRASP,
    PAD_BELOW,
    PAD_REACH,
    RELEASE,
    STEP_IN,
    _caddy_frame,
    _drive,
    _handle,
    _let_go,
    _offset,
    executor,
)
from selfassess.drake_arena.acting import REGISTRY as REGISTRY
from selfassess.drake_arena.acting import TABLE_I as TABLE_I
from selfassess.drake_arena.acting import Arena as Arena
from selfassess.drake_arena.acting import check_registry as check_registry
from selfassess.drake_arena.models import caddy_layout
from selfassess.drake_arena.motion import P_GQ, top_grasp_rotation
from selfassess.drake_arena.scenario import Part
from selfassess.drake_arena.skills import FINGERS, SkillError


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


# The tray's executors register themselves as their module loads; with the table's above,
# REGISTRY then holds every action the arena executes.
from selfassess.drake_arena import tray  # noqa: E402, F401
