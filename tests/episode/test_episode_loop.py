"""The core's episode loop (gravmad_core.episode) over scripted ports: the order of its port calls
and every stop reason it builds. No simulator, no ROS."""

from __future__ import annotations

import numpy as np
import pytest

from gravmad_core.episode import EpisodeEnded, EpisodePorts, MotionResult, RobotState, run_episode
from gravmad_core.foundation.context import CameraView, Plan, SceneContext, SubGoal
from gravmad_core.foundation.detector import DetectionError
from gravmad_core.model.inference import PredictedKeypose

GOALS = (SubGoal(np.array([0.5, 0.0, 0.1]), 1.0, 0.0, "grasp the block", "block", None, "grasp", True),
         SubGoal(np.array([0.5, 0.2, 0.2]), 0.0, 1.0, "put it on the pad", "block", "pad", "place_on", False))
VIEW = CameraView("front", np.zeros((2, 2, 3), np.uint8), np.ones((2, 2), np.float32), np.eye(3), np.eye(4))


class World:
    """Every port at once; records each call. The policy aims at the sub-goal (offset by ``miss``
    metres), the arm arrives where it aims, success once every sub-goal was reached."""

    name = "scripted"

    def __init__(self, miss: float = 0.0, subgoals: tuple[SubGoal, ...] = GOALS, fail: dict[str, Exception] | None = None,
                 unreachable_at: int | None = None, refuse: bool = False, grasps: bool = True) -> None:
        self.miss, self.subgoals, self.fail, self.unreachable_at = miss, subgoals, fail or {}, unreachable_at
        self.refuse, self.grasps = refuse, grasps
        self.calls: list[tuple] = []
        self.keyposes: list[PredictedKeypose] = []
        self.reached = 0
        self.executed = 0

    def _call(self, *call) -> None:
        self.calls.append(call)
        if call[0] in self.fail:
            raise self.fail[call[0]]

    def reset(self, seed: int) -> None:
        self._call("reset", seed)

    def detect(self, instruction: str) -> SceneContext:
        self._call("detect", instruction)
        return SceneContext(())

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        self._call("plan", instruction)
        if self.refuse:
            return Plan.refused(instruction, self.name, "no such object")
        return Plan(instruction, subgoals=self.subgoals, backend=self.name)

    def observe(self) -> tuple[CameraView, RobotState]:
        self._call("observe")
        return VIEW, RobotState(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), 1.0)

    def make(self, goal: SubGoal) -> None:
        self._call("gravmap", goal.text)

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        self._call("policy", goal.text)
        return PredictedKeypose(goal.position + [self.miss, 0, 0], np.array([0.0, 0.0, 0.0, 1.0]), goal.gripper_at)

    def execute(self, keypose: PredictedKeypose) -> MotionResult:
        self._call("execute")
        self.keyposes.append(keypose)
        if self.executed == self.unreachable_at:
            return MotionResult(False, "no IK solution", stage_s={"planning": 0.5})
        self.executed += 1
        if self.miss == 0.0:
            self.reached += 1
        holding = self.grasps and keypose.gripper_open < 0.5
        return MotionResult(True, ee_position=keypose.position, gripper_open=keypose.gripper_open, holding=holding,
                            stage_s={"planning": 0.5})

    def succeeded(self) -> bool:
        self._call("succeeded")
        return self.reached >= len(self.subgoals)


def ports(world: World, success: bool = True, gravmap: bool = False) -> EpisodePorts:
    return EpisodePorts(perception=world, context=world, planner=world, policy=world, motion=world,
                        success=world if success else None, gravmap=world if gravmap else None)


def step(goal: str, gravmap: bool = False) -> list[tuple]:
    return [("observe",), *([("gravmap", goal)] if gravmap else []), ("policy", goal), ("execute",), ("succeeded",)]


