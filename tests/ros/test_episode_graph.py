"""The whole graph over DDS, each node in its own process (real rclpy, PyBullet, Fast DDS), with
an untrained tiny checkpoint: an episode runs end to end, and faults leave the graph standing.

One graph serves the module (start-up dominates on two cores). The tests run in file order:
each ends with the graph healthy, which the next one relies on; the last stops it cleanly.
Outcomes checked throughout: no other node dies, the arm does not move on bad input, the
status topics say what happened, and the next instruction is handled.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ros_helpers import Graph, call, make_tiny_checkpoint, wait_for, wait_future
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from gravmad_core.gravmap import COLUMNS
from gravmad_core.motion import panda
from gravmad_interfaces.action import RunEpisode
from gravmad_interfaces.msg import DetectedObject, SceneContext
from gravmad_interfaces.srv import ResetTask
from gravmad_nodes.action_client import ActionClient
from gravmad_nodes.bringup import GRAPHS, node_command, sim_time_params
from gravmad_nodes.conversions import joint_arrays
from gravmad_nodes.episode_client import run_one_episode
from sim_bridge.tasks import task_class

TASK, VARIATION, SEED = "push_button_light", 0, 3
INSTRUCTION = "press the button whose color matches the light"  # plans in every scene of the task
NODES = GRAPHS["sim"]
STATUS_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Processes:
    """The graph's node processes, each started as gravmad-bringup starts it; restartable."""

    def __init__(self, params: dict[str, list[str]], logs: Path) -> None:
        self.params, self.logs = params, logs
        self.procs: dict[str, subprocess.Popen] = {}
        self.restarts: dict[str, int] = {}

    def start(self, name: str) -> None:
        n = self.restarts.setdefault(name, 0)
        with open(self.logs / f"{name}.{n}.log", "wb") as out:
            params = [*sim_time_params(name, NODES), *self.params.get(name, [])]
            self.procs[name] = subprocess.Popen(node_command(name, None, params), stdout=out,
                                                stderr=subprocess.STDOUT, env={**os.environ, "PYTHONFAULTHANDLER": "1"})
        self.restarts[name] = n + 1

    def kill(self, name: str) -> None:
        self.procs[name].kill()
        self.procs[name].wait()

    def log(self, name: str) -> str:
        return "\n".join(p.read_text(errors="replace") for p in sorted(self.logs.glob(f"{name}.*.log")))

    def assert_alive(self, *except_: str) -> None:
        for name, proc in self.procs.items():
            if name not in except_:
                assert proc.poll() is None, f"{name} died:\n{self.log(name)[-3000:]}"


class Client:
    """The test's own node: action client, instruction publisher, and what it has seen."""

    def __init__(self, graph: Graph) -> None:
        self.node = graph.node("episode_test")
        self.status: dict[str, list[str]] = {n: [] for n in NODES}
        for name in NODES:
            self.node.create_subscription(String, f"/{name}/status",
                                          lambda m, name=name: self.status[name].append(m.data), STATUS_QOS)
        self.results: list[RunEpisode.Result] = []
        self.node.create_subscription(RunEpisode.Result, "/policy/episode_result", self.results.append, STATUS_QOS)
        self.joints: list[np.ndarray] = []
        self.node.create_subscription(JointState, "/joint_states", self._on_joints, 50)
        self.keyposes: list[PoseStamped] = []
        self.node.create_subscription(PoseStamped, "/policy/keypose", self.keyposes.append, 10)
        self.seen: dict[str, object] = {}
        for topic, msg_type in (("/gravmap/gravmap", PointCloud2), ("/detector/context_markers", MarkerArray),
                                ("/detector/som_image", Image)):
            self.node.create_subscription(msg_type, topic, lambda m, t=topic: self.seen.__setitem__(t, m), STATUS_QOS)
        # Latched as every instruction sender, and as deep as the burst below: a reliable writer that
        # keeps only its last sample drops the ones its reader has not acknowledged yet.
        latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.instruction = self.node.create_publisher(String, "/task_instruction", latched)
        self.action = ActionClient(self.node, RunEpisode, "run_episode")

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.joints.append(joint_arrays(msg, panda.ARM_JOINT_NAMES)[0])
        except ValueError:
            pass  # the malformed ones this module sends itself

    def say(self, text: str) -> None:
        self.instruction.publish(String(data=text))

    def next_result(self, after: int, timeout: float = 120.0) -> RunEpisode.Result:
        wait_for(lambda: len(self.results) > after, timeout, "an episode result on /policy/episode_result")
        return self.results[after]

    def status_with(self, node: str, text: str, timeout: float = 20.0) -> str:
        return wait_for(lambda: next((s for s in self.status[node] if text in s), None), timeout,
                        f"{text!r} on /{node}/status")

    def goal(self, max_steps: int, **feedback_to) -> tuple:
        goal = RunEpisode.Goal(instruction="", task=TASK, variation=VARIATION, seed=SEED, max_steps=max_steps)
        handle = wait_future(self.action.send_goal_async(goal, **feedback_to), 20.0, "goal acceptance")
        assert handle.accepted
        return handle

    def arm_still_during(self, seconds: float) -> None:
        """The arm holds its position for ``seconds`` (joint states keep arriving)."""
        n = len(self.joints)
        wait_for(lambda: len(self.joints) > n, 10.0, "joint states")
        q0 = self.joints[-1].copy()
        time.sleep(seconds)
        assert len(self.joints) > n + 5, "joint states stopped"
        assert np.max(np.abs(self.joints[-1] - q0)) < 0.005, "the arm moved"


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> str:
    return make_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny")


