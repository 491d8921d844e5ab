"""The robot's skills on the station: driving, the gripper, reaching, grasping, lifting.

Each skill moves the simulated robot with its real motion (trajectories at the Fetch's speed
and acceleration limits, tracked by the joint PD in the plant) and returns the simulated
seconds it took. They are the building blocks of the executors of the domain's actions; what
an action achieved is read off the plant, not assumed.
"""

from __future__ import annotations

import math

import numpy as np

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

    def __init__(self, station: Station) -> None:
        self.station = station
        self.robot = station.scenario.robot
        self.ik = ArmIK(self.robot)

    def _move(self, *waypoints: np.ndarray) -> float:
        t0 = self.station.time
        path = joint_trajectory([self.station.robot_positions(), *waypoints],
                                joint_speed=self.robot.arm_joint_speed,
                                torso_speed=self.robot.torso_speed,
                                base_speed=self.robot.nav_speed)
        self.station.follow(path)
        self.station.wait(SETTLE)
        return self.station.time - t0

    def drive_to(self, name: str, *, detour: float = 1.0) -> float:
        """Drive the base to the station of location ``name``; ``detour`` > 1 stretches the
        drive as a longer route would (a waypoint off the straight line)."""
        goal = self.station.scenario.station(name)
        q = self.station.robot_positions()
        t0 = self.station.time
        start = (float(q[0]), float(q[1]), float(q[2]))
        legs = [(goal.x, goal.y, goal.yaw)]
        if detour > 1.0:
            mx, my = (start[0] + goal.x) / 2, (start[1] + goal.y) / 2
            # Bow the route towards the arena's edge, along the tables.
            norm = math.hypot(mx, my) or 1.0
            bow = (detour - 1.0) * math.hypot(goal.x - start[0], goal.y - start[1]) / 2
            legs.insert(0, (mx + bow * mx / norm, my + bow * my / norm, start[2]))
        for leg in legs:
            here = self.station.robot_positions()
            path = base_path((float(here[0]), float(here[1]), float(here[2])), leg,
                             speed=self.robot.nav_speed, accel=self.robot.nav_accel,
                             turn_speed=self.robot.turn_speed,
                             turn_accel=self.robot.turn_accel, other=here[3:])
            self.station.follow(path)
        self.station.wait(SETTLE)
        return self.station.time - t0

    def set_fingers(self, opening: float) -> float:
        """Command each finger to ``opening`` metres from the centre (0 closes)."""
        q = self.station.robot_positions()
        q[FINGERS] = opening
        return self._move(q)

    def raise_arm(self) -> float:
        """The arm raised, clear of the tables (the paper's reset pose)."""
        return self._move(raised_arm(self.station.robot_positions()))

    def grasp(self, part: Part, p_WQ: np.ndarray, *, top: bool) -> float:
        """Open, reach over the table to a pre-grasp, approach ``p_WQ`` (the perceived grasp
        point) and close the fingers on the part. Whether the part is held is for the
        caller to read off the plant."""
        q = self.station.robot_positions()
        yaw = float(q[2])
        R = top_grasp_rotation(yaw) if top else side_grasp_rotation(yaw)
        back = np.array([0.0, 0.0, APPROACH]) if top else \
            -APPROACH * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        opened = q.copy()
        opened[FINGERS] = min(self.robot.finger_travel, max(part.size[:2]) / 2 + 0.015)
        high = self.ik.solve(opened, p_WQ + back + np.array([0, 0, CLEARANCE]), R)
        pre = self.ik.solve(high, p_WQ + back, R) if high is not None else None
        at = self.ik.solve(pre, p_WQ, R) if pre is not None else None
        if high is None or pre is None or at is None:
            raise SkillError(f"no arm pose reaches {part.name} from here")
        t = self._move(opened) + self._move(high) + self._move(pre) + self._move(at)
        closed = at.copy()
        closed[FINGERS] = 0.0
        return t + self._move(closed)

    def lift(self, height: float) -> float:
        """Raise the grasp point by ``height`` keeping the gripper's orientation."""
        q = self.station.robot_positions()
        ctx = self.ik.plant.CreateDefaultContext()
        self.ik.plant.SetPositions(ctx, q)
        X_WG = self.ik.plant.GetFrameByName("gripper").CalcPoseInWorld(ctx)
        target = X_WG.multiply(P_GQ) + np.array([0.0, 0.0, height])
        up = self.ik.solve(q, target, X_WG.rotation(), angle=0.1)
        if up is None:
            raise SkillError("no arm pose lifts from here")
        up[FINGERS] = 0.0  # keep squeezing: the fingers' force limit holds the part
        return self._move(up)
