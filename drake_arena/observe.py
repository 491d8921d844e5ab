"""Reading the domain's atoms off the simulated world.

Every atom of an experience record comes from the plant: where the base stands, what the
fingers touch, where each part and the caddy lie. Two atoms are the robot's own beliefs,
kept as a real robot keeps them: ``see`` (what its last ``find`` perceived, while the part has
not moved away from that estimate) and which grasp it used; ``at`` is the location it last
drove to, while the base stands at that location's station.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.all import RigidTransform

from selfassess.domains.model import Atom
from selfassess.drake_arena.scenario import LIP_WALL
from selfassess.drake_arena.station import ROBOT_JOINTS, Station

AT_TOLERANCE = (0.05, 0.1)  # m, rad: the base is "at" a station within these
AT_REACH = 0.15  # m: and up to this far ahead of it, stepped in towards the table
LIFTED = 0.02  # m above its resting height: a grasped part off the table is held
OPEN = 0.02  # m: each finger this far from the centre or more is open
SEE_TOLERANCE = 0.04  # m: a perceived part that moved farther is no longer where it was
# seen (four standard deviations of the perception noise: a part that has not moved is)
TIPPED = math.radians(45)  # a part tilted more than this is knocked over
FLOOR = 0.3  # m: a part below this height has fallen to the floor
LOADED = (0.01, 0.1)  # m, rad: a caddy this close to the tray's top and this level rests on it
RIDE = 0.25  # m: what lies over the tray up to this high rides on it (the caddy, its parts)


@dataclass
class Beliefs:
    """What the robot believes beyond what it can measure at once."""

    location: str | None = None
    seen: dict[str, np.ndarray] = field(default_factory=dict)  # part -> perceived position
    top_grasp: set[str] = field(default_factory=set)
    # part -> its perceived centre relative to the grasp point, in the gripper's frame, as
    # the grasp was planned
    grasp_offset: dict[str, np.ndarray] = field(default_factory=dict)


class Observer:
    """Computes the true atoms of the domain's predicates from the station and beliefs."""

    def __init__(self, station: Station, agent: str, caddy: str,
                 base_belief: Callable[[], np.ndarray | None] | None = None) -> None:
        self.station = station
        self.agent = agent
        self.caddy = caddy
        self.beliefs = Beliefs()
        # The parts in the caddy when the action now running began (:meth:`begin`): one
        # that is not in it any more, and not in the hand, has spilled out of it during
        # that action. A spill belongs to the action that caused it, not to every later one.
        self.was_in: set[str] = set()
        # Where the robot believes its base is (x, y, yaw), None where it really is.
        self.base_belief = base_belief or (lambda: None)

    def as_believed(self, p_W: np.ndarray) -> np.ndarray:
        """A true world position as the robot would place it: relative to its real base,
        put where it believes its base is. What it perceives is in its own frame, so this
        is where it should see a part that has not moved."""
        belief = self.base_belief()
        if belief is None:
            return p_W
        q = self.station.robot_positions()
        c, s = math.cos(q[2]), math.sin(q[2])
        d = p_W[:2] - q[:2]
        rel = (c * d[0] + s * d[1], -s * d[0] + c * d[1])
        cb, sb = math.cos(belief[2]), math.sin(belief[2])
        return np.array([belief[0] + cb * rel[0] - sb * rel[1],
                         belief[1] + sb * rel[0] + cb * rel[1], p_W[2]])

    def begin(self) -> None:
        """An action begins: what is in the caddy now is what it may spill."""
        st = self.station
        grasped = set(self.grasped())
        self.was_in = {p.name for p in st.parts if p.name not in grasped
                       and self._in_caddy(st.pose(p.name).translation())}

    def _touching(self, a: str, b: str) -> bool:
        return self.station.touching(a, b) is not None

    def grasped(self) -> list[str]:
        """Parts both finger pads touch."""
        return [p.name for p in self.station.parts
                if self._touching("left_finger", p.name) and self._touching("right_finger",
                                                                            p.name)]

    def at(self) -> str | None:
        """The location the robot drove to, if the base stands at its station: within 5 cm
        and 0.1 rad of it, or stepped up to AT_REACH closer to its table."""
        loc = self.beliefs.location
        if loc is None:
            return None
        s = self.station.scenario.station(loc)
        q = self.station.robot_positions()
        dx, dy = q[0] - s.x, q[1] - s.y
        along = dx * math.cos(s.yaw) + dy * math.sin(s.yaw)
        across = -dx * math.sin(s.yaw) + dy * math.cos(s.yaw)
        dyaw = abs((q[2] - s.yaw + math.pi) % (2 * math.pi) - math.pi)
        tol, turn = AT_TOLERANCE
        inside = -tol <= along <= AT_REACH + tol and abs(across) <= tol
        return loc if inside and dyaw <= turn else None

    def atoms(self) -> frozenset[Atom]:
        """Every true atom the station can tell."""
        st, a = self.station, self.agent
        out: set[Atom] = set()
        loc = self.at()
        if loc is not None:
            out.add(Atom("at", (a, loc)))
        q = st.robot_positions()
        fingers = q[ROBOT_JOINTS.index("left_finger"):]
        grasped = self.grasped()
        # Fingers stopped apart by a part are closed on it, not open.
        if min(fingers) >= OPEN and not grasped:
            out.add(Atom("gripper-open", (a,)))
        if not grasped:
            out.add(Atom("hand-empty", (a,)))
        for part in st.parts:
            X = st.pose(part.name)
            p = X.translation()
            table = st.scenario.table(part.table)
            rest = table.height + part.size[2] / 2
            if part.name in grasped:
                out.add(Atom("grasping", (a, part.name)))
                if part.name in self.beliefs.top_grasp:
                    out.add(Atom("grasp-from-top", (a, part.name)))
                if p[2] > rest + LIFTED:
                    out.add(Atom("holding", (a, part.name)))
            seen = self.beliefs.seen.get(part.name)
            if seen is not None and (part.name in grasped or np.linalg.norm(
                    self.as_believed(p) - seen) <= SEE_TOLERANCE):
                out.add(Atom("see", (a, part.name)))
            tilt = math.acos(max(-1.0, min(1.0, X.rotation().matrix()[2, 2])))
            if p[2] < FLOOR and not self.riding(part.name):
                out.add(Atom("dropped", (part.name,)))
            elif tilt > TIPPED and part.name not in grasped and part.shape == "cylinder":
                out.add(Atom("knocked-over", (part.name,)))
            if part.name not in grasped and self._in_caddy(p):
                out.add(Atom("in", (part.name, self.caddy)))
            elif part.name in self.was_in and part.name not in grasped:
                out.add(Atom("spilled", (self.caddy,)))
        if self._caddy_on("inspection_table"):
            out.add(Atom("on", (self.caddy, "inspection")))
        if self.caddy_loaded():
            out.add(Atom("caddy-loaded", (a, self.caddy)))
        return frozenset(out)

    def _in_caddy(self, p_W: np.ndarray) -> bool:
        c = self.station.scenario.caddy
        X_WC = self.station.pose(c.name)
        p_C = X_WC.inverse().multiply(p_W)
        return bool(abs(p_C[0]) < c.size[0] / 2 and abs(p_C[1]) < c.size[1] / 2
                    and 0.0 < p_C[2] < c.size[2])

    def _caddy_on(self, table_name: str) -> bool:
        t = self.station.scenario.table(table_name)
        X_WC = self.station.pose(self.station.scenario.caddy.name)
        p = X_WC.translation()
        c, s = math.cos(t.yaw), math.sin(t.yaw)
        dx, dy = p[0] - t.x, p[1] - t.y
        along, across = c * dx + s * dy, -s * dx + c * dy
        return bool(abs(along) < t.length / 2 and abs(across) < t.width / 2
                    and abs(p[2] - t.height) < 0.02)

    # --- the tray on the base ------------------------------------------------------------
    def tray_pose(self) -> RigidTransform:
        """X_WT: the tray's frame, on its top at the pocket's centre, turned as the caddy
        stands on it."""
        st = self.station
        return st.plant.GetFrameByName("tray").CalcPoseInWorld(st.plant_context)

    def riding(self, body: str) -> bool:
        """Whether ``body`` lies over the tray, on it or in the caddy on it: it rides with
        the base wherever the robot drives."""
        p = self.tray_pose().inverse().multiply(self.station.pose(body).translation())
        half = self.station.scenario.robot.tray.pocket / 2 + LIP_WALL
        return bool(abs(p[0]) <= half and abs(p[1]) <= half and -LIP_WALL <= p[2] <= RIDE)

    def caddy_held(self) -> bool:
        """Both finger pads touch the caddy."""
        return self._touching("left_finger", f"{self.station.scenario.caddy.name}::") and \
            self._touching("right_finger", f"{self.station.scenario.caddy.name}::")

    def caddy_loaded(self) -> bool:
        """The caddy rests on the tray, in its pocket and level, and is not held."""
        st = self.station
        c = st.scenario.caddy.name
        X_TC = self.tray_pose().InvertAndCompose(st.pose(c))
        p = X_TC.translation()
        tilt = math.acos(max(-1.0, min(1.0, X_TC.rotation().matrix()[2, 2])))
        half = st.scenario.robot.tray.pocket / 2
        height, level = LOADED
        return bool(abs(p[0]) <= half and abs(p[1]) <= half and abs(p[2]) <= height
                    and tilt <= level and not self.caddy_held())
