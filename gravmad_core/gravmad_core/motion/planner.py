"""Deterministic joint-space and Cartesian motion planning for the Panda arm (OMPL RRTConnect).

Joint values in radians (7 arm joints), positions in metres, orientations as xyzw quaternions,
all in the robot base frame (= world frame).
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
from scipy.spatial.transform import Rotation, Slerp

from gravmad_core.motion.collision import CollisionChecker
from gravmad_core.motion.panda import ARM_DOF, JOINT_LOWER, JOINT_UPPER

START_LIMIT_TOLERANCE = 0.02  # rad
LINEAR_SPLITS = 3  # times a plan_linear step over the joint-jump limit may be halved

# OMPL draws every new RNG's seed from one process-wide generator: plans must not interleave.
_OMPL_LOCK = threading.Lock()


class PlanningError(Exception):
    """No valid motion was found; the message says which check failed."""


@dataclass
class PlannerConfig:
    """Planner settings.

    max_time_s: cap on one RRTConnect search, s; the search normally ends at its first exact
        solution, so results do not depend on CPU speed unless this cap is hit.
    resolution_rad: largest joint-space step (L2 norm, rad) between collision-checked states.
    simplify: shortcut the RRTConnect path (iteration-bounded, deterministic).
    interpolate_step_rad: largest spacing (L2, rad) of returned waypoints; 0 returns only the
        path's vertices. Waypoints always lie on the straight segments that were checked.
    linear_step_m / linear_step_rad: Cartesian step of plan_linear, m / rad of EE rotation.
    linear_max_jump_rad: largest joint change allowed between consecutive plan_linear steps.
    ik_seeds: IK seeds tried by plan_pose.
    floor / floor_lift_m / floor_lift_step_m: a plan_pose goal whose only obstacle in the way is
        the obstacle named ``floor`` (the table), or whose only collision is the held object's
        (set down onto or into something), is raised in steps of floor_lift_step_m, up to
        floor_lift_m, to the first height that clears it, as the table stops a Panda pressed
        into it; 0 turns this off. A policy's grasp keypose 1 cm too low then grasps at the
        table's height instead of ending the episode, and a cup placed 2 mm too deep into a
        holder's well is released from just above it.
    """

    max_time_s: float = 5.0
    resolution_rad: float = 0.01
    simplify: bool = True
    interpolate_step_rad: float = 0.05
    linear_step_m: float = 0.005
    linear_step_rad: float = 0.02
    linear_max_jump_rad: float = 0.2
    ik_seeds: int = 8
    floor: str = "table"
    floor_lift_m: float = 0.02
    floor_lift_step_m: float = 0.0025

    def __post_init__(self) -> None:
        positive = ("max_time_s", "resolution_rad", "linear_step_m", "linear_step_rad",
                    "linear_max_jump_rad", "ik_seeds", "floor_lift_step_m")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("interpolate_step_rad", "floor_lift_m"):
            if not 0 <= getattr(self, name) < math.inf:
                raise ValueError(f"PlannerConfig.{name} must be finite and >= 0, got {getattr(self, name)}")


class MotionPlanner:
    """Plans collision-free arm motions with a CollisionChecker (its obstacles, gripper opening
    and held object as currently set). Not thread-safe with respect to the checker."""

    def __init__(self, checker: CollisionChecker, config: PlannerConfig | None = None) -> None:
        self.checker = checker
        self.config = config if config is not None else PlannerConfig()

    def plan_joints(
        self, q_start: np.ndarray, q_goal: np.ndarray, seed: int, allowed: Collection[str] = ()
    ) -> np.ndarray:
        """Collision-free path (N, 7) rad from ``q_start`` to ``q_goal``, both included.

        Bit-identical for the same inputs, obstacles and ``seed`` (an int >= 0), whatever was
        planned before in this process. Returns the straight joint-space line when it is valid.
        """
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        q_start = self._check_config(self._clip_measured(q_start), "start", allowed)
        q_goal = self._check_config(q_goal, "goal", allowed)
        if self._segment_valid(q_start, q_goal, allowed):
            return self._densify(np.array([q_start, q_goal]))
        return self._densify(self._rrt_connect(q_start, q_goal, seed, allowed))

    def check_path(self, path: np.ndarray, allowed: Collection[str] = ()) -> None:
        """PlanningError naming where the piecewise-linear joint path (N, 7) rad first collides
        (checked every resolution_rad; its start as measured, pulled back within a joint limit as
        a plan's start is). A keypose may be a contact (a block set on the table, a cup in its
        holder): on the last segment, what the goal configuration itself touches is allowed, as
        the expert's waypoints allow their contacts; on the first, what the start touches, so
        that the path leaves the contact the last keypose made."""
        q = self._clip_measured(path[0])
        start_contacts, goal_contacts = self.checker.touching(q), self.checker.touching(path[-1])
        q = self._check_config(q, "start", {*allowed, *start_contacts})
        for k, qb in enumerate(path[1:], 1):
            n = max(1, math.ceil(float(np.linalg.norm(qb - q)) / self.config.resolution_rad))
            here = {*allowed, *(start_contacts if k == 1 else ()), *(goal_contacts if k == len(path) - 1 else ())}
            for i in range(1, n + 1):
                reason = self.checker.why_invalid(q + (qb - q) * (i / n), here)
                if reason is not None:
                    raise PlanningError(f"the path collides between its configurations {k - 1} and {k}: {reason}")
            q = qb

    def plan_pose(
        self,
        q_start: np.ndarray,
        pos: np.ndarray,
        quat: np.ndarray,
        seed: int,
        allowed: Collection[str] = (),
    ) -> np.ndarray:
        """Path (N, 7) rad from ``q_start`` to a configuration placing the EE at ``pos`` (m) with
        ``quat`` (xyzw). IK goals nearest to ``q_start`` are tried first."""
        q_start = self._check_config(self._clip_measured(q_start), "start", allowed)
        rng = np.random.default_rng(seed)
        goals = self._ik_goals(pos, quat, rng, q_start, allowed)
        if not goals and (self._floor_in_the_way(pos, quat, rng, q_start, allowed)
                          or self._held_in_the_way(pos, quat, rng, q_start, allowed)):
            step = self.config.floor_lift_step_m
            for k in range(1, int(self.config.floor_lift_m / step + 1e-9) + 1):  # never above floor_lift_m
                goals = self._ik_goals(np.asarray(pos, dtype=float) + [0.0, 0.0, k * step], quat, rng, q_start, allowed)
                if goals:
                    break
        if not goals:
            raise PlanningError(
                f"no collision-free IK solution for pos={np.round(pos, 4).tolist()} "
                f"quat={np.round(quat, 4).tolist()} from {5 * self.config.ik_seeds} seeds"
            )
        failures = []
        for goal in goals:
            try:
                return self.plan_joints(q_start, goal, seed, allowed)
            except PlanningError as e:
                failures.append(str(e))
        raise PlanningError(f"none of {len(goals)} IK goals reachable: " + "; ".join(failures))

    def plan_linear(
        self, q_start: np.ndarray, pos: np.ndarray, quat: np.ndarray, allowed: Collection[str] = ()
    ) -> np.ndarray:
        """Straight-line EE move from FK(``q_start``) to ``pos`` (m) / ``quat`` (xyzw): position
        interpolated, orientation slerped, one IK solve per step seeded by the previous one.
        Returns (N, 7) rad including ``q_start``; PlanningError if a step has no continuous,
        collision-free solution."""
        cfg = self.config
        q_start = self._check_config(self._clip_measured(q_start), "start", allowed)
        pos = np.asarray(pos, dtype=float)
        p0, quat0 = self.checker.fk(q_start)
        rotations = Rotation.from_quat(np.array([quat0, quat], dtype=float))
        angle = float((rotations[1] * rotations[0].inv()).magnitude())
        n = max(
            1,
            math.ceil(float(np.linalg.norm(pos - p0)) / cfg.linear_step_m),
            math.ceil(angle / cfg.linear_step_rad),
        )
        slerp = Slerp([0.0, 1.0], rotations)

        def pose_at(f: float) -> tuple[np.ndarray, np.ndarray]:
            return p0 + f * (pos - p0), slerp(f).as_quat()

        path = [q_start]
        for k in range(1, n + 1):
            step = f"linear move step {k}/{n} at pos={np.round(pose_at(k / n)[0], 4).tolist()}"
            path += self._linear_step(path[-1], (k - 1) / n, k / n, pose_at, allowed, step, LINEAR_SPLITS)
        return np.array(path)

    # ----------------------------------------------------------------- internals
    def _ik_goals(self, pos: np.ndarray, quat: np.ndarray, rng: np.random.Generator, q_start: np.ndarray,
                  allowed: Collection[str]) -> list[np.ndarray]:
        # Most poses solve from a few seeds; hard ones get a second, larger round.
        for n_seeds in (self.config.ik_seeds, 4 * self.config.ik_seeds):
            goals = self.checker.ik(pos, quat, rng, n_seeds, q_hint=q_start, allowed=allowed)
            if goals:
                return goals
        return []

    def _floor_in_the_way(self, pos: np.ndarray, quat: np.ndarray, rng: np.random.Generator,
                          q_start: np.ndarray, allowed: Collection[str]) -> bool:
        """Whether the pose solves once the floor is allowed (and the floor was not already)."""
        floor = self.config.floor
        if self.config.floor_lift_m == 0 or floor in allowed or floor not in self.checker.obstacle_names:
            return False
        return bool(self._ik_goals(pos, quat, rng, q_start, (*allowed, floor)))

    def _held_in_the_way(self, pos: np.ndarray, quat: np.ndarray, rng: np.random.Generator,
                         q_start: np.ndarray, allowed: Collection[str]) -> bool:
        """Whether the pose solves for the arm alone: only the held object, set down onto or into
        something, is in the way."""
        if self.config.floor_lift_m == 0 or not self.checker.holding:
            return False
        with self.checker.held_set_aside():
            return bool(self._ik_goals(pos, quat, rng, q_start, allowed))

    def _linear_step(
        self,
        q: np.ndarray,
        f0: float,
        f1: float,
        pose_at: Callable[[float], tuple[np.ndarray, np.ndarray]],
        allowed: Collection[str],
        step: str,
        splits: int,
    ) -> list[np.ndarray]:
        """Joint configurations from ``q`` (at path fraction f0) to path fraction f1: one IK solve
        seeded by ``q``; a step whose joint jump exceeds the limit is halved (up to ``splits``
        times), since near a singularity a short Cartesian step can need a large but continuous
        joint motion, while a flip to another IK branch stays a jump however short the step."""
        cfg = self.config
        p_f, quat_f = pose_at(f1)
        solutions = self.checker.ik(p_f, quat_f, None, n_seeds=1, q_hint=q, allowed=allowed)
        if not solutions:
            raise PlanningError(f"{step}: no collision-free IK solution near the previous step")
        q_next = solutions[0]
        jump = float(np.max(np.abs(q_next - q)))
        if jump > cfg.linear_max_jump_rad:
            if splits == 0:
                raise PlanningError(f"{step}: joint jump {jump:.3f} rad > {cfg.linear_max_jump_rad} rad")
            mid = 0.5 * (f0 + f1)
            first = self._linear_step(q, f0, mid, pose_at, allowed, step, splits - 1)
            return first + self._linear_step(first[-1], mid, f1, pose_at, allowed, step, splits - 1)
        if not self._segment_valid(q, q_next, allowed):
            raise PlanningError(f"{step}: the joint motion from the previous step collides")
        return [q_next]

    @staticmethod
    def _clip_measured(q: np.ndarray) -> np.ndarray:
        """A measured start state may overshoot a joint limit slightly under position
        control: pull it back when within START_LIMIT_TOLERANCE (farther stays invalid)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (ARM_DOF,):
            return q
        excess = np.maximum(JOINT_LOWER - q, q - JOINT_UPPER)
        return np.clip(q, JOINT_LOWER, JOINT_UPPER) if np.all(excess <= START_LIMIT_TOLERANCE) else q

    def _check_config(self, q: np.ndarray, label: str, allowed: Collection[str]) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (ARM_DOF,):
            raise PlanningError(
                f"{label} configuration must have shape ({ARM_DOF},), got {q.shape}"
            )
        reason = self.checker.why_invalid(q, allowed)
        if reason is not None:
            raise PlanningError(f"{label} configuration is invalid: {reason}")
        return q

    def _segment_valid(self, qa: np.ndarray, qb: np.ndarray, allowed: Collection[str]) -> bool:
        """The straight joint-space segment qa -> qb (qa assumed valid) checked every
        resolution_rad."""
        n = math.ceil(float(np.linalg.norm(qb - qa)) / self.config.resolution_rad)
        return all(
            self.checker.is_valid(qa + (qb - qa) * (i / n), allowed) for i in range(1, n + 1)
        )

    def _densify(self, vertices: np.ndarray) -> np.ndarray:
        step = self.config.interpolate_step_rad
        if step == 0.0:
            return vertices
        out = [vertices[:1]]
        for qa, qb in zip(vertices[:-1], vertices[1:]):
            n = max(1, math.ceil(float(np.linalg.norm(qb - qa)) / step))
            # The vertex itself, not qa + (qb - qa), which float rounding can move off it (and off a limit).
            out += [qa + (qb - qa) * (np.arange(1, n) / n)[:, None], qb[None]]
        return np.concatenate(out)

    def _rrt_connect(
        self, q_start: np.ndarray, q_goal: np.ndarray, seed: int, allowed: Collection[str]
    ) -> np.ndarray:
        """RRTConnect vertices (N, 7) rad, simplified if configured."""
        cfg = self.config
        checker = self.checker

        def is_valid(state: ob.State) -> bool:
            return checker.is_valid(np.array([state[i] for i in range(ARM_DOF)]), allowed)

        with _OMPL_LOCK, _ompl_log_level(ou.LOG_WARN):
            # setSeed re-seeds OMPL's global seed generator even after RNGs exist (it logs an
            # error saying so), and every OMPL object created below draws its RNG seed from it:
            # the planner's sampler and the path simplifier then repeat exactly for a seed.
            with _ompl_log_level(ou.LOG_NONE):
                ou.RNG.setSeed(seed % 0xFFFFFFFF + 1)
            space = ob.RealVectorStateSpace(ARM_DOF)
            bounds = ob.RealVectorBounds(ARM_DOF)
            for i in range(ARM_DOF):
                bounds.setLow(i, float(JOINT_LOWER[i]))
                bounds.setHigh(i, float(JOINT_UPPER[i]))
            space.setBounds(bounds)
            setup = og.SimpleSetup(space)
            setup.setStateValidityChecker(is_valid)
            si = setup.getSpaceInformation()
            si.setStateValidityCheckingResolution(cfg.resolution_rad / space.getMaximumExtent())
            start, goal = space.allocState(), space.allocState()
            for i in range(ARM_DOF):
                start[i], goal[i] = float(q_start[i]), float(q_goal[i])
            setup.setStartAndGoalStates(start, goal)
            setup.setPlanner(og.RRTConnect(si))
            setup.setup()
            ptc = ob.plannerOrTerminationCondition(
                ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()),
                ob.timedPlannerTerminationCondition(cfg.max_time_s),
            )
            setup.solve(ptc)
            if not setup.haveExactSolutionPath():
                raise PlanningError(
                    f"RRTConnect found no path within {cfg.max_time_s} s "
                    f"(start {np.round(q_start, 3).tolist()}, goal {np.round(q_goal, 3).tolist()})"
                )
            path = setup.getSolutionPath()
            if cfg.simplify:
                # Iteration-bounded steps, no time budget; measured on a wall detour: a shorter
                # path (1.96 vs 2.40 rad) in a quarter of simplifyMax's validity checks.
                simplifier = setup.getPathSimplifier()
                simplifier.reduceVertices(path)
                simplifier.ropeShortcutPath(path)
                simplifier.collapseCloseVertices(path)
            return np.array([[s[i] for i in range(ARM_DOF)] for s in path.getStates()])


@contextlib.contextmanager
def _ompl_log_level(level: ou.LogLevel) -> Iterator[None]:
    previous = ou.getLogLevel()
    ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(previous)
