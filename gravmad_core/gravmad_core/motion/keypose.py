"""From a keypose to a checked joint trajectory: validation, planning, the final safety check.

The executor node's logic without ROS. Poses are of the grasp-target link in the robot base
frame: position m, orientation xyzw quaternion; joints rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.motion.collision import CollisionChecker, Obstacle
from gravmad_core.motion.panda import FINGER_MAX, LimitViolation, check_limits
from gravmad_core.motion.planner import MotionPlanner, PlannerConfig, PlanningError
from gravmad_core.motion.trajectory import JointTrajectory, time_parameterize

# A policy's quaternion is normalised when its norm is this close to 1; farther is refused.
QUATERNION_NORM_TOLERANCE = 0.05
# A keypose is reached when every joint is within GOAL_TOLERANCE_RAD of the trajectory's end
# within ARRIVAL_TIMEOUT_S after it (the executor node's defaults; in-process evaluation too).
# 0.05 rad is franka_ros' goal tolerance for its joint trajectory controller: a hand pulling a
# drawer a few mm off its rail, or pressing a held item on a drawer's floor, stops 0.03-0.05 rad
# short, and a 0.02 rad check called that unreached (put_item_in_drawer, close_drawer).
GOAL_TOLERANCE_RAD = 0.05
ARRIVAL_TIMEOUT_S = 3.0
# An open, empty hand that touches something (what it just released) first backs out this far
# along its approach axis: a planned move from between the fingers drags the object along
# (condition_block: the next pre-grasp swept the tower just built off the table).
DEPART_M = 0.05
DEPART_MIN_WIDTH = 0.9 * FINGER_MAX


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
             obstacles: list[Obstacle], seed: int, dt: float = 0.05, held: Sequence[Obstacle] = (),
             touched: Sequence[Obstacle] = ()) -> JointTrajectory:
        """Trajectory (dt samples) from the measured ``q_now`` (7,) rad; PlanningError when
        there is none, LimitViolation if the result would leave the Panda's limits. ``held``:
        the primitives of an object in the hand, when known: checked as moving with it, but
        against what it stands on now. ``touched``: obstacles the arm touches now, left out of
        ``obstacles``; an open, empty hand first backs out DEPART_M along its approach axis
        and plans on around them too (when that backing out is possible)."""
        self._set_scene(q_now, finger_width, obstacles, held)
        if target.motion == "linear":
            path = self.planner.plan_linear(q_now, target.position, target.orientation)
        else:
            departs = bool(touched) and not held and finger_width >= DEPART_MIN_WIDTH
            path = self._depart_then_plan(q_now, target, obstacles, touched, seed) if departs else None
            if path is None:
                path = self.planner.plan_pose(q_now, target.position, target.orientation, seed=seed)
        trajectory = time_parameterize(path, dt=dt, velocity_scale=self.velocity_scale)
        check_trajectory(trajectory)
        return trajectory

    def follow_path(self, q_now: np.ndarray, finger_width: float, path: np.ndarray, obstacles: list[Obstacle],
                    dt: float = 0.05, held: Sequence[Obstacle] = ()) -> JointTrajectory:
        """The trajectory (dt samples) along a joint path (M, 7) rad that a method made itself,
        from the measured ``q_now``: PlanningError where the path does not start at the arm
        (within GOAL_TOLERANCE_RAD) or collides with ``obstacles`` (checked every resolution_rad
        along it, ``held`` moving with the hand), LimitViolation outside the Panda's limits."""
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != len(q_now) or len(path) < 2 or not np.isfinite(path).all():
            raise PlanningError(f"a joint path needs finite (M >= 2, {len(q_now)}) values, got shape {path.shape}")
        if float(np.max(np.abs(path[0] - q_now))) > GOAL_TOLERANCE_RAD:
            raise PlanningError(f"the path starts {float(np.max(np.abs(path[0] - q_now))):.3f} rad from the arm")
        self._set_scene(q_now, finger_width, obstacles, held)
        path = np.concatenate([np.asarray(q_now, dtype=float)[None], path[1:]])
        self.planner.check_path(path)
        trajectory = time_parameterize(path, dt=dt, velocity_scale=self.velocity_scale)
        check_trajectory(trajectory)
        return trajectory

    def _set_scene(self, q_now: np.ndarray, finger_width: float, obstacles: list[Obstacle],
                   held: Sequence[Obstacle]) -> None:
        self.checker.set_obstacles(obstacles)
        self.checker.set_gripper(finger_width)
        if held:
            self.checker.attach(held, q_now, lifted_off=True)
        else:
            self.checker.detach()

    def _depart_then_plan(self, q_now: np.ndarray, target: KeyposeTarget, obstacles: list[Obstacle],
                          touched: Sequence[Obstacle], seed: int) -> np.ndarray | None:
        """A straight move DEPART_M back along the hand's approach axis, then a plan around every
        obstacle; None (and the scene as it was) where either fails or the target is that close."""
        p0, quat0 = self.checker.fk(q_now)
        if float(np.linalg.norm(target.position - p0)) < DEPART_M:
            return None
        back = p0 - DEPART_M * Rotation.from_quat(quat0).apply([0.0, 0.0, 1.0])
        try:
            out = self.planner.plan_linear(q_now, back, quat0)
            self.checker.set_obstacles([*obstacles, *touched])
            on = self.planner.plan_pose(out[-1], target.position, target.orientation, seed=seed)
        except PlanningError:
            self.checker.set_obstacles(obstacles)
            return None
        return np.concatenate([out, on[1:]])

    def close(self) -> None:
        self.checker.close()


__all__ = ["ARRIVAL_TIMEOUT_S", "DEPART_M", "GOAL_TOLERANCE_RAD", "KeyposePlanner", "KeyposeTarget", "LimitViolation", "OutsideWorkspace", "PlanningError", "TargetRefused",
           "check_target", "check_trajectory"]
