"""Progress tracking over a plan's sub-goals (paper Appendix A.3.2, Planner).

The current sub-goal advances when the end-effector is within the sub-goal's region, the
gripper's openness is the sub-goal's target and (when the caller knows it) whether an object
is held agrees; the plan is done when the last sub-goal has been reached. One sub-goal
advances per update, so two sub-goals at one place are not both consumed by one state.
"""

from __future__ import annotations

import numpy as np

from .context import Plan, SubGoal

REACH_RADIUS = 0.03  # m: the region around a sub-goal counted as reached


class ProgressTracker:
    """Follows a plan through the robot's states (base frame, metres)."""

    def __init__(self, plan: Plan, reach_radius: float = REACH_RADIUS) -> None:
        if not plan.ok:
            raise ValueError(f"a refused plan has nothing to track: {plan.error}")
        if reach_radius <= 0:
            raise ValueError(f"reach_radius must be positive, got {reach_radius}")
        self.subgoals: tuple[SubGoal, ...] = plan.subgoals
        self.reach_radius = reach_radius
        self.index = 0

    @property
    def done(self) -> bool:
        return self.index >= len(self.subgoals)

    @property
    def current(self) -> SubGoal | None:
        """The sub-goal being worked towards; None when the plan is done."""
        return None if self.done else self.subgoals[self.index]

    def reached(self, goal: SubGoal, ee_position: np.ndarray, gripper_open: float, holding: bool | None) -> bool:
        """Whether a state reaches a sub-goal: region, gripper state and, if known, holding."""
        near = float(np.linalg.norm(np.asarray(ee_position, dtype=float) - goal.position)) <= self.reach_radius
        gripper_ok = (gripper_open >= 0.5) == (goal.gripper_at >= 0.5)
        holding_ok = holding is None or holding == goal.holding_after
        return near and gripper_ok and holding_ok

    def update(self, ee_position: np.ndarray, gripper_open: float, holding: bool | None = None) -> SubGoal | None:
        """Feed one state: ee_position (3,) m, gripper_open 1 open .. 0 closed, holding if
        known. Returns the sub-goal now current (None when done)."""
        goal = self.current
        if goal is not None and self.reached(goal, ee_position, gripper_open, holding):
            self.index += 1
        return self.current
