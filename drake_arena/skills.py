"""The robot's skills on the station: driving, the gripper, reaching, grasping, lifting.

Each skill moves the simulated robot with its real motion (trajectories at the Fetch's speed
and acceleration limits, tracked by the joint PD in the plant) and returns the simulated
seconds it took. They are the building blocks of the executors of the domain's actions; what
an action achieved is read off the plant, not assumed.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.all import RigidTransform, RotationMatrix

from selfassess.drake_arena.motion import (
    P_GQ,
    ArmIK,
    joint_trajectory,
    side_grasp_rotation,
    top_grasp_rotation,
)
from selfassess.drake_arena.scenario import Part
from selfassess.drake_arena.station import ROBOT_JOINTS, Station, base_path, raised_arm

FINGERS = slice(ROBOT_JOINTS.index("left_finger"), ROBOT_JOINTS.index("right_finger") + 1)
APPROACH = 0.12  # m: the pre-grasp stands this far back from the grasp along the approach
CLEARANCE = 0.12  # m: the transfer waypoint above the pre-grasp
SETTLE = 0.3  # s: let a motion come to rest before judging it


class SkillError(Exception):
    """A skill cannot even start (no IK solution, unknown station)."""


class Skills:
    """Motion skills of the robot on one station."""

    def __init__(self, station: Station, ik: ArmIK | None = None) -> None:
        self.station = station
        self.robot = station.scenario.robot
        self.ik = ik or ArmIK(self.robot)
        # Where the robot believes its base stands (x, y, yaw); None: where it really is.
        # Arm motions are planned from the belief and executed from the real base, so a
        # localisation error moves the gripper by as much.
        self.base_belief: np.ndarray | None = None

    def believed(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the base where the robot believes it is."""
        out = np.array(q, dtype=float)
        if self.base_belief is not None:
            out[:3] = self.base_belief
        return out

    def solve(self, q: np.ndarray, p_WQ: np.ndarray, R_WG: RotationMatrix, *,
              angle: float = 0.05) -> np.ndarray | None:
        """IK from the believed base; the answer keeps the real base's joints of ``q``."""
        sol = self.ik.solve(self.believed(q), p_WQ, R_WG, angle=angle)
        if sol is None:
            return None
        sol[:3] = q[:3]
        return sol

    def gripper_pose(self) -> RigidTransform:
        """X_WG as the robot believes it (from the believed base and its joints)."""
        ctx = self.ik.plant.CreateDefaultContext()
        self.ik.plant.SetPositions(ctx, self.believed(self.station.commanded()))
        return self.ik.plant.GetFrameByName("gripper").CalcPoseInWorld(ctx)

    def move_joints(self, *waypoints: np.ndarray) -> float:
        """Move through joint-space ``waypoints`` (ROBOT_JOINTS order) at the speed limits."""
        return self._move(*waypoints)

    def _move(self, *waypoints: np.ndarray) -> float:
        t0 = self.station.time
        path = joint_trajectory([self.station.commanded(), *waypoints],
                                joint_speed=self.robot.arm_joint_speed,
                                torso_speed=self.robot.torso_speed,
                                base_speed=self.robot.nav_speed)
        self.station.follow(path)
        self.station.wait(SETTLE)
        return self.station.time - t0

    def drive_to(self, name: str, *, detour: float = 1.0,
                 error: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> float:
        """Drive the base to the station of location ``name``; ``detour`` > 1 stretches the
        drive as a longer route would (a waypoint off the straight line). The base really
        stops ``error`` (x, y, yaw) away from the station while the robot believes it is at
        the station: its localisation error."""
        goal = self.station.scenario.station(name)
        q = self.station.commanded()
        t0 = self.station.time
        start = (float(q[0]), float(q[1]), float(q[2]))
        legs = [(goal.x + error[0], goal.y + error[1], goal.yaw + error[2])]
        if detour > 1.0:
            mx, my = (start[0] + goal.x) / 2, (start[1] + goal.y) / 2
            # Bow the route towards the arena's edge, along the tables.
            norm = math.hypot(mx, my) or 1.0
            bow = (detour - 1.0) * math.hypot(goal.x - start[0], goal.y - start[1]) / 2
            legs.insert(0, (mx + bow * mx / norm, my + bow * my / norm, start[2]))
        for leg in legs:
            here = self.station.commanded()
            path = base_path((float(here[0]), float(here[1]), float(here[2])), leg,
                             speed=self.robot.nav_speed, accel=self.robot.nav_accel,
                             turn_speed=self.robot.turn_speed,
                             turn_accel=self.robot.turn_accel, other=here[3:])
            self.station.follow(path)
        self.station.wait(SETTLE)
        self.base_belief = np.array([goal.x, goal.y, goal.yaw])
        return self.station.time - t0

    def step(self, forward: float) -> float:
        """Move the base ``forward`` metres along its heading (negative: back), for a reach
        the arm cannot make from the station; odometry over so short a move is exact."""
        here = self.station.commanded()
        yaw = float(here[2])
        goal = (float(here[0]) + forward * math.cos(yaw), float(here[1]) + forward * math.sin(yaw),
                yaw)
        t0 = self.station.time
        path = base_path((float(here[0]), float(here[1]), yaw), goal, speed=self.robot.nav_speed,
                         accel=self.robot.nav_accel, turn_speed=self.robot.turn_speed,
                         turn_accel=self.robot.turn_accel, other=here[3:], reverse=forward < 0)
        self.station.follow(path)
        self.station.wait(SETTLE)
        if self.base_belief is not None:
            b = self.base_belief
            self.base_belief = np.array([b[0] + forward * math.cos(b[2]),
                                         b[1] + forward * math.sin(b[2]), b[2]])
        return self.station.time - t0

    def set_fingers(self, opening: float) -> float:
        """Command each finger to ``opening`` metres from the centre (0 closes)."""
        q = self.station.commanded()
        q[FINGERS] = opening
        return self._move(q)

    def raise_arm(self) -> float:
        """The arm raised, clear of the tables (the paper's reset pose)."""
        return self._move(raised_arm(self.station.commanded()))

    def grasp(self, part: Part, p_WQ: np.ndarray, *, top: bool) -> float:
        """Open, reach over the table to a pre-grasp, approach ``p_WQ`` (the perceived grasp
        point) and close the fingers on the part. Whether the part is held is for the
        caller to read off the plant."""
        q = self.station.commanded()
        yaw = float(self.believed(q)[2])
        R = top_grasp_rotation(yaw) if top else side_grasp_rotation(yaw)
        back = np.array([0.0, 0.0, APPROACH]) if top else \
            -APPROACH * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        opened = q.copy()
        opened[FINGERS] = min(self.robot.finger_travel, max(part.size[:2]) / 2 + 0.015)
        high = self.solve(opened, p_WQ + back + np.array([0, 0, CLEARANCE]), R)
        pre = self.solve(high, p_WQ + back, R) if high is not None else None
        at = self.solve(pre, p_WQ, R) if pre is not None else None
        if high is None or pre is None or at is None:
            raise SkillError(f"no arm pose reaches {part.name} from here")
        t = self._move(opened) + self._move(high) + self._move(pre) + self._move(at)
        closed = at.copy()
        closed[FINGERS] = 0.0
        return t + self._move(closed)

    def lift(self, height: float) -> float:
        """Raise the grasp point by ``height`` keeping the gripper's orientation."""
        X_WG = self.gripper_pose()
        return self.move_to(X_WG.multiply(P_GQ) + np.array([0.0, 0.0, height]),
                            X_WG.rotation(), squeeze=True, angle=0.1)

    def move_to(self, p_WQ: np.ndarray, R_WG: RotationMatrix, *, squeeze: bool,
                angle: float = 0.05) -> float:
        """Move the grasp point to ``p_WQ`` with the gripper at ``R_WG``; ``squeeze`` keeps
        the fingers commanded shut (holding a part), otherwise they stay as they are."""
        q = self.station.commanded()
        target = self.solve(q, p_WQ, R_WG, angle=angle)
        if target is None:
            raise SkillError("no arm pose reaches there from here")
        if squeeze:
            target[FINGERS] = 0.0  # keep squeezing: the fingers' force limit holds the part
        else:
            target[FINGERS] = self.station.commander.hold[FINGERS]
        return self._move(target)
