"""The sim bridge node in-process: camera and joint topics with matching stamps, trajectory
execution, refused commands that leave the arm still, reset and success services."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from ros_helpers import call, wait_for
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gravmad_core.motion import panda
from gravmad_interfaces.msg import SceneContext
from gravmad_interfaces.srv import CheckSuccess, ResetTask
from gravmad_nodes.conversions import depth_to_metres, image_to_numpy, joint_arrays, seconds_to_duration
from sim_bridge.bridge_node import SimBridgeNode

ARM_TOPIC = "/panda_arm_controller/joint_trajectory"
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def bridge(graph):
    node = SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("task", value="open_drawer"), Parameter("real_time_factor", value=2.0),
        Parameter("camera_rate_hz", value=10.0)])
    graph.add(node)
    probe = graph.node("probe")
    seen: dict[str, list] = {k: [] for k in ("rgb", "depth", "info", "pose", "joints", "status")}
    for key, msg_type, topic in (("rgb", Image, "/camera/color/image_raw"),
                                 ("depth", Image, "/camera/aligned_depth_to_color/image_raw"),
                                 ("info", CameraInfo, "/camera/color/camera_info"),
                                 ("pose", PoseStamped, "/camera/pose")):
        probe.create_subscription(msg_type, topic, seen[key].append, qos_profile_sensor_data)
    probe.create_subscription(JointState, "/joint_states", seen["joints"].append, 50)
    probe.create_subscription(String, "/sim_bridge/status", lambda m: seen["status"].append(m.data), LATCHED)
    arm = probe.create_publisher(JointTrajectory, ARM_TOPIC, 10)
    wait_for(lambda: len(seen["rgb"]) >= 3 and arm.get_subscription_count() > 0, 20.0, "camera frames")
    return node, probe, seen, arm


def _stamp(msg) -> tuple[int, int]:
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def _q(seen) -> np.ndarray:
    return joint_arrays(seen["joints"][-1], panda.ARM_JOINT_NAMES)[0]


def test_topics_and_matching_stamps(bridge) -> None:
    _, _, seen, _ = bridge
    rgb = seen["rgb"][-2]
    image = image_to_numpy(rgb)
    assert rgb.encoding == "rgb8" and image.shape == (256, 256, 3) and image.std() > 0
    depth = [m for m in seen["depth"] if _stamp(m) == _stamp(rgb)][0]
    assert depth.encoding == "16UC1"
    metres = depth_to_metres(depth)
    assert 0.3 < np.median(metres[metres > 0]) < 3.0
    info = [m for m in seen["info"] if _stamp(m) == _stamp(rgb)][0]
    assert (info.width, info.height) == (256, 256) and info.k[0] > 0
    pose = [m for m in seen["pose"] if _stamp(m) == _stamp(rgb)][0]
    assert pose.header.frame_id == "panda_link0" and pose.pose.position.x == pytest.approx(1.15)
    # The joint state of the tick the frame was rendered at carries the same stamp.
    assert _stamp(rgb) in {_stamp(m) for m in seen["joints"]}
    names = list(seen["joints"][-1].name)
    assert names == [*panda.ARM_JOINT_NAMES, *panda.FINGER_JOINT_NAMES]


def test_executes_a_trajectory_and_refuses_bad_ones(bridge) -> None:
    _, _, seen, arm = bridge
    q0 = _q(seen)

    def send(positions: list[np.ndarray], times: list[float], names=panda.ARM_JOINT_NAMES) -> None:
        arm.publish(JointTrajectory(joint_names=list(names), points=[
            JointTrajectoryPoint(positions=[float(v) for v in q], time_from_start=seconds_to_duration(t))
            for q, t in zip(positions, times)]))

    bad = [
        ([q0 + [np.nan, 0, 0, 0, 0, 0, 0]], [1.0], panda.ARM_JOINT_NAMES, "non-finite"),
        ([np.where(np.arange(7) == 3, 0.5, q0)], [1.0], panda.ARM_JOINT_NAMES, "outside"),
        ([q0 + 0.3], [0.0], panda.ARM_JOINT_NAMES, "first point"),
        ([q0 + 0.5], [0.05], panda.ARM_JOINT_NAMES, "rad/s"),
        ([q0], [1.0], ["joint_a"] * 7, "joint_names"),
    ]
    for positions, times, names, reason in bad:
        n = len(seen["status"])
        send(positions, times, names)
        wait_for(lambda: len(seen["status"]) > n, 10.0, f"a refusal ({reason})")
        assert seen["status"][-1].startswith("error") and reason in seen["status"][-1]
    n = len(seen["joints"])
    wait_for(lambda: len(seen["joints"]) > n + 5, 10.0, "joint states")
    assert np.max(np.abs(_q(seen) - q0)) < 0.01  # nothing moved

    goal = q0 + np.array([0.3, 0.0, 0.0, 0.1, 0.0, 0.0, -0.2])
    send([goal], [1.0])
    wait_for(lambda: np.max(np.abs(_q(seen) - goal)) < 0.02, 15.0, "the arm at the trajectory's end")


def test_reset_and_success_services(bridge) -> None:
    _, probe, _, _ = bridge
    reset = probe.create_client(ResetTask, "/sim_bridge/reset_task")
    check = probe.create_client(CheckSuccess, "/sim_bridge/check_success")
    assert reset.wait_for_service(10.0) and check.wait_for_service(10.0)
    bad = call(reset, ResetTask.Request(task="no_such_task"), 20.0, "reset")
    assert not bad.success and "unknown task" in bad.message
    bad = call(reset, ResetTask.Request(task="open_drawer", variation=7), 20.0, "reset")
    assert not bad.success and "out of range" in bad.message
    truths: list[SceneContext] = []
    probe.create_subscription(SceneContext, "/sim_bridge/ground_truth", truths.append, LATCHED)
    wait_for(lambda: truths, 10.0, "the ground truth of the drawer")
    ok = call(reset, ResetTask.Request(task="push_buttons", variation=20, seed=0), 20.0, "reset")
    assert ok.success and "button" in ok.instruction and ok.variation_count == 50 and ok.objects
    # The reset took a tick: what is stamped before its stamp shows the old scene, what is stamped
    # at or after it the new one.
    scene_ns = Time.from_msg(ok.stamp).nanoseconds
    wait_for(lambda: any(Time.from_msg(t.header.stamp).nanoseconds >= scene_ns for t in truths), 10.0,
             "the ground truth of the new scene")
    for truth in truths:
        new = Time.from_msg(truth.header.stamp).nanoseconds >= scene_ns
        assert new == truth.objects[0].name.startswith("button"), (new, [o.name for o in truth.objects])
    assert any(Time.from_msg(t.header.stamp).nanoseconds < scene_ns for t in truths)
    done = call(check, CheckSuccess.Request(), 20.0, "check")
    assert done.task_loaded and done.task == "push_buttons" and not done.success


def test_commands_with_garbage_in_any_field_are_refused_whole() -> None:
    """Found by benchmarks/fuzz_graph.py: a gripper command with a duplicated joint or time running
    backwards closed the fingers, and NaN or 1000 rad/s velocities rode along an arm trajectory
    that was run."""
    from sim_bridge.bridge_node import TrajectoryRejected, parse_arm_trajectory, parse_gripper_command

    q0 = np.zeros(7)

    def msg(names, *points) -> JointTrajectory:
        return JointTrajectory(joint_names=list(names), points=[
            JointTrajectoryPoint(time_from_start=seconds_to_duration(t), **fields) for t, fields in points])

    arm = [(1.0, {"positions": [0.1] * 7})]
    assert parse_arm_trajectory(msg(panda.ARM_JOINT_NAMES, *arm), q0) is not None  # valid as it stands
    fingers = list(panda.FINGER_JOINT_NAMES)
    assert parse_gripper_command(msg(fingers, (1.0, {"positions": [0.0, 0.0]}))) is False
    bad_arm = [(1.0, {"positions": [0.1] * 7, "velocities": [float("nan")] * 7}),
               (1.0, {"positions": [0.1] * 7, "accelerations": [1.0] * 3}),
               (1.0, {"positions": [0.1] * 7, "effort": [float("inf")] * 7}),
               (1.0, {"positions": [0.1] * 7, "velocities": [1e3] * 7})]
    for point in bad_arm:
        with pytest.raises(TrajectoryRejected):
            parse_arm_trajectory(msg(panda.ARM_JOINT_NAMES, point), q0)
    bad_gripper = [msg(fingers + fingers[:1], (1.0, {"positions": [0.0, 0.0, 0.0]})),
                   msg(fingers, (2.0, {"positions": [0.04, 0.04]}), (1.0, {"positions": [0.0, 0.0]})),
                   msg(fingers, (1.0, {"positions": [0.0, 0.0], "velocities": [1e308, float("nan")]})),
                   msg(fingers, (1.0, {"positions": [float("nan"), 0.0]}), (2.0, {"positions": [0.0, 0.0]}))]
    for m in bad_gripper:
        with pytest.raises(TrajectoryRejected):
            parse_gripper_command(m)
