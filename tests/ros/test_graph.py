"""Bridge and executor in their own processes (started by gravmad-bringup), over DDS: the arm
reaches a keypose, refuses bad ones without moving, and the graph stops cleanly on SIGINT."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ros_helpers import get_result, send_goal, wait_for, wait_future
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String

from gravmad_core.motion import panda
from gravmad_interfaces.action import ExecuteKeypose
from gravmad_nodes.action_client import ActionClient
from gravmad_nodes.conversions import joint_arrays
from sim_bridge.tasks.base import top_down


@pytest.fixture
def bringup(tmp_path):
    log = tmp_path / "bringup.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gravmad_nodes.bringup", "--graph", "arm", "--shutdown-timeout", "10",
             "-p", "sim_bridge:task:=open_drawer",
             "-p", "sim_bridge:real_time_factor:=1.0"],  # real time: a motion long enough to cancel midway
            stdout=out, stderr=subprocess.STDOUT)
    try:
        yield proc, log
    finally:
        # SIGINT, so that bringup stops its nodes (killed, it would leave them running).
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _goal(position, orientation, gripper: float = 1.0) -> ExecuteKeypose.Goal:
    goal = ExecuteKeypose.Goal()
    p, q = goal.target.pose.position, goal.target.pose.orientation
    p.x, p.y, p.z = position
    q.x, q.y, q.z, q.w = orientation
    goal.target.gripper_open = gripper
    return goal


def _timed_goal(timeout_s: float) -> ExecuteKeypose.Goal:
    """A reachable keypose whose own arrival timeout would hold the executor (for ever)."""
    goal = _goal((0.4, 0.0, 0.3), top_down())
    goal.timeout_s = timeout_s
    return goal


def test_executor_over_dds_and_clean_shutdown(graph, bringup) -> None:
    proc, log = bringup
    client = graph.node("test_client")
    joints: list[np.ndarray] = []
    status: list[str] = []
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.create_subscription(String, "/executor/status", lambda m: status.append(m.data), latched)
    client.create_subscription(JointState, "/joint_states",
                               lambda m: joints.append(joint_arrays(m, panda.ARM_JOINT_NAMES)[0]), 10)
    action = ActionClient(client, ExecuteKeypose, "execute_keypose")

    def ready() -> bool:
        assert proc.poll() is None, log.read_text()[-3000:]
        return bool(action.server_is_ready() and joints)

    wait_for(ready, 60.0, "the executor and joint states")

    def execute(goal: ExecuteKeypose.Goal, timeout: float = 60.0) -> ExecuteKeypose.Result:
        # Sent again while unanswered: the refused goals come first, just after discovery.
        handle = send_goal(action, goal, 20.0, "goal acceptance")
        assert handle.accepted
        return get_result(handle, timeout, "the result").result

    q_start = joints[-1].copy()
    for goal, reason in ((_goal((1.5, 0.0, 0.2), top_down()), "outside the workspace"),
                         (_goal((np.nan, 0.0, 0.2), top_down()), "non-finite"),
                         (_goal((0.4, 0.0, 0.3), (0.0, 0.0, 0.0, 0.0)), "not a unit quaternion"),
                         (_timed_goal(1e308), "timeout_s must be in")):
        result = execute(goal)
        assert not result.success and reason in result.message, result.message
    n = len(joints)
    wait_for(lambda: len(joints) > n + 5, 10.0, "joint states after the refusals")
    assert np.max(np.abs(joints[-1] - q_start)) < 0.005, "a refused goal moved the arm"

    # The executor's own /joint_states subscription may match the bridge a moment after the
    # test's (seen on a loaded machine): a goal failed for want of joint states, before any
    # motion, goes again.
    deadline = time.monotonic() + 30.0
    while True:
        result = execute(_goal((0.45, -0.15, 0.25), top_down(0.3), gripper=0.0))
        if not result.message.startswith("no joint states") or time.monotonic() > deadline:
            break
    assert result.success, result.message
    assert result.position_error < 0.005 and result.orientation_error < 0.05
    assert np.max(np.abs(joints[-1] - q_start)) > 0.1
    width = np.mean(joint_arrays(result.final_state, panda.FINGER_JOINT_NAMES)[0])
    assert width < 0.005, f"the gripper did not close: {width} m per finger"

    # A malformed depth frame (data shorter than step x height) is reported, and ignored.
    pubs = [client.create_publisher(t, f"/camera/{name}", qos_profile_sensor_data) for t, name in
            ((Image, "aligned_depth_to_color/image_raw"), (CameraInfo, "aligned_depth_to_color/camera_info"),
             (PoseStamped, "pose"))]
    bad = [Image(height=256, width=256, encoding="32FC1", step=1024, data=bytes(100)), CameraInfo(), PoseStamped()]

    def send_bad_frame() -> bool:
        # Best effort and one-sided discovery: resend with a fresh stamp until it is reported.
        stamp = client.get_clock().now().to_msg()
        for pub, msg in zip(pubs, bad):
            msg.header.stamp = stamp
            pub.publish(msg)
        time.sleep(0.1)
        return any("ignored a camera frame" in s for s in status)

    wait_for(send_bad_frame, 20.0, "the malformed frame's error")

    # Cancelled mid-motion: the arm stops where it is and the goal ends CANCELED.
    feedback: list[str] = []
    handle = wait_future(action.send_goal_async(_goal((0.55, 0.0, 0.45), top_down(-0.5)),
                                                feedback_callback=lambda f: feedback.append(f.feedback.stage)),
                         10.0, "goal acceptance")
    wait_for(lambda: "moving" in feedback, 30.0, "the motion to start")
    time.sleep(0.3)
    wait_future(handle.cancel_goal_async(), 10.0, "the cancel response")
    outcome = get_result(handle, 30.0, "the cancelled result")
    assert outcome.status == GoalStatus.STATUS_CANCELED and "canceled" in outcome.result.message
    time.sleep(1.0)  # position control brakes the arm to the hold target within this
    q_stop = joints[-1].copy()
    time.sleep(0.5)
    assert np.max(np.abs(joints[-1] - q_stop)) < 0.005, "the arm kept moving after the cancel"

    proc.send_signal(signal.SIGINT)
    start = time.monotonic()
    assert proc.wait(timeout=30) == 0, log.read_text()[-3000:]
    text = log.read_text()
    assert "[sim_bridge]" in text and "[executor  ]" in text and "Traceback" not in text, text[-3000:]
    assert time.monotonic() - start < 15.0
