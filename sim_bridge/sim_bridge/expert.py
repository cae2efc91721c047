"""Runs a task's scripted expert: waypoints -> motion planner -> trajectories in the world.

The planner (gravmad_core.motion) is the same code the executor node uses.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import cached_property

import numpy as np
import pybullet as p

from gravmad_core.motion import (CollisionChecker, LimitViolation, MotionPlanner, PlannerConfig, PlanningError,
                                 time_parameterize)
from gravmad_core.motion.keypose import KeyposePlanner

from .tasks.base import Task, Waypoint

# Control periods the arm holds still while the fingers move (they close within one,
# and the next move starts slowly);
# short, so that the keypose heuristic sees one stop per waypoint, as in RLBench demos.
GRIPPER_TICKS = 1


class ExpertFailed(RuntimeError):
    """The expert could not reach a waypoint (planning failed, or the world refused the motion)."""


class ExpertRunner:
    """Owns the planning client; runs one task's expert per call."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config
        self.checker = CollisionChecker()
        self.planner = MotionPlanner(self.checker, config)

    @cached_property
    def keypose_planner(self) -> KeyposePlanner:
        """The executor node's planner, for keyposes that are not the expert's (policy roll-outs)."""
        return KeyposePlanner(self.config)

    def close(self) -> None:
        self.checker.close()
        if "keypose_planner" in self.__dict__:
            self.__dict__.pop("keypose_planner").close()

    def run(self, task: Task, on_tick: Callable[[], None] = lambda: None) -> None:
        """Execute the task's expert; `on_tick` is called after each control period."""
        self.run_waypoints(task, task.expert(), on_tick)

    def run_waypoints(self, task: Task, waypoints: Iterable[Waypoint],
                      on_tick: Callable[[], None] = lambda: None) -> None:
        """Execute waypoints in the task's world (ExpertFailed when one is unreachable)."""
        world = task.world
        held: str | None = None
        for k, waypoint in enumerate(waypoints):
            self._prepare_checker(task, held)
            q = world.robot.state().joint_positions
            allowed = self._allowed(task, waypoint)
            try:
                if waypoint.motion == "linear":
                    path = self.planner.plan_linear(q, waypoint.position, waypoint.orientation, allowed=allowed)
                else:
                    path = self.planner.plan_pose(
                        q, waypoint.position, waypoint.orientation, seed=task.seed * 100 + k + 1, allowed=allowed
                    )
            except PlanningError as e:
                raise ExpertFailed(f"{task.name} waypoint {k} ({waypoint.motion}): {e}") from e
            want_open = waypoint.gripper == "open"
            actuate = want_open != bool(world.robot.state().gripper_open)
            # Actuating right on arrival makes arrival and gripper change one keypose.
            try:
                world.follow(time_parameterize(path), on_tick, settle_ticks=0 if actuate else 1)
            except LimitViolation as e:
                raise ExpertFailed(f"{task.name} waypoint {k}: refused by the arm: {e}") from e
            if actuate:
                world.robot.command_gripper(want_open)
                for _ in range(GRIPPER_TICKS):
                    world.tick()
                    on_tick()
                held = None if want_open else self.grasped(task)

    def _prepare_checker(self, task: Task, held: str | None) -> None:
        world = task.world
        state = world.robot.state()
        obstacles = world.obstacles()
        self.checker.set_obstacles([o for o in obstacles if world.owner(o.name) != held])
        self.checker.set_gripper(float(np.mean(state.finger_positions)))
        self.checker.detach()
        # Every primitive of the held body (a cup is several) moves with the hand.
        parts = [o for o in obstacles if world.owner(o.name) == held]
        if parts:
            self.checker.attach(parts, state.joint_positions)

    @staticmethod
    def _allowed(task: Task, waypoint: Waypoint) -> tuple[str, ...]:
        owner = task.world.owner
        return tuple(sorted(
            o.name for o in task.world.obstacles()
            if any(owner(o.name) == a or owner(o.name).startswith(a + "/") for a in waypoint.allowed)
        ))

    @staticmethod
    def grasped(task: Task) -> str | None:
        """The free body touched by both fingers, if any (articulated links stay in place)."""
        world = task.world
        robot = world.robot.body_id
        touching = []
        for link in (9, 10):
            touching.append({
                c[2] for c in p.getContactPoints(bodyA=robot, linkIndexA=link, physicsClientId=world.client)
                if c[2] != robot and c[4] == -1 and p.getNumJoints(c[2], physicsClientId=world.client) == 0
            })
        both = touching[0] & touching[1]
        return world.names[min(both)] if both else None