@pytest.fixture(scope="module")
def procs(tiny_checkpoint, tmp_path_factory):
    params = {
        "policy": [f"checkpoint:={tiny_checkpoint}", "sampling_steps:=2", "max_steps:=2", "execute_timeout_s:=60.0"],
        "gravmap": [f"checkpoint:={tiny_checkpoint}"],
    }
    p = Processes(params, tmp_path_factory.mktemp("logs"))
    for name in NODES:
        p.start(name)
    try:
        yield p
    finally:
        for proc in p.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.fixture(scope="module")
def client(procs):
    graph = Graph()
    try:
        c = Client(graph)
        wait_for(lambda: (procs.assert_alive(), c.action.server_is_ready() and c.joints
                          and all(any(s.startswith("ready") for s in c.status[n]) for n in NODES))[1],
                 180.0, "every node of the graph to report ready")
        # The task's scene, so that instructions on the topic (the scene as it is) can be planned.
        reset = c.node.create_client(ResetTask, "/sim_bridge/reset_task")
        assert call(reset, ResetTask.Request(task=TASK, variation=VARIATION, seed=SEED), 30.0,
                    "the reset").success
        yield c
    finally:
        graph.close()


def test_an_episode_runs_end_to_end_over_dds(procs, client) -> None:
    feedback: list[str] = []
    n = len(client.results)
    handle = client.goal(max_steps=2, feedback_callback=lambda f: feedback.append(f.feedback.stage))
    outcome = wait_future(handle.get_result_async(), 180.0, "the episode's result")
    result = outcome.result
    # An untrained policy: the plumbing is under test, not success.
    assert result.message == "success" or result.message == "step limit" or "unreachable" in result.message, \
        result.message
    assert 1 <= result.steps <= 2 and result.duration_s > 0
    stages = {t.stage: t for t in result.timings}
    assert {"reset", "detect", "plan", "gravmap", "gravmap_wait", "policy", "motion_planning",
            "execution"} <= set(stages)
    assert stages["gravmap"].count == stages["gravmap_wait"].count == stages["policy"].count == result.steps
    assert {"reset", "detect", "plan", "gravmap", "policy", "execute"} <= set(feedback), feedback
    assert client.next_result(n).message == result.message  # the same result on ~/episode_result
    assert client.keyposes and client.keyposes[-1].header.frame_id == "panda_link0"
    cloud = client.seen["/gravmap/gravmap"]
    assert [f.name for f in cloud.fields] == list(COLUMNS) and cloud.width == 1024
    markers = client.seen["/detector/context_markers"]
    assert any(m.type == m.TEXT_VIEW_FACING for m in markers.markers)
    assert client.seen["/detector/som_image"].encoding == "rgb8"
    client.status_with("planner", "planned")
    procs.assert_alive()


