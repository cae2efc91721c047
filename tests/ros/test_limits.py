"""The Franka Panda's limits over DDS: the sim bridge and the executor refuse joint trajectories
and keyposes a real Panda refuses (joints and velocities past the datasheet's limits, though
inside pybullet_data's wider URDF; targets outside the workspace), the arm holds, and both
count the refusals at the end of every status line; the system's own commands count none."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ros_helpers import get_result, send_goal, wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gravmad_core.motion import panda
from gravmad_interfaces.action import ExecuteKeypose
from gravmad_nodes.action_client import ActionClient
from gravmad_nodes.conversions import joint_arrays, seconds_to_duration
from gravmad_nodes.executor_node import ExecutorNode
from gravmad_nodes.status import LIMIT_REFUSALS_RE
from sim_bridge.bridge_node import SimBridgeNode
from sim_bridge.tasks.base import top_down

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def arm(graph):
    """An empty scene's bridge and an executor planning against the table only; the test's probe
    hears /joint_states and both status topics."""
    graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("real_time_factor", value=2.0), Parameter("camera_rate_hz", value=0.5),
        Parameter("publish_obstacles", value=False), Parameter("publish_ground_truth", value=False)]))
    graph.add(ExecutorNode(context=graph.context, parameter_overrides=[Parameter("scene_source", value="none")]))
    probe = graph.node("probe")
    seen: dict[str, list] = {"joints": [], "bridge": [], "executor": []}
    probe.create_subscription(JointState, "/joint_states",
                              lambda m: seen["joints"].append(joint_arrays(m, panda.ARM_JOINT_NAMES)[0]),
                              qos_profile_sensor_data)
    for node in ("bridge", "executor"):
        topic = "/sim_bridge/status" if node == "bridge" else "/executor/status"
        probe.create_subscription(String, topic, lambda m, node=node: seen[node].append(m.data), LATCHED)
    pub = probe.create_publisher(JointTrajectory, "/panda_arm_controller/joint_trajectory", 10)
    action = ActionClient(probe, ExecuteKeypose, "execute_keypose")
    wait_for(lambda: action.server_is_ready() and seen["joints"] and seen["bridge"] and seen["executor"]
             and pub.get_subscription_count() > 0, 30.0, "the bridge, the executor and joint states")
    return seen, pub, action


def _count(lines: list[str]) -> int:
    """The limit refusals the node's latest status line reports."""
    match = LIMIT_REFUSALS_RE.search(lines[-1])
    assert match, lines[-1]
    return int(match.group(1))


def _still(seen, q0: np.ndarray) -> None:
    n = len(seen["joints"])
    wait_for(lambda: len(seen["joints"]) > n + 5, 10.0, "joint states")
    assert np.max(np.abs(seen["joints"][-1] - q0)) < 0.005, "a refused command moved the arm"


def test_the_bridge_refuses_and_counts_trajectories_past_the_pandas_limits(arm) -> None:
    seen, pub, _ = arm
    q0 = seen["joints"][-1].copy()
    assert _count(seen["bridge"]) == 0

    def send(points: list[tuple[float, np.ndarray]]) -> str:
        n = len(seen["bridge"])
        pub.publish(JointTrajectory(joint_names=list(panda.ARM_JOINT_NAMES), points=[
            JointTrajectoryPoint(positions=q.tolist(), time_from_start=seconds_to_duration(t)) for t, q in points]))
        wait_for(lambda: len(seen["bridge"]) > n, 10.0, "the bridge's answer")
        return seen["bridge"][-1]

    def with_joint(j: int, value: float) -> np.ndarray:
        q = q0.copy()
        q[j] = value
        return q

    # Slow enough for the velocity limits; each point lies inside pybullet_data's URDF limits.
    refused = [
        ([(0.0, q0), (4.0, with_joint(3, -0.03))], "panda_joint4 = -0.0300 rad outside the Panda's limits"),
        ([(4.0, with_joint(5, -0.05))], "panda_joint6 = -0.0500 rad outside the Panda's limits"),
        # 1.1 times joint 1's velocity limit: the bridge once allowed 1.2 times.
        ([(0.0, q0), (0.5, with_joint(0, q0[0] + 1.1 * 0.5 * panda.VELOCITY_LIMITS[0]))],
         "moves panda_joint1 at 2.39"),
    ]
    for k, (points, reason) in enumerate(refused, start=1):
        line = send(points)
        assert line.startswith("error: arm trajectory refused, outside the Panda's limits") and reason in line, line
        assert _count(seen["bridge"]) == k
    _still(seen, q0)
    # A malformed command is rejected too, but it is no limit violation.
    line = send([(0.0, q0[:6])])
    assert line.startswith("error: arm trajectory rejected") and _count(seen["bridge"]) == len(refused), line

    goal = with_joint(3, q0[3] + 0.3)
    pub.publish(JointTrajectory(joint_names=list(panda.ARM_JOINT_NAMES), points=[
        JointTrajectoryPoint(positions=goal.tolist(), time_from_start=seconds_to_duration(1.0))]))
    wait_for(lambda: np.max(np.abs(seen["joints"][-1] - goal)) < 0.02, 15.0, "the arm at the good trajectory's end")


def test_the_executor_refuses_and_counts_targets_outside_the_workspace(arm) -> None:
    seen, _, action = arm
    q0 = seen["joints"][-1].copy()
    assert _count(seen["executor"]) == 0

    def execute(position) -> ExecuteKeypose.Result:
        goal = ExecuteKeypose.Goal()
        p, q = goal.target.pose.position, goal.target.pose.orientation
        p.x, p.y, p.z = position
        q.x, q.y, q.z, q.w = top_down()
        goal.target.gripper_open = 1.0
        n = len(seen["executor"])
        handle = send_goal(action, goal, 20.0, "goal acceptance")  # the first, just after discovery
        assert handle.accepted
        result = get_result(handle, 60.0, "the result").result
        wait_for(lambda: len(seen["executor"]) > n, 10.0, "the executor's status line")
        return result

    for k, position in enumerate(((0.4, 0.0, 1.2), (-0.2, 0.0, 0.3)), start=1):
        result = execute(position)
        assert not result.success and "outside the workspace" in result.message, result.message
        assert _count(seen["executor"]) == k
    _still(seen, q0)
    # The executor's own trajectories stay inside the Panda's limits: the bridge refuses none.
    result = execute((0.45, 0.1, 0.3))
    assert result.success, result.message
    assert _count(seen["executor"]) == 2 and _count(seen["bridge"]) == 0
