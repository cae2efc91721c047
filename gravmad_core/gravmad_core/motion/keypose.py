"""From a keypose to a checked joint trajectory: validation, planning, the final safety check.

The executor node's logic without ROS. Poses are of the grasp-target link in the robot base
frame: position m, orientation xyzw quaternion; joints rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.motion.collision import CollisionChecker, Obstacle
from gravmad_core.motion.panda import LimitViolation, check_limits
from gravmad_core.motion.planner import MotionPlanner, PlannerConfig, PlanningError
from gravmad_core.motion.trajectory import JointTrajectory, time_parameterize

# A policy's quaternion is normalised when its norm is this close to 1; farther is refused.
QUATERNION_NORM_TOLERANCE = 0.05
# A keypose is reached when every joint is within GOAL_TOLERANCE_RAD of the trajectory's end
# within ARRIVAL_TIMEOUT_S after it (the executor node's defaults; in-process evaluation too).
GOAL_TOLERANCE_RAD = 0.02
ARRIVAL_TIMEOUT_S = 3.0


class TargetRefused(ValueError):
    """The keypose is not acceptable (non-finite, outside the workspace, ...); the arm stays."""


class OutsideWorkspace(TargetRefused):
    """The keypose lies outside the workspace bounds: a limit, like the joints' (executor counts)."""


@dataclass(frozen=True)
class KeyposeTarget:
    """A validated keypose: position (3,) m, unit orientation (4,) xyzw, gripper 0 closed..1 open."""

    position: np.ndarray
    orientation: np.ndarray
    gripper_open: float
    motion: Literal["plan", "linear"] = "plan"
    ignore_collisions: bool = False


def check_target(position: np.ndarray, orientation: np.ndarray, gripper_open: float,
                 motion: str = "plan", ignore_collisions: bool = False,
                 workspace: WorkspaceBounds = WORKSPACE) -> KeyposeTarget:
    """The keypose as a KeyposeTarget, or TargetRefused with the reason."""
    pos = np.asarray(position, dtype=float).reshape(-1)
    quat = np.asarray(orientation, dtype=float).reshape(-1)
    if pos.shape != (3,) or quat.shape != (4,):
        raise TargetRefused(f"a keypose needs 3 position and 4 quaternion values, got {pos.size} and {quat.size}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat)) and np.isfinite(gripper_open)):
        raise TargetRefused(
            f"non-finite keypose: position {pos.tolist()}, orientation {quat.tolist()}, gripper {gripper_open}")
    if not bool(workspace.contains(pos)):
        raise OutsideWorkspace(
            f"position {np.round(pos, 4).tolist()} m is outside the workspace "
            f"{list(workspace.lower)} .. {list(workspace.upper)} m (base frame)")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise TargetRefused(f"orientation {quat.tolist()} is not a unit quaternion (norm {norm:.4f})")
    if not 0.0 <= gripper_open <= 1.0:
        raise TargetRefused(f"gripper openness {gripper_open} outside 0..1")
    if motion not in ("plan", "linear"):
        raise TargetRefused(f"unknown motion {motion!r}; expected 'plan' or 'linear'")
    return KeyposeTarget(pos, quat / norm, float(gripper_open), motion, bool(ignore_collisions))  # type: ignore[arg-type]


def check_trajectory(trajectory: JointTrajectory) -> None:
    """Refuse a trajectory outside the Panda's joint or velocity limits (LimitViolation) or with a
    non-finite value or a wrong shape (TargetRefused): the last check before the arm moves."""
    try:
        check_limits(trajectory.times, trajectory.positions)
    except LimitViolation:
        raise
    except ValueError as e:
        raise TargetRefused(str(e)) from None


class KeyposePlanner:
    """Plans a collision-free, time-parameterised move to a KeyposeTarget (not thread-safe)."""

    def __init__(self, config: PlannerConfig | None = None, margin: float = 0.005,
                 velocity_scale: float = 1.0) -> None:
        self.checker = CollisionChecker(margin)
        self.planner = MotionPlanner(self.checker, config)
        self.velocity_scale = velocity_scale

    def plan(self, q_now: np.ndarray, finger_width: float, target: KeyposeTarget,
             obstacles: list[Obstacle], seed: int, dt: float = 0.05, held: Sequence[Obstacle] = ()) -> JointTrajectory:
        """Trajectory (dt samples) from the measured ``q_now`` (7,) rad; PlanningError when
        there is none, LimitViolation if the result would leave the Panda's limits. ``held``:
        the primitives of an object in the hand, when known: checked as moving with it, but
        against what it stands on now."""
        self.checker.set_obstacles(obstacles)
        self.checker.set_gripper(finger_width)
        if held:
            self.checker.attach(held, q_now, lifted_off=True)
        else:
            self.checker.detach()
        if target.motion == "linear":
            path = self.planner.plan_linear(q_now, target.position, target.orientation)
        else:
            path = self.planner.plan_pose(q_now, target.position, target.orientation, seed=seed)
        trajectory = time_parameterize(path, dt=dt, velocity_scale=self.velocity_scale)
        check_trajectory(trajectory)
        return trajectory

    def close(self) -> None:
        self.checker.close()


__all__ = ["ARRIVAL_TIMEOUT_S", "GOAL_TOLERANCE_RAD", "KeyposePlanner", "KeyposeTarget", "LimitViolation", "OutsideWorkspace", "PlanningError", "TargetRefused",
           "check_target", "check_trajectory"]
