"""gravmad_interfaces: every type imports, serialises and round-trips; a keypose crosses DDS."""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from gravmad_interfaces.action import ExecuteKeypose, RunEpisode
from gravmad_interfaces.msg import DetectedObject, Keypose, SceneContext, StageTiming, SubGoal
from gravmad_interfaces.srv import CheckSuccess, Detect, MakeGravMap, Plan, ResetTask

from ros_helpers import wait_for

SERVICES = [Detect, Plan, MakeGravMap, ResetTask, CheckSuccess]
ACTIONS = [ExecuteKeypose, RunEpisode]
TYPES = ([DetectedObject, Keypose, SceneContext, StageTiming, SubGoal]
         + [t for s in SERVICES for t in (s.Request, s.Response)]
         + [t for a in ACTIONS for t in (a.Goal, a.Result, a.Feedback)])


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__module__.split(".")[1] + "." + t.__name__)
def test_default_round_trip(msg_type: type) -> None:
    msg = msg_type()
    assert deserialize_message(serialize_message(msg), msg_type) == msg


def test_filled_messages_round_trip() -> None:
    obj = DetectedObject(name="red button", mark_id=3, color="red", score=0.75)  # float32-exact
    obj.position.x, obj.extent.z = 0.5, 0.02
    context = SceneContext(instruction="push the red button", objects=[obj, DetectedObject(name="cabinet")])
    sub_goal = SubGoal(gripper_open_initial=1.0, gripper_open_target=0.0, text="grasp the handle")
    sub_goal.position.y = -0.25
    plan = Plan.Response(success=True, sub_goals=[sub_goal, sub_goal])
    goal = ExecuteKeypose.Goal(timeout_s=2.5)
    goal.target.pose.position.z = 0.3
    goal.target.motion = Keypose.MOTION_LINEAR
    episode = RunEpisode.Result(success=True, steps=4, timings=[StageTiming(stage="detect", seconds=0.2, count=1)])
    for msg in (context, plan, goal, episode):
        assert deserialize_message(serialize_message(msg), type(msg)) == msg
    assert Keypose.MOTION_PLAN == 0 and Keypose.MOTION_LINEAR == 1


def test_keypose_crosses_dds(graph) -> None:
    """A Keypose published on one node arrives intact at another (reliable, real Fast DDS)."""
    sender, receiver = graph.node("sender"), graph.node("receiver")
    got: list[Keypose] = []
    receiver.create_subscription(Keypose, "keypose_test", got.append, 10)
    pub = sender.create_publisher(Keypose, "keypose_test", 10)
    k = Keypose(gripper_open=0.0, ignore_collisions=True)
    k.pose.position.x, k.pose.orientation.w = 0.42, math.cos(0.1)
    wait_for(lambda: pub.get_subscription_count() > 0, 10.0, "discovery")
    wait_for(lambda: (pub.publish(k), got)[1], 10.0, "the keypose")
    assert got[0] == k
