"""The episode, written once: detect -> plan -> up to the step limit: the current sub-goal ->
the policy's next keypose -> motion -> progress -> success check.

The loop talks to the world only through the ports below (typing.Protocol). `gravmad-sim eval`
plugs in-process ports (sim_bridge.evaluation: the simulated world, the expert's motion
planner, the task's success condition); the policy node plugs ROS ports (its service and
action clients and camera inputs). Every method is a `Policy` port, never a second loop.

Stop reasons, in `EpisodeOutcome.reason`: "success", "step limit", "detection failed: ...",
"plan refused: ...", "the plan has no sub-goals: nothing to do", "no keypose: ...",
"keypose N unreachable: ...", and the message of any `EpisodeEnded` a port raises (a cancel,
a preemption, a lost server, a timeout).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .foundation.context import CameraView, Plan, SceneContext, SubGoal
from .foundation.detector import DetectionError
from .foundation.llm import LlmError
from .foundation.planner import PUSHES, Planner
from .foundation.progress import ProgressTracker

if TYPE_CHECKING:
    from .model.inference import PredictedKeypose


class EpisodeEnded(Exception):
    """Raised by a port to end the episode before its loop is done; the message is the reason."""


@dataclass(frozen=True, eq=False)
class RobotState:
    """The arm as the policy sees it: ee_position (3,) m and ee_quat_xyzw (4,) of the grasp-target
    link in the base frame; gripper_open the last commanded openness (1 open, 0 closed);
    joint_positions (7,) rad where the perception port gives them (a method that plans in joint
    space needs them)."""

    ee_position: np.ndarray
    ee_quat_xyzw: np.ndarray
    gripper_open: float
    joint_positions: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MotionResult:
    """How a keypose's execution ended. When reached: the grasp-target position (3,) base frame m
    and the gripper openness it ended with, and whether something is held (None: unknown).
    stage_s: the seconds of the stages the motion port measured itself (name -> s)."""

    reached: bool
    error: str = ""  # why not, when not reached
    ee_position: np.ndarray | None = None
    gripper_open: float = 1.0
    holding: bool | None = None
    stage_s: dict[str, float] = field(default_factory=dict)


class Perception(Protocol):
    def observe(self) -> tuple[CameraView, RobotState]:
        """The front camera and the arm now (after the last motion)."""


class ContextSource(Protocol):
    def detect(self, instruction: str) -> SceneContext:
        """The scene context for the instruction; DetectionError (or LlmError) says why not."""


class GravMapMaker(Protocol):
    def make(self, goal: SubGoal) -> None:
        """Build (and show) the GravMap of the sub-goal over the scene last observed."""


class Policy(Protocol):
    def reset(self, seed: int) -> None:
        """Start an episode: sampling seeded by ``seed``, no history."""

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        """The next keypose; ValueError on unusable input (no point in the workspace, a bad sub-goal)."""


class Motion(Protocol):
    def execute(self, keypose: PredictedKeypose) -> MotionResult:
        """Move to the keypose (collision-free plan), then set the gripper (open above 0.5)."""


class SuccessCheck(Protocol):
    def succeeded(self) -> bool:
        """Whether the task's success condition holds now."""


@dataclass(frozen=True)
class EpisodePorts:
    """What the loop runs over. success None: done when the plan's last sub-goal is reached.
    gravmap None: no GravMap outside the policy (the policy builds its own from the same inputs;
    the graph's GravMap node publishes one for RViz)."""

    perception: Perception
    context: ContextSource
    planner: Planner
    policy: Policy
    motion: Motion
    success: SuccessCheck | None
    gravmap: GravMapMaker | None = None


@dataclass
class EpisodeOutcome:
    """How an episode ended, and the time its stages took."""

    success: bool = False
    reason: str = ""
    steps: int = 0  # keyposes predicted
    timings: dict[str, list[float]] = field(default_factory=dict)  # stage -> seconds of each call, in order