def test_bad_instructions_are_refused_and_the_arm_stays(procs, client) -> None:
    for text, reason in (("", "empty"), ("   \n", "empty"), ("x" * 1_000_000, "1000000 characters"),
                         ("push the \x1b[2J button", "control character U+001B")):
        client.say(text)
        client.status_with("policy", reason)
    client.arm_still_during(1.0)
    # Text that passes the checks but means nothing here: the planner refuses it, nothing moves.
    n = len(client.results)
    client.say("florp the wuzzle quickly")
    result = client.next_result(n)
    assert not result.success and result.message.startswith("plan refused"), result.message
    assert result.steps == 0
    client.status_with("planner", "error: plan refused")
    bad_goal = RunEpisode.Goal(instruction=INSTRUCTION, task=TASK, seed=-1)
    handle = wait_future(client.action.send_goal_async(bad_goal), 20.0, "goal acceptance")
    outcome = wait_future(handle.get_result_async(), 30.0, "the refused goal's result")
    assert outcome.status == GoalStatus.STATUS_ABORTED and outcome.result.message.startswith("refused: seed")
    client.arm_still_during(0.5)
    procs.assert_alive()


def test_a_new_instruction_preempts_the_running_episode(procs, client) -> None:
    feedback: list[str] = []
    handle = client.goal(max_steps=5, feedback_callback=lambda f: feedback.append(f.feedback.stage))
    wait_for(lambda: "gravmap" in feedback, 120.0, "the episode's loop to start")
    n = len(client.results)
    client.say(INSTRUCTION)
    outcome = wait_future(handle.get_result_async(), 60.0, "the preempted result")
    assert outcome.status == GoalStatus.STATUS_ABORTED
    assert outcome.result.message == "preempted by a new instruction", outcome.result.message
    # The new instruction runs next, on the scene as it is.
    first, second = client.next_result(n), client.next_result(n + 1)
    assert first.message == "preempted by a new instruction"
    assert "preempted" not in second.message and second.steps >= 1, second.message
    procs.assert_alive()


def test_a_burst_of_instructions_ends_every_one_with_a_result(procs, client) -> None:
    """Sent back to back, each instruction preempts the one before: every one ends with a result
    (none is overwritten unread), and the last runs on detectors not starved by the abandoned
    requests of the others."""
    n = len(client.results)
    for _ in range(20):
        client.say(INSTRUCTION)
    wait_for(lambda: len(client.results) >= n + 20, 180.0, "a result for each of 20 instructions")
    *preempted, last = client.results[n:n + 20]
    assert all(r.message.startswith("preempted by a new instruction") for r in preempted), \
        [r.message for r in preempted]
    assert "preempted" not in last.message and last.steps >= 1, last.message
    time.sleep(1.0)
    assert len(client.results) == n + 20, [r.message for r in client.results[n + 20:]]
    procs.assert_alive()


