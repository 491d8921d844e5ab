"""The executors of the caddy on the robot's tray: loading it, placing parts into it there,
and delivering it from the tray (the domain's ``-onboard`` actions), with the straight hand
motions they are made of."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import numpy as np
from pydrake.all import RotationMatrix

from selfassess.drake_arena.acting import (
    ABOVE,
    DROP,
    EMPTY,
    LET_GO,
    RELEASE,
    STEP_IN,
    Arena,
    _drive,
    _handle,
    _offset,
    executor,
)
from selfassess.drake_arena.models import caddy_layout
from selfassess.drake_arena.motion import P_GQ, top_grasp_rotation
from selfassess.drake_arena.skills import FINGERS, SkillError, Skills
from selfassess.drake_arena.station import ROBOT_JOINTS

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