# Called before each stage: (stage, step, sub-goal index, the keypose about to be executed).
StageHook = Callable[[str, int, int, "PredictedKeypose | None"], None]


def run_episode(instruction: str, max_steps: int, seed: int, ports: EpisodePorts,
                on_stage: StageHook = lambda stage, step, sub_goal, keypose: None) -> EpisodeOutcome:
    """One episode of ``instruction`` on the scene as it is, at most ``max_steps`` keyposes, the
    policy seeded with ``seed``. Stages, announced to ``on_stage``: detect, plan, then per step
    gravmap (when a port makes one), policy, execute, check (when a success port is given). Each is
    timed into ``timings`` but execute, whose port reports its own stages (MotionResult.stage_s);
    so is each step's observation (``observe``: the graph's wait for a fresh frame)."""
    outcome = EpisodeOutcome()
    try:
        _run(instruction, max_steps, seed, ports, on_stage, outcome)
    except EpisodeEnded as e:
        outcome.success, outcome.reason = False, str(e)
    return outcome


def _run(instruction: str, max_steps: int, seed: int, ports: EpisodePorts, on_stage: StageHook,
         outcome: EpisodeOutcome) -> None:
    ports.policy.reset(seed)
    on_stage("detect", 0, 0, None)
    with timed(outcome.timings, "detect"):
        try:
            context = ports.context.detect(instruction)
        except (DetectionError, LlmError) as e:
            raise EpisodeEnded(f"detection failed: {e}") from None
    on_stage("plan", 0, 0, None)
    with timed(outcome.timings, "plan"):
        plan: Plan = ports.planner.plan(instruction, context)
    if not plan.ok:
        raise EpisodeEnded(f"plan refused: {plan.error}")
    if not plan.subgoals:
        raise EpisodeEnded("the plan has no sub-goals: nothing to do")
    tracker = ProgressTracker(plan)
    checked = None  # the success check after the last motion, when it was made
    for step in range(max_steps):
        checked = None
        with timed(outcome.timings, "observe"):
            view, robot = ports.perception.observe()
        goal = tracker.current or plan.subgoals[-1]  # done without success: keep at the last one
        if ports.gravmap is not None:
            on_stage("gravmap", step, tracker.index, None)
            with timed(outcome.timings, "gravmap"):
                ports.gravmap.make(goal)
        on_stage("policy", step, tracker.index, None)
        with timed(outcome.timings, "policy"):
            try:
                keypose = ports.policy.next_keypose(view, robot, instruction, goal)
            except ValueError as e:
                raise EpisodeEnded(f"no keypose: {e}") from None
        if goal.action in PUSHES:
            # A push moves what is in its way (the block, the drawer): in a straight line, as the
            # experts push, and planned against the table only (RLBench's ignore_collisions).
            keypose = dataclasses.replace(keypose, motion="linear", ignore_collisions=True)
        outcome.steps = step + 1
        on_stage("execute", step, tracker.index, keypose)
        moved = ports.motion.execute(keypose)
        for stage, seconds in moved.stage_s.items():
            outcome.timings.setdefault(stage, []).append(seconds)
        if not moved.reached:
            outcome.reason = f"keypose {step} unreachable: {moved.error}"
            break
        tracker.update(moved.ee_position, moved.gripper_open, moved.holding)
        if ports.success is not None:
            on_stage("check", step, tracker.index, None)
            with timed(outcome.timings, "check"):
                checked = ports.success.succeeded()
            if checked:
                break
        elif tracker.done:
            break
    if ports.success is None:
        outcome.success = tracker.done
    else:  # asked again only when the last motion was not checked (through the graph, a round trip)
        outcome.success = checked if checked is not None else ports.success.succeeded()
    outcome.reason = "success" if outcome.success else (outcome.reason or "step limit")


@contextmanager
def timed(timings: dict[str, list[float]], stage: str) -> Iterator[None]:
    """Adds the wall time of the block to ``timings[stage]``, also when it raises."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings.setdefault(stage, []).append(time.perf_counter() - t0)