def _bad_inputs() -> list[tuple[str, type, object]]:
    """(topic, type, message) of malformed input for every input topic of the graph."""
    def image(encoding: str, w: int = 256, h: int = 256, step: int | None = None, size: int | None = None) -> Image:
        step = w * 3 if step is None else step
        return Image(height=h, width=w, encoding=encoding, step=step, data=bytes(step * h if size is None else size))

    nan_pose = PoseStamped()
    nan_pose.pose.position.x, nan_pose.pose.orientation.w = math.nan, 1.0
    info = CameraInfo(height=256, width=256, k=[0.0] * 9)
    good_info = CameraInfo(height=256, width=256, k=[221.0, 0, 128, 0, 221.0, 128, 0, 0, 1])
    good_pose = PoseStamped()
    good_pose.pose.orientation.w = 1.0
    depth_ok = image("32FC1", step=1024)
    gt = SceneContext(objects=[DetectedObject(name="button_red")])
    gt.objects[0].position.x = math.nan
    joints_short = JointState(name=list(panda.ARM_JOINT_NAMES), position=[0.0] * 3)
    joints_nan = JointState(name=[*panda.ARM_JOINT_NAMES, *panda.FINGER_JOINT_NAMES], position=[math.nan] * 9)
    arm = JointTrajectory(joint_names=list(panda.ARM_JOINT_NAMES),
                          points=[JointTrajectoryPoint(positions=[math.nan] * 7)])
    gripper = JointTrajectory(joint_names=list(panda.FINGER_JOINT_NAMES),
                              points=[JointTrajectoryPoint(positions=[0.5, 0.5])])
    frames = [  # (colour, depth, info, pose): one part wrong in each set
        (image("mono8", step=256), depth_ok, good_info, good_pose),
        (image("rgb8", w=128, h=128), depth_ok, good_info, good_pose),
        (image("rgb8"), image("rgb8"), good_info, good_pose),
        (image("rgb8"), image("32FC1", step=1024, size=100), good_info, good_pose),
        (image("rgb8"), depth_ok, info, good_pose),
        (image("rgb8"), depth_ok, good_info, nan_pose),
    ]
    out = []
    for frame in frames:
        out += list(zip(("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                         "/camera/aligned_depth_to_color/camera_info", "/camera/pose"),
                        (Image, Image, CameraInfo, PoseStamped), frame))
    out += [("/joint_states", JointState, joints_short), ("/joint_states", JointState, joints_nan),
            ("/sim_bridge/ground_truth", SceneContext, gt),
            ("/panda_arm_controller/joint_trajectory", JointTrajectory, arm),
            ("/panda_gripper_controller/joint_trajectory", JointTrajectory, gripper)]
    return out


def test_malformed_messages_on_every_input_topic(procs, client) -> None:
    bad = _bad_inputs()
    pubs = {}
    for topic, msg_type, _ in bad:
        qos = qos_profile_sensor_data if topic.startswith("/camera") else STATUS_QOS if "truth" in topic else 10
        pubs.setdefault(topic, client.node.create_publisher(msg_type, topic, qos))
    expected = {
        "policy": ["ignored a camera frame", "colour encoding 'mono8'", "differ", "ignored a joint state"],
        "gravmap": ["ignored a camera frame", "depth encoding 'rgb8'", "bytes"],
        "executor": ["ignored a camera frame", "invalid K", "ignored a joint state"],
        "detector": ["ignored a camera frame", "invalid pose", "ignored a joint state", "ignored the ground truth"],
        "sim_bridge": ["arm trajectory rejected", "gripper command rejected"],
    }

    def reported() -> bool:
        # Best effort and one-sided discovery: resend with fresh stamps until every node has said so.
        now = client.node.get_clock().now().nanoseconds
        for k, (topic, _, msg) in enumerate(bad):
            if hasattr(msg, "header"):  # one stamp per camera set: parts of two sets are never matched
                t = now + 1000 * (k // 4)
                msg.header.stamp = Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
            pubs[topic].publish(msg)
        time.sleep(0.2)
        return not missing()

    def missing() -> list[str]:
        return [f"{n}: {e}" for n, es in expected.items() for e in es if not any(e in s for s in client.status[n])]

    n = len(client.joints)
    deadline = time.monotonic() + 60.0
    while not reported() and time.monotonic() < deadline:
        pass
    assert not missing(), f"not reported: {missing()}"
    assert len(client.joints) > n
    client.arm_still_during(1.0)
    procs.assert_alive()
    # The graph still works: the next instruction runs an episode.
    n = len(client.results)
    client.say(INSTRUCTION)
    result = client.next_result(n)
    assert result.steps >= 1 or "unreachable" in result.message, result.message


def test_policy_node_killed_and_restarted_mid_episode(procs, client) -> None:
    n_keyposes = len(client.keyposes)
    client.say(INSTRUCTION)
    wait_for(lambda: len(client.keyposes) > n_keyposes, 120.0, "the episode's first keypose")
    # Killed while it waits for the keypose's execution, not in the burst of messages it writes
    # to this process right after the keypose. Once (CI) this process heard nothing of the
    # restarted policy; suspected, not reproduced (25 kills of a writer mid-stream here): Fast
    # DDS 2.14's shared-memory transport, which the LOCALHOST range forces, after a writer dies
    # mid-write (eProsima/Fast-DDS#5053, #5469).
    time.sleep(0.5)
    procs.kill("policy")
    time.sleep(2.0)
    procs.assert_alive("policy")
    n, n_status = len(client.results), len(client.status["policy"])
    procs.start("policy")
    # A restarted policy does not run the latched instruction of the killed one by itself.
    wait_for(lambda: any("ignored the latched instruction" in s for s in client.status["policy"][n_status:]),
             120.0, "the restarted policy ignoring the old instruction")
    n_keyposes = len(client.keyposes)
    client.arm_still_during(2.0)
    assert len(client.keyposes) == n_keyposes and len(client.results) == n
    client.say(INSTRUCTION)
    result = client.next_result(n)
    assert "preempted" not in result.message and result.steps >= 1, result.message
    procs.assert_alive()


def test_sim_bridge_restarted(procs, client) -> None:
    feedback: list[str] = []
    handle = client.goal(max_steps=5, feedback_callback=lambda f: feedback.append(f.feedback.stage))
    wait_for(lambda: "execute" in feedback, 120.0, "the episode's first execution")
    procs.kill("sim_bridge")
    outcome = wait_future(handle.get_result_async(), 120.0, "the episode's end without the bridge")
    assert not outcome.result.success and outcome.result.message, outcome.result.message
    procs.assert_alive("sim_bridge")
    client.status_with("policy", "error: episode failed")
    procs.start("sim_bridge")
    n = len(client.joints)
    wait_for(lambda: len(client.joints) > n + 10, 120.0, "joint states from the restarted bridge")
    outcome = wait_future(client.goal(max_steps=1).get_result_async(), 180.0, "an episode after the restart")
    assert outcome.result.steps == 1, outcome.result.message
    procs.assert_alive()


def test_executor_killed_mid_keypose(procs, client) -> None:
    feedback: list[str] = []
    handle = client.goal(max_steps=5, feedback_callback=lambda f: feedback.append(f.feedback.stage))
    wait_for(lambda: "execute" in feedback, 120.0, "the episode's first execution")
    procs.kill("executor")
    killed = time.monotonic()
    outcome = wait_future(handle.get_result_async(), 60.0, "the episode's end without the executor")
    # Ended because the server went away (DDS notices a killed participant within its 20 s
    # lease), or, killed between two keyposes, was not there for the next one; not by the 60 s
    # execute_timeout_s of this graph.
    assert time.monotonic() - killed < 40.0, outcome.result.message
    assert not outcome.result.success and ("went away" in outcome.result.message
                                           or "not available" in outcome.result.message), outcome.result.message
    procs.assert_alive("executor")
    procs.start("executor")
    outcome = wait_future(client.goal(max_steps=1).get_result_async(), 180.0, "an episode after the restart")
    assert outcome.result.steps == 1, outcome.result.message
    procs.assert_alive()


def test_bringup_episode_client_runs_the_task_to_the_end(procs, client, tmp_path) -> None:
    """What `gravmad-bringup --task` does once its graph is up: reset, instruction, result, GIF."""
    lines: list[str] = []
    gif = tmp_path / "front.gif"
    code = run_one_episode(None, TASK, VARIATION, SEED, True, gif, 180.0, lambda: True, lines.append)
    text = "\n".join(lines)
    assert code in (0, 1), text
    assert "[episode] instruction: '" in text, text
    assert "success: " in text and "policy" in text and gif.stat().st_size > 0, text
    # The bridge's reset told the task's step limit, and the policy got it.
    get = client.node.create_client(GetParameters, "/policy/get_parameters")
    (limit,) = call(get, GetParameters.Request(names=["max_steps"]), 30.0, "the policy's max_steps").values
    assert limit.integer_value == task_class(TASK).max_steps
    procs.assert_alive()


def test_graph_shuts_down_cleanly(procs, client) -> None:
    for proc in procs.procs.values():
        proc.send_signal(signal.SIGINT)
    for name, proc in procs.procs.items():
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # faulthandler writes every thread's stack to the log
            proc.wait()
            pytest.fail(f"{name} ignored SIGINT for 30 s:\n{procs.log(name)[-6000:]}")
        assert code == 0, f"{name}:\n{procs.log(name)[-3000:]}"
        assert "Traceback" not in procs.log(name), procs.log(name)[-3000:]