def test_a_solved_episode_calls_the_ports_in_order() -> None:
    world = World()
    out = run_episode("put the block on the pad", 5, 7, ports(world))
    assert (out.success, out.reason, out.steps) == (True, "success", 2)
    assert world.calls == [("reset", 7), ("detect", "put the block on the pad"), ("plan", "put the block on the pad"),
                           *step("grasp the block"), *step("put it on the pad")]  # not asked twice after the last motion
    assert set(out.timings) == {"detect", "plan", "observe", "policy", "check", "planning"}
    assert len(out.timings["policy"]) == 2 and out.timings["planning"] == [0.5, 0.5]


def test_the_step_limit_keeps_the_policy_at_the_current_sub_goal() -> None:
    world = World(miss=0.1)
    stages: list[tuple] = []
    out = run_episode("put the block on the pad", 3, 0, ports(world, gravmap=True),
                      on_stage=lambda *a: stages.append((a[0], a[1], a[2], a[3] is not None)))
    assert (out.success, out.reason, out.steps) == (False, "step limit", 3)
    assert world.calls[3:] == [*step("grasp the block", gravmap=True)] * 3
    assert stages[:2] == [("detect", 0, 0, False), ("plan", 0, 0, False)]
    assert stages[2:6] == [("gravmap", 0, 0, False), ("policy", 0, 0, False), ("execute", 0, 0, True),
                           ("check", 0, 0, False)]
    assert len(out.timings["gravmap"]) == 3


def test_without_a_success_port_the_plan_done_ends_it() -> None:
    world = World()
    out = run_episode("put the block on the pad", 5, 0, ports(world, success=False))
    assert (out.success, out.reason, out.steps) == (True, "success", 2)
    assert ("succeeded",) not in world.calls
    out = run_episode("put the block on the pad", 5, 0, ports(World(miss=0.1), success=False))
    assert (out.success, out.reason, out.steps) == (False, "step limit", 5)


@pytest.mark.parametrize("world, reason, steps, last", [
    (World(fail={"detect": DetectionError("no ground truth")}), "detection failed: no ground truth", 0, "detect"),
    (World(refuse=True), "plan refused: no such object", 0, "plan"),
    (World(subgoals=()), "the plan has no sub-goals: nothing to do", 0, "plan"),
    (World(fail={"policy": ValueError("no point in the workspace")}), "no keypose: no point in the workspace", 0,
     "policy"),
    (World(unreachable_at=1), "keypose 1 unreachable: no IK solution", 2, "succeeded"),
    (World(fail={"observe": EpisodeEnded("canceled")}), "canceled", 0, "observe"),
    (World(fail={"execute": EpisodeEnded("preempted by a new instruction")}), "preempted by a new instruction", 1,
     "execute"),
])
def test_every_stop_reason(world: World, reason: str, steps: int, last: str) -> None:
    out = run_episode("put the block on the pad", 5, 0, ports(world))
    assert (out.success, out.reason, out.steps) == (False, reason, steps)
    assert world.calls[-1][0] == last, world.calls


def test_an_unreachable_keypose_ends_with_a_check_of_the_scene_it_left() -> None:
    """A failed motion may still have moved something (a push half done): the success is asked
    again after it; after a checked motion it is not asked twice."""
    world = World(unreachable_at=1)
    run_episode("put the block on the pad", 5, 0, ports(world))
    assert world.calls[3:] == [*step("grasp the block"), ("observe",), ("policy", "put it on the pad"), ("execute",),
                               ("succeeded",)]


def test_the_keypose_of_a_push_goes_in_a_line_and_may_move_what_is_in_its_way() -> None:
    pushing = (SubGoal(np.array([0.4, 0.0, 0.03]), 0.0, 0.0, "get behind the block", "block", "target", "push_start",
                       False),
               SubGoal(np.array([0.55, 0.0, 0.03]), 0.0, 0.0, "push the block onto the target", "block", "target",
                       "push_to", False),
               SubGoal(np.array([0.55, 0.0, 0.1]), 0.0, 0.0, "lift the hand", "block", None, "press", False))
    world = World(subgoals=pushing, grasps=False)  # closed fingers that push hold nothing
    assert run_episode("slide the block to the target", 10, 0, ports(world)).success
    assert [(k.motion, k.ignore_collisions) for k in world.keyposes] == [("plan", False), ("linear", True),
                                                                         ("plan", False)]
