"""Arm motion: inverse kinematics with Drake's ``InverseKinematics`` and joint trajectories
at the robot's speed limits.

IK runs on a plant of the robot alone (its joints in ROBOT_JOINTS order), with the base and
the fingers held where they are, and restarts from a fixed sequence of seeds so that the same
request always gives the same answer.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from pydrake.all import (
    InverseKinematics,
    MultibodyPlant,
    Parser,
    PiecewisePolynomial,
    RotationMatrix,
    Solve,
)

from selfassess.drake_arena import models
from selfassess.drake_arena.scenario import Robot

# The grasp point in the gripper's frame: between the finger pads, half-way along them.
P_GQ = np.array([0.04 + models.FINGER[0] / 2, 0.0, 0.0])
HELD = ("base_x", "base_y", "base_yaw", "left_finger", "right_finger")
SEEDS = 8


class ArmIK:
    """Solves for arm and torso joints that put the grasp point at a pose."""

    def __init__(self, robot: Robot) -> None:
        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModelsFromString(models.robot_sdf(robot), "sdf")
        self.plant.Finalize()
        from selfassess.drake_arena.station import ROBOT_JOINTS

        self.joints = ROBOT_JOINTS
        self._index = [self.plant.GetJointByName(n).position_start() for n in ROBOT_JOINTS]
        self._gripper = self.plant.GetFrameByName("gripper")

    def solve(self, q_now: np.ndarray, p_WQ: np.ndarray, R_WG: RotationMatrix, *,
              tolerance: float = 0.003, angle: float = 0.05) -> np.ndarray | None:
        """Joint positions (ROBOT_JOINTS order) that put the grasp point at ``p_WQ`` with the
        gripper at ``R_WG``, the base and fingers unchanged, closest to ``q_now``; None when
        no seed converges."""
        q0 = np.zeros(self.plant.num_positions())
        q0[self._index] = q_now
        # Commands interpolated to a limit can overshoot it by rounding (-1e-17 for a
        # closed finger); held joints must lie inside their limits or nothing is feasible.
        q0 = np.clip(q0, self.plant.GetPositionLowerLimits(), self.plant.GetPositionUpperLimits())
        ik = InverseKinematics(self.plant)
        q = ik.q()
        prog = ik.get_mutable_prog()
        ik.AddPositionConstraint(self._gripper, P_GQ, self.plant.world_frame(),
                                 p_WQ - tolerance, p_WQ + tolerance)
        ik.AddOrientationConstraint(self._gripper, RotationMatrix(), self.plant.world_frame(),
                                    R_WG, angle)
        for name in HELD:
            i = self.plant.GetJointByName(name).position_start()
            prog.AddBoundingBoxConstraint(q0[i], q0[i], q[i])
        # One elbow branch, the one the raised arm starts in: switching branches between
        # two waypoints would swing the gripper through whatever lies between them.
        elbow = self.plant.GetJointByName("elbow_flex").position_start()
        prog.AddBoundingBoxConstraint(self.plant.GetJointByName("elbow_flex")
                                      .position_lower_limits()[0], 0.0, q[elbow])
        prog.AddQuadraticErrorCost(np.eye(len(q0)), q0, q)
        rng = np.random.default_rng(0)  # fixed seeds: the same request, the same answer
        for attempt in range(SEEDS):
            guess = q0.copy()
            if attempt:
                for name, (lo, hi) in (("torso_lift", (0.0, 0.3)), ("shoulder_lift", (-1.0, 0.5)),
                                       ("elbow_flex", (-2.0, -0.3)), ("wrist_flex", (-1.5, 1.0))):
                    guess[self.plant.GetJointByName(name).position_start()] = rng.uniform(lo, hi)
            prog.SetInitialGuess(q, guess)
            result = Solve(prog)
            if result.is_success():
                sol = result.GetSolution(q)
                return np.asarray(sol[self._index])
        return None


ARM_ACCEL = 1.5  # rad/s²: what the arm's joints may accelerate, gently for a held part


def joint_trajectory(waypoints: Sequence[np.ndarray], *, joint_speed: float,
                     torso_speed: float, base_speed: float = 0.35) -> PiecewisePolynomial:
    """A smooth joint-space path through ``waypoints`` (ROBOT_JOINTS order), each segment
    as long as its slowest joint needs at the robot's speed and acceleration limits.

    A segment is a cubic at rest at both ends: over a time T it moves d with a peak speed
    of 1.5 d / T and a peak acceleration of 6 d / T², which sets T."""
    times = [0.0]
    for a, b in itertools.pairwise(waypoints):
        d = np.abs(np.asarray(b) - np.asarray(a))
        arm = float(np.max(d[4:10], initial=0.0))
        need = max(1.5 * float(np.max(d[:2], initial=0.0)) / base_speed,
                   1.5 * float(d[3]) / torso_speed,
                   1.5 * arm / joint_speed, math.sqrt(6 * arm / ARM_ACCEL),
                   1.5 * float(np.max(d[10:], initial=0.0)) / 0.05, 0.3)
        times.append(times[-1] + need)
    return PiecewisePolynomial.CubicShapePreserving(times, np.array(waypoints).T, True)


def side_grasp_rotation(yaw: float) -> RotationMatrix:
    """Gripper pointing horizontally along the heading ``yaw``, fingers closing sideways."""
    return RotationMatrix.MakeZRotation(yaw)


def top_grasp_rotation(yaw: float) -> RotationMatrix:
    """Gripper pointing straight down, fingers closing across the heading ``yaw``."""
    return RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeYRotation(math.pi / 2)
