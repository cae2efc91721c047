"""The detector, planner and GravMap nodes in-process with the sim bridge: the som detector on the
camera topics, the planner's refusals, the GravMap's refusals; and the message conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import call, send_goal, wait_for
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String

from gravmad_core.foundation import OfflinePlanner
from gravmad_core.foundation import context as core
from gravmad_interfaces.msg import SceneContext
from gravmad_interfaces.srv import Detect, MakeGravMap, Plan
from gravmad_nodes.conversions import (cloud_to_gravmap, context_from_msg, context_to_msg, gravmap_to_cloud,
                                       sub_goal_from_msg, sub_goal_to_msg)
from gravmad_nodes.detector_node import DetectorNode
from gravmad_nodes.gravmap_node import GravMapNode
from gravmad_nodes.planner_node import PlannerNode
from sim_bridge.bridge_node import SimBridgeNode
from sim_bridge.foundation_glue import ALL_CAMERAS

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_context_sub_goal_and_gravmap_round_trip() -> None:
    obj = core.SceneObject("cabinet/drawer_bottom/handle", 3, "handle", np.array([0.5, -0.1, 0.2]),
                           np.array([0.02, 0.1, 0.02]), None, {"placement": "bottom"}, np.array([0.0, 1.0, 0.0]))
    context = core.SceneContext((obj,), table_height=0.01)
    back = context_from_msg(context_to_msg(context, "open the bottom drawer", Header()))
    (o,) = back.objects
    assert (o.name, o.mark, o.kind, dict(o.attributes), back.table_height) == (obj.name, 3, "handle",
                                                                              {"placement": "bottom"}, 0.01)
    assert np.allclose(o.position, obj.position) and np.allclose(o.axis, obj.axis)
    plan = OfflinePlanner().plan("open the bottom drawer", back)
    assert plan.ok, plan.error
    for goal in plan.subgoals:
        again = sub_goal_from_msg(sub_goal_to_msg(goal))
        assert np.allclose(again.position, goal.position)
        assert (again.action, again.object, again.reference, again.holding_after) == \
            (goal.action, goal.object, goal.reference, goal.holding_after)
    gravmap = np.random.default_rng(0).random((1024, 5)).astype(np.float32)
    assert np.array_equal(cloud_to_gravmap(gravmap_to_cloud(gravmap, Header())), gravmap)
    with pytest.raises(ValueError, match=r"a GravMap is \(N, 5\)"):
        gravmap_to_cloud(gravmap[:, :4], Header())
    bad = context_to_msg(context, "", Header())
    bad.objects[0].position.x = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        context_from_msg(bad)


@pytest.fixture
def nodes(graph):
    cameras, namespaces = list(ALL_CAMERAS), [f"camera_{c}" for c in ALL_CAMERAS]
    namespaces[0] = "camera"  # the front camera, which the GravMap node reads
    bridge = graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("task", value="push_buttons"), Parameter("cameras", value=cameras),
        Parameter("camera_namespaces", value=namespaces)]))
    detector = graph.add(DetectorNode(context=graph.context, parameter_overrides=[
        Parameter("backend", value="som"), Parameter("camera_namespaces", value=namespaces)]))
    planner = graph.add(PlannerNode(context=graph.context))
    gravmap = graph.add(GravMapNode(context=graph.context))
    probe = graph.node("probe")
    return bridge, detector, planner, gravmap, probe


def test_som_detection_planning_and_refusals(nodes) -> None:
    bridge, _, _, _, probe = nodes
    images: list[Image] = []
    probe.create_subscription(Image, "/detector/som_image", images.append, LATCHED)
    status: list[str] = []
    probe.create_subscription(String, "/gravmap/status",
                              lambda m: status.append(m.data), LATCHED)
    detect = probe.create_client(Detect, "detect")
    plan = probe.create_client(Plan, "plan")
    make = probe.create_client(MakeGravMap, "make_gravmap")
    for client in (detect, plan, make):
        assert client.wait_for_service(timeout_sec=20.0)

    instruction = bridge.task.instruction
    detected = call(detect, Detect.Request(instruction=instruction), 60.0, "the detection")
    assert detected.success, detected.message
    assert detected.context.objects and all(o.mark_id > 0 for o in detected.context.objects)
    wait_for(lambda: images, 10.0, "the Set-of-Mark image")
    assert images[-1].encoding == "rgb8" and images[-1].width == 512  # the four views, two by two

    planned = call(plan, Plan.Request(instruction=instruction, context=detected.context), 20.0,
                          "the plan")
    assert planned.success and planned.sub_goals, planned.message
    refused = call(plan, Plan.Request(instruction="open the fridge", context=detected.context), 20.0, "a refusal")
    assert not refused.success and refused.message.startswith("plan refused") and not refused.sub_goals

    made = call(make, MakeGravMap.Request(sub_goal=planned.sub_goals[0]), 30.0, "a GravMap")
    assert made.success and cloud_to_gravmap(made.gravmap).shape == (1024, 5), made.message
    outside = planned.sub_goals[0]
    outside.position.x = 5.0
    made = call(make, MakeGravMap.Request(sub_goal=outside), 30.0, "a refused GravMap")
    assert not made.success and made.message.startswith("no GravMap"), made.message
    outside.position.x = math.nan
    made = call(make, MakeGravMap.Request(sub_goal=outside), 30.0, "a refused GravMap")
    assert not made.success and "non-finite" in made.message, made.message
    wait_for(lambda: any(s.startswith("error: no GravMap") for s in status), 10.0, "the GravMap error on ~/status")


def test_detector_without_ground_truth_says_why(graph) -> None:
    graph.add(DetectorNode(context=graph.context, parameter_overrides=[Parameter("input_timeout_s", value=0.5)]))
    probe = graph.node("probe")
    detect = probe.create_client(Detect, "detect")
    assert detect.wait_for_service(timeout_sec=20.0)
    answer = call(detect, Detect.Request(instruction="push the red button"), 20.0, "the answer")
    assert not answer.success and "no ground truth" in answer.message
    assert isinstance(answer.context, SceneContext)


def test_the_detector_takes_the_scene_a_request_names_by_its_stamp(graph) -> None:
    """A request with the reset's stamp is answered from the ground truth the reset sent; one with
    a zero stamp, a tick later, waits for ground truth newer than the node's clock (here none: the
    bridge sends no more)."""
    from gravmad_interfaces.srv import ResetTask

    bridge = graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("task", value="open_drawer"), Parameter("real_time_factor", value=0.0)]))
    detector = graph.add(DetectorNode(context=graph.context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("input_timeout_s", value=0.5)]))
    probe = graph.node("probe")
    reset, detect = probe.create_client(ResetTask, "/sim_bridge/reset_task"), probe.create_client(Detect, "detect")
    assert reset.wait_for_service(timeout_sec=20.0) and detect.wait_for_service(timeout_sec=20.0)
    # Matched first: a late match would deliver the latched history after the requests.
    wait_for(lambda: detector._ground_truth.get() is not None, 20.0, "the ground truth at the detector")
    bridge.set_parameters([Parameter("publish_ground_truth", value=False)])  # only a reset sends it now
    scene = call(reset, ResetTask.Request(task="push_buttons", variation=0, seed=0), 20.0, "the reset")
    assert scene.success, scene.message
    scene_ns = scene.stamp.sec * 1_000_000_000 + scene.stamp.nanosec
    wait_for(lambda: detector._ground_truth.get()[2] >= scene_ns, 20.0, "the reset's ground truth at the detector")
    # A zero stamp means the node's clock at the request: a tick later the reset's ground truth is old.
    wait_for(lambda: detector.get_clock().now().nanoseconds > scene_ns, 10.0, "a tick after the reset")
    named = call(detect, Detect.Request(instruction=scene.instruction, scene_stamp=scene.stamp), 20.0, "the answer")
    assert named.success and any(o.name.startswith("button") for o in named.context.objects), named.message
    now = call(detect, Detect.Request(instruction=scene.instruction), 20.0, "the answer")
    assert not now.success and "no ground truth" in now.message, now.message


def test_more_detections_at_once_than_threads_do_not_starve_the_inputs(graph) -> None:
    """Each request waits for ground truth newer than itself. When the requests held every thread
    of the executor, the ground truth (and in simulation /clock) was never read, and every one
    failed: 17 abandoned requests of a burst of preempted episodes stalled the detector for 30 s."""
    bridge = graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("task", value="push_buttons"), Parameter("cameras", value=["front"])]))
    graph.add(DetectorNode(context=graph.context))
    detect = graph.node("probe").create_client(Detect, "detect")
    assert detect.wait_for_service(timeout_sec=20.0)
    # Twice the 4 threads of the test graph's executor.
    requests = [detect.call_async(Detect.Request(instruction=bridge.task.instruction)) for _ in range(8)]
    wait_for(lambda: all(f.done() for f in requests), 60.0, "an answer to each request")
    assert all(f.result().success for f in requests), [f.result().message for f in requests]


@pytest.mark.parametrize("make, params, reason", [
    (PlannerNode, {"backend": "gpt"}, "planner must be one of"),
    (DetectorNode, {"backend": "manual", "selector": "vlm"}, "use it with the som detector"),
    (GravMapNode, {"checkpoint": "/nonexistent"}, "config.json missing"),
])
def test_a_bad_backend_or_checkpoint_refuses_to_start(graph, make, params, reason) -> None:
    with pytest.raises(ValueError, match=reason):
        make(context=graph.context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_parts_stamped_in_the_future_do_not_hide_the_real_frames(graph) -> None:
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo

    from gravmad_nodes.conversions import numpy_to_image
    from gravmad_nodes.inputs import CameraInput

    camera = CameraInput(graph.node("reader"), "camera_fuzz", lambda *a, **k: None, rgb=False)
    probe = graph.node("publisher")
    depth = probe.create_publisher(Image, "/camera_fuzz/aligned_depth_to_color/image_raw", qos_profile_sensor_data)
    info = probe.create_publisher(CameraInfo, "/camera_fuzz/aligned_depth_to_color/camera_info",
                                  qos_profile_sensor_data)
    pose = probe.create_publisher(PoseStamped, "/camera_fuzz/pose", qos_profile_sensor_data)
    wait_for(lambda: all(p.get_subscription_count() for p in (depth, info, pose)), 10.0, "the camera subscriptions")
    for nanosec in range(4):  # the fuzzer's four poses of the year 2038: they never complete
        pose.publish(PoseStamped(header=Header(stamp=Time(sec=2147483647, nanosec=nanosec))))
    wait_for(lambda: len(camera._pending) == 4, 10.0, "the four future parts pending")

    def publish_frame(sec: int) -> None:
        header = Header(stamp=Time(sec=sec), frame_id="camera")
        depth.publish(numpy_to_image(np.full((8, 8), 0.5, np.float32), "32FC1", header))
        info.publish(CameraInfo(header=header, width=8, height=8, k=[10.0, 0, 4, 0, 10.0, 4, 0, 0, 1]))
        msg = PoseStamped(header=header)
        msg.pose.orientation.w = 1.0
        pose.publish(msg)

    def frame_arrived(seconds=iter(range(100, 10_000))) -> bool:
        publish_frame(next(seconds))
        return camera.latest() is not None

    wait_for(frame_arrived, 10.0, "a real frame after the future-stamped parts")
    assert camera.latest().stamp[0] < 2147483647 and camera.latest().depth.shape == (8, 8)


def test_the_executor_takes_the_camera_only_for_a_point_cloud_scene(graph) -> None:
    from gravmad_nodes.executor_node import ExecutorNode

    executor = graph.add(ExecutorNode(context=graph.context, parameter_overrides=[
        Parameter("scene_source", value="none")]))
    probe = graph.node("probe")
    depth = "/camera/aligned_depth_to_color/image_raw"
    assert executor._camera is None and probe.count_subscribers(depth) == 0
    assert executor.set_parameters([Parameter("scene_source", value="pointcloud")])[0].successful
    wait_for(lambda: probe.count_subscribers(depth) == 1, 10.0, "the executor's camera subscription")


def test_a_frame_whose_pixels_fail_is_reported_when_used_and_passed_over(graph) -> None:
    """Pixels are decoded only for a consumer: a frame with NaN depth passes the layout checks on
    arrival, is reported when a wait decodes it, and the wait takes the next good frame."""
    import threading

    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo

    from gravmad_nodes.conversions import numpy_to_image
    from gravmad_nodes.inputs import CameraInput

    reports: list[str] = []
    camera = CameraInput(graph.node("reader"), "camera_nan", lambda text, **_: reports.append(text), rgb=False)
    probe = graph.node("publisher")
    pubs = [probe.create_publisher(t, f"/camera_nan/{name}", qos_profile_sensor_data) for t, name in
            ((Image, "aligned_depth_to_color/image_raw"), (CameraInfo, "aligned_depth_to_color/camera_info"),
             (PoseStamped, "pose"))]
    wait_for(lambda: all(p.get_subscription_count() for p in pubs), 10.0, "the camera subscriptions")

    def publish_frame(sec: int, depth: float) -> None:
        header = Header(stamp=Time(sec=sec), frame_id="camera")
        pose = PoseStamped(header=header)
        pose.pose.orientation.w = 1.0
        for pub, msg in zip(pubs, (numpy_to_image(np.full((8, 8), depth, np.float32), "32FC1", header),
                                   CameraInfo(header=header, width=8, height=8, k=[10.0, 0, 4, 0, 10.0, 4, 0, 0, 1]),
                                   pose)):
            pub.publish(msg)

    seconds = iter(range(100, 10_000))
    wait_for(lambda: publish_frame(next(seconds), math.nan) or camera._latest.get() is not None, 10.0, "a NaN frame")
    assert not reports  # its layout is right: nothing decoded, nothing said yet
    got: list = []
    waiter = threading.Thread(target=lambda: got.append(camera.wait(after=0.0, timeout=10.0)))
    waiter.start()
    wait_for(lambda: any("non-finite" in r for r in reports), 10.0, "the NaN frame's report")
    wait_for(lambda: publish_frame(next(seconds), 0.5) or got, 10.0, "a good frame")
    waiter.join()
    assert float(got[0].depth.mean()) == 0.5


def test_a_joint_state_stamped_since_the_request_is_fresh_one_from_the_future_is_not(graph) -> None:
    import time

    from builtin_interfaces.msg import Time
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from gravmad_nodes.inputs import JOINT_NAMES, InputTimeout, JointInput

    reader = graph.node("reader")
    joints = JointInput(reader, lambda *a, **k: None)
    pub = graph.node("publisher").create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
    wait_for(pub.get_subscription_count, 10.0, "the joint state subscription")

    def publish(stamp_ns: int, position: float) -> None:
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        pub.publish(JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec)), name=list(JOINT_NAMES),
                               position=[position] * len(JOINT_NAMES), velocity=[0.0] * len(JOINT_NAMES)))

    asked_ns = reader.get_clock().now().nanoseconds
    publish(asked_ns, 0.1)  # the state at the moment of asking: the bridge's tick, with /clock
    wait_for(lambda: joints.latest() is not None and joints.latest().positions[0] == 0.1, 10.0, "the joint state")
    later = time.monotonic()  # received before this: fresh by its stamp only, and no other comes
    assert joints.wait(later, 0.5, stamp_ns=asked_ns).positions[0] == 0.1
    with pytest.raises(InputTimeout):
        joints.wait(later, 0.5, stamp_ns=asked_ns + 1)  # asked after it was stamped: the next one is due
    publish(2147483647 * 1_000_000_000, 0.2)  # from the year 2038: not the world's time
    wait_for(lambda: joints.latest().positions[0] == 0.2, 10.0, "the future-stamped joint state")
    with pytest.raises(InputTimeout):
        joints.wait(time.monotonic(), 0.5, stamp_ns=reader.get_clock().now().nanoseconds)


def test_a_wait_for_a_newer_joint_state_wakes_when_it_arrives(graph) -> None:
    import threading
    import time

    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from gravmad_nodes.inputs import JOINT_NAMES, JointInput

    joints = JointInput(graph.node("reader"), lambda *a, **k: None)
    pub = graph.node("publisher").create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
    wait_for(pub.get_subscription_count, 10.0, "the joint state subscription")

    def publish(position: float) -> None:
        pub.publish(JointState(name=list(JOINT_NAMES), position=[position] * len(JOINT_NAMES),
                               velocity=[0.0] * len(JOINT_NAMES)))

    publish(0.1)
    wait_for(lambda: joints.latest() is not None, 10.0, "the joint state")
    seen = joints.latest()
    t0 = time.monotonic()
    threading.Timer(0.2, publish, (0.2,)).start()
    joints.wait_newer(seen, 30.0)  # the executor's poll: woken by the state, not by its timeout
    assert time.monotonic() - t0 < 15.0 and joints.latest().positions[0] == 0.2
    seen, t0 = joints.latest(), time.monotonic()
    joints.wait_newer(seen, 0.2)  # nothing newer: back after the timeout
    assert time.monotonic() - t0 >= 0.15 and joints.latest() is seen


@pytest.mark.parametrize("name, value", [("arrival_timeout_s", math.inf), ("planning_time_s", 1e308),
                                         ("input_timeout_s", math.nan), ("gripper_timeout_s", 0.0),
                                         # the fuzzer's: accepted, they left the executor unable to move
                                         ("velocity_scale", 1e-300), ("goal_tolerance_rad", 1e-300),
                                         ("voxel_size", 1e-300), ("stall_timeout_s", 1e-300)])
def test_the_executor_refuses_time_limits_that_never_end(graph, name, value) -> None:
    from gravmad_nodes.executor_node import ExecutorNode

    with pytest.raises(ValueError, match=f"{name} must be in"):
        ExecutorNode(context=graph.context, parameter_overrides=[Parameter(name, value=value)])
    executor = graph.add(ExecutorNode(context=graph.context))
    (result,) = executor.set_parameters([Parameter(name, value=value)])
    assert not result.successful and name in result.reason
    assert executor.get_parameter(name).value not in (value,) and math.isfinite(executor.get_parameter(name).value)


@pytest.mark.parametrize("name, value", [("service_timeout_s", 1e-300), ("execute_timeout_s", 0.5),
                                         ("input_timeout_s", 1e-300), ("service_timeout_s", math.inf),
                                         ("max_steps", 10**12), ("max_steps", 0)])
def test_the_policy_refuses_deadlines_too_short_or_endless(graph, name, value) -> None:
    # The fuzzer's service_timeout_s = 1e-300 was accepted: the next episode failed at once; its
    # max_steps = 1e12 was accepted too: an episode that does not succeed would run for ever.
    from gravmad_nodes.policy_node import PolicyNode

    with pytest.raises(ValueError, match=f"{name} must be in"):
        PolicyNode(context=graph.context, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.parametrize("make, name, value", [
    (DetectorNode, "input_timeout_s", math.inf), (GravMapNode, "input_timeout_s", 1e9),
    (SimBridgeNode, "camera_rate_hz", 1e-12), (SimBridgeNode, "joint_state_rate_hz", 1e-12),
])
def test_parameters_that_would_stop_a_node_are_refused(graph, make, name, value) -> None:
    with pytest.raises(ValueError, match=name):
        make(context=graph.context, parameter_overrides=[Parameter(name, value=value)])
    node = graph.add(make(context=graph.context))
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful and name in result.reason


def test_hostile_obstacle_markers_are_refused_whole() -> None:
    from visualization_msgs.msg import Marker, MarkerArray

    from gravmad_nodes.conversions import markers_to_obstacles

    def cube(**changes) -> Marker:
        m = Marker(ns="grill", type=Marker.CUBE)
        m.scale.x = m.scale.y = m.scale.z = 0.1
        m.pose.position.x, m.pose.orientation.w = 0.5, 1.0
        for path, value in changes.items():
            obj, field = m, path.split("__")
            for name in field[:-1]:
                obj = getattr(obj, name)
            setattr(obj, field[-1], value)
        return m

    (good,) = markers_to_obstacles(MarkerArray(markers=[cube()]))
    assert good.shape == "box" and good.size == (0.05, 0.05, 0.05) and good.position == (0.5, 0.0, 0.0)
    for changes, message in (({"scale__x": math.nan}, "scale has non-finite"), ({"scale__y": -0.1}, "must be in"),
                             ({"scale__z": 1e9}, "must be in"), ({"pose__position__x": math.inf}, "position"),
                             ({"pose__orientation__w": 0.0}, "not a unit quaternion")):
        with pytest.raises(ValueError, match=message):
            markers_to_obstacles(MarkerArray(markers=[cube(), cube(**changes)]))
    with pytest.raises(ValueError, match="at most"):
        markers_to_obstacles(MarkerArray(markers=[cube()] * 1001))


def test_a_ground_truth_with_a_nan_table_is_ignored(graph) -> None:
    graph.add(DetectorNode(context=graph.context, parameter_overrides=[Parameter("input_timeout_s", value=0.5)]))
    probe = graph.node("probe")
    status: list[str] = []
    probe.create_subscription(String, "/detector/status", lambda m: status.append(m.data), LATCHED)
    truth = probe.create_publisher(SceneContext, "/sim_bridge/ground_truth", LATCHED)
    truth.publish(SceneContext(table_height=math.nan))
    wait_for(lambda: any("table_height nan is not finite" in s for s in status), 10.0, "the refusal on ~/status")
    detect = probe.create_client(Detect, "detect")
    assert detect.wait_for_service(timeout_sec=20.0)
    answer = call(detect, Detect.Request(instruction="push the red button"), 20.0, "the answer")
    assert not answer.success and "no ground truth" in answer.message


def test_a_burst_of_goals_is_answered_every_one(graph) -> None:
    """One goal runs, held waiting for a joint state that the test sends only after the burst:
    each of the 39 goals sent meanwhile is refused as busy, none is lost, however slow the
    machine (a goal that failed at once let a slow machine accept the next ones in turn)."""
    from gravmad_nodes.action_client import ActionClient
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from gravmad_interfaces.action import ExecuteKeypose
    from gravmad_nodes.executor_node import ExecutorNode
    from gravmad_nodes.inputs import JOINT_NAMES
    from gravmad_nodes.qos import ACTION_QOS_ARGS

    graph.add(ExecutorNode(context=graph.context, parameter_overrides=[
        Parameter("input_timeout_s", value=30.0), Parameter("scene_source", value="ground_truth")]))
    client = graph.node("burst")
    action = ActionClient(client, ExecuteKeypose, "execute_keypose", **ACTION_QOS_ARGS)
    joints = client.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
    assert action.wait_for_server(timeout_sec=20.0)
    goal = ExecuteKeypose.Goal()
    goal.target.pose.position.x, goal.target.pose.position.z = 0.4, 0.3
    goal.target.pose.orientation.x, goal.target.pose.orientation.w = 1.0, 0.0  # top-down
    running = send_goal(action, goal, 20.0, "the first goal's answer")
    assert running.accepted
    futures = [action.send_goal_async(goal) for _ in range(39)]
    wait_for(lambda: all(f.done() for f in futures), 25.0, "an answer to each of 39 goals")
    assert not any(f.result().accepted for f in futures)  # one at a time: refused as busy
    result = running.get_result_async()
    state = JointState(name=list(JOINT_NAMES), position=[0.0] * len(JOINT_NAMES), velocity=[0.0] * len(JOINT_NAMES))
    wait_for(lambda: result.done() or joints.publish(state), 20.0, "the first goal's end")
    assert "no ground-truth obstacles" in result.result().result.message  # it went on once the arm was seen
