"""One loop, two port sets: the same episodes through the in-process ports (`gravmad-sim eval`:
sim_bridge.evaluation.SimPorts) and through the policy node's ROS ports give the same sequence of
calls and the same results.

The episodes run in-process first, with every port answer recorded; then a replay node serves
the policy node (real rclpy, in this process) the recorded world over the graph's interfaces:
the camera and joint topics of each step, the detect, plan, make_gravmap and check_success
services and the execute_keypose action. Both sides run the same predictor from the same seed,
so the keyposes the policy node sends must be the ones recorded, step by step. The check is on
the calls and on the stop reasons the loop builds, never on what the physics happened to do.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ros_helpers import get_result, wait_for, wait_future
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String

from gravmad_core import episode
from gravmad_core.episode import EpisodePorts, MotionResult, RobotState
from gravmad_core.foundation.context import CameraView, Plan, SceneContext, SubGoal
from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.model.inference import KeyposePredictor, PredictedKeypose
from gravmad_core.motion import panda
from gravmad_interfaces.action import ExecuteKeypose, RunEpisode
from gravmad_interfaces.srv import CheckSuccess, Detect, MakeGravMap
from gravmad_interfaces.srv import Plan as PlanSrv
from gravmad_nodes.action_client import ActionClient
from gravmad_nodes.conversions import (camera_info_msg, context_to_msg, matrix_to_pose, numpy_to_image,
                                       sub_goal_from_msg, sub_goal_to_msg)
from gravmad_nodes.inputs import JOINT_NAMES
from gravmad_nodes.policy_node import HOLD_GAP, PolicyNode
from gravmad_nodes.qos import ACTION_QOS_ARGS

CHECKPOINT = str(Path(__file__).resolve().parents[2] / "models" / "gravmad_base4")
SAMPLING_STEPS = 2  # the shipped policy, sampled cheaply: the check is on equality, not on success
# task, variation, seed, step limit: here, a press that succeeds at once and a drawer pulled in four
# keyposes (two sub-goals), but any outcome serves: both sides must only agree
EPISODES = (("push_buttons", 0, 10_000, 3), ("open_drawer", 0, 10_000, 4))


@dataclass
class Recording:
    """One in-process episode: every port answer, the world's joints (9,) at each observation
    and after each motion, and the loop's calls in a form both sides can show."""

    instruction: str
    max_steps: int
    seed: int
    context: SceneContext | None = None
    plan: Plan | None = None
    views: list[CameraView] = field(default_factory=list)
    joints: list[np.ndarray] = field(default_factory=list)
    motions: list[tuple[MotionResult, np.ndarray]] = field(default_factory=list)
    checks: list[bool] = field(default_factory=list)
    calls: list[tuple] = field(default_factory=list)
    outcome: episode.EpisodeOutcome | None = None


def _joints(world) -> np.ndarray:
    state = world.robot.state()
    return np.concatenate([state.joint_positions, state.finger_positions])


class Recorder:
    """The in-process ports with each answer kept (the planner and policy wrapped alongside)."""

    def __init__(self, sim, planner: OfflinePlanner, policy: KeyposePredictor, rec: Recording) -> None:
        self.sim, self.planner, self.policy, self.rec = sim, planner, policy, rec
        self.name = planner.name

    def observe(self) -> tuple[CameraView, RobotState]:
        view, robot = self.sim.observe()
        self.rec.views.append(view)
        self.rec.joints.append(_joints(self.sim.world))
        return view, robot

    def detect(self, instruction: str) -> SceneContext:
        self.rec.calls.append(("detect", instruction))
        self.rec.context = self.sim.detect(instruction)
        return self.rec.context

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        self.rec.plan = self.planner.plan(instruction, context)
        self.rec.calls.append(("plan", instruction, len(self.rec.plan.subgoals)))
        return self.rec.plan

    def reset(self, seed: int) -> None:
        self.policy.reset(seed)

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        keypose = self.policy.next_keypose(view, robot, instruction, goal)
        self.rec.calls.append(("keypose", goal.position, keypose.position, keypose.quat_xyzw,
                               float(keypose.gripper_open > 0.5)))
        return keypose

    def execute(self, keypose: PredictedKeypose) -> MotionResult:
        moved = self.sim.execute(keypose)
        self.rec.motions.append((moved, _joints(self.sim.world)))
        self.rec.calls.append(("execute", moved.reached, moved.error))
        return moved

    def succeeded(self) -> bool:
        self.rec.checks.append(self.sim.succeeded())
        self.rec.calls.append(("check", self.rec.checks[-1]))
        return self.rec.checks[-1]


def record(task_name: str, variation: int, seed: int, max_steps: int, predictor: KeyposePredictor, world,
           runner) -> Recording:
    from sim_bridge.evaluation import SimPorts
    from sim_bridge.tasks import make_task

    task = make_task(task_name, world, variation, seed)
    rec = Recording(task.instruction, max_steps, seed)
    recorder = Recorder(SimPorts(task, runner, ManualDetector()), OfflinePlanner(), predictor, rec)
    ports = EpisodePorts(perception=recorder, context=recorder, planner=recorder, policy=recorder, motion=recorder,
                         success=recorder)
    rec.outcome = episode.run_episode(rec.instruction, max_steps, seed, ports)
    return rec


class Replay:
    """Serves a recording over the graph's interfaces and keeps the calls it receives. Observation
    k (camera and joints) is published until the k-th keypose has been executed; each frame is
    stamped with its observation's index, which the GravMap request must name."""

    def __init__(self, node) -> None:
        self.node = node
        self.lock = threading.Lock()
        self.rec: Recording | None = None
        self.k = 0
        self.calls: list[tuple] = []
        self.errors: list[str] = []
        self._checks: list[bool] = []
        self.goal: np.ndarray | None = None  # the sub-goal of the last GravMap request
        group = ReentrantCallbackGroup()
        node.create_service(Detect, "/detect", self.on_detect, callback_group=group)
        node.create_service(PlanSrv, "/plan", self.on_plan, callback_group=group)
        node.create_service(MakeGravMap, "/make_gravmap", self.on_gravmap, callback_group=group)
        node.create_service(CheckSuccess, "/sim_bridge/check_success", self.on_check, callback_group=group)
        ActionServer(node, ExecuteKeypose, "/execute_keypose", execute_callback=self.on_execute,
                     callback_group=group, **ACTION_QOS_ARGS)
        qos = qos_profile_sensor_data
        self.pubs = {"rgb": node.create_publisher(Image, "/camera/color/image_raw", qos),
                     "depth": node.create_publisher(Image, "/camera/aligned_depth_to_color/image_raw", qos),
                     "info": node.create_publisher(CameraInfo, "/camera/aligned_depth_to_color/camera_info", qos),
                     "pose": node.create_publisher(PoseStamped, "/camera/pose", qos),
                     "joints": node.create_publisher(JointState, "/joint_states", qos)}
        node.create_timer(0.2, self.publish, callback_group=group)

    def load(self, rec: Recording) -> None:
        with self.lock:
            self.rec, self.k, self.calls, self._checks = rec, 0, [], list(rec.checks)

    def publish(self) -> None:
        with self.lock:
            if self.rec is None or self.k >= len(self.rec.views):
                return
            view, joints, k = self.rec.views[self.k], self.rec.joints[self.k], self.k
        header = Header(frame_id="camera_optical")
        header.stamp.sec = 1000 + k  # names the observation
        self.pubs["rgb"].publish(numpy_to_image(view.rgb, "rgb8", header))
        self.pubs["depth"].publish(numpy_to_image(view.depth, "32FC1", header))
        self.pubs["info"].publish(camera_info_msg(view.K, view.depth.shape, header))
        self.pubs["pose"].publish(PoseStamped(header=header, pose=matrix_to_pose(view.T_base_cam)))
        self.pubs["joints"].publish(self.joint_state(joints))

    @staticmethod
    def joint_state(q: np.ndarray) -> JointState:
        return JointState(header=Header(frame_id="panda_link0"), name=list(JOINT_NAMES), position=q.tolist(),
                          velocity=[0.0] * len(JOINT_NAMES))

    def on_detect(self, request: Detect.Request, response: Detect.Response) -> Detect.Response:
        self.calls.append(("detect", request.instruction))
        response.success, response.message = True, "replayed"
        response.context = context_to_msg(self.rec.context, request.instruction, Header(frame_id="panda_link0"))
        return response

    def on_plan(self, request: PlanSrv.Request, response: PlanSrv.Response) -> PlanSrv.Response:
        self.calls.append(("plan", request.instruction, len(self.rec.plan.subgoals)))
        response.success, response.message = True, "replayed"
        response.sub_goals = [sub_goal_to_msg(g) for g in self.rec.plan.subgoals]
        return response

    def on_gravmap(self, request: MakeGravMap.Request, response: MakeGravMap.Response) -> MakeGravMap.Response:
        with self.lock:
            if request.scene_stamp.sec != 1000 + self.k:
                self.errors.append(f"step {self.k}: the GravMap of observation {request.scene_stamp.sec - 1000}")
        self.goal = sub_goal_from_msg(request.sub_goal).position
        response.success, response.message = True, "replayed"
        return response

    def on_execute(self, handle) -> ExecuteKeypose.Result:
        target = handle.request.target
        p, q = target.pose.position, target.pose.orientation
        self.calls.append(("keypose", self.goal, np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w]),
                           float(target.gripper_open)))
        with self.lock:
            if self.k >= len(self.rec.motions):
                self.errors.append(f"keypose {self.k} executed, {len(self.rec.motions)} recorded")
                handle.abort()
                return ExecuteKeypose.Result(message="not recorded")
            moved, q_after = self.rec.motions[self.k]
            self.k += 1
        # Frames of the observation before are on their way: let them land before the policy
        # node starts waiting for one newer than this answer.
        time.sleep(1.0)
        self.calls.append(("execute", moved.reached, moved.error))
        handle.succeed()
        result = ExecuteKeypose.Result(success=moved.reached, message=moved.error)
        if moved.reached:
            q_after = q_after.copy()
            if target.gripper_open < 0.5:
                # The graph reads holding from the finger widths, the simulator from its contacts:
                # the replay reports widths that say what the simulator said.
                q_after[panda.ARM_DOF:] = 2 * HOLD_GAP if moved.holding else 0.0
            else:
                assert not moved.holding, "held with the gripper open: no finger widths say that"
            result.final_state = self.joint_state(q_after)
        return result

    def on_check(self, request: CheckSuccess.Request, response: CheckSuccess.Response) -> CheckSuccess.Response:
        if not self._checks:
            self.errors.append("a success check more than recorded")
        response.task_loaded, response.success = True, bool(self._checks and self._checks.pop(0))
        self.calls.append(("check", response.success))
        return response


def same_calls(a: list[tuple], b: list[tuple]) -> bool:
    """Equal call by call; arrays within a micron (the graph's camera pose and the arm's pose pass
    through messages and forward kinematics; another seed moves the keyposes by 0.1 mm and more)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if len(x) != len(y) or x[0] != y[0]:
            return False
        for u, v in zip(x[1:], y[1:]):
            if isinstance(u, np.ndarray):
                if not np.allclose(u, v, rtol=0.0, atol=1e-6):
                    return False
            elif u != v:
                return False
    return True


@pytest.fixture(scope="module")
def recordings() -> list[Recording]:
    from sim_bridge.expert import ExpertRunner
    from sim_bridge.world.world import World

    predictor = KeyposePredictor.from_checkpoint(CHECKPOINT, SAMPLING_STEPS)
    world, runner = World(("front",)), ExpertRunner()
    try:
        return [record(*job, predictor, world, runner) for job in EPISODES]
    finally:
        world.close()
        runner.close()


def test_the_in_process_ports_and_the_graph_ports_make_the_same_calls(graph, recordings, tmp_path) -> None:
    """... and a record_dir that cannot be made (under a file) changes nothing but a status line."""
    replay = Replay(graph.node("replay_world"))
    (tmp_path / "a_file").write_text("")
    graph.add(PolicyNode(context=graph.context, parameter_overrides=[
        Parameter("checkpoint", value=CHECKPOINT), Parameter("sampling_steps", value=SAMPLING_STEPS),
        Parameter("input_timeout_s", value=30.0), Parameter("record_dir", value=str(tmp_path / "a_file" / "bags"))]))
    status: list[str] = []
    graph.node("replay_status").create_subscription(String, "/policy/status", lambda m: status.append(m.data),
                                                    QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                                                               durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = ActionClient(graph.node("replay_client"), RunEpisode, "run_episode")
    wait_for(client.server_is_ready, 60.0, "the policy node's run_episode")
    for rec in recordings:
        assert rec.outcome.steps >= 1, rec.outcome.reason  # an episode that reaches the loop
        replay.load(rec)
        time.sleep(1.0)  # the previous episode's last frames land before this one starts
        goal = RunEpisode.Goal(instruction=rec.instruction, seed=rec.seed, max_steps=rec.max_steps)
        handle = wait_future(client.send_goal_async(goal), 30.0, "goal acceptance")
        result = get_result(handle, 300.0, "the replayed episode").result
        assert not replay.errors, replay.errors
        assert (result.success, result.message, result.steps) == \
            (rec.outcome.success, rec.outcome.reason, rec.outcome.steps)
        assert same_calls(replay.calls, rec.calls), (replay.calls, rec.calls)
        stages = {t.stage: t.count for t in result.timings}
        assert stages["policy"] == stages["gravmap"] == rec.outcome.steps
    wait_for(lambda: sum("error: episode not recorded" in s for s in status) == len(recordings), 10.0,
             f"one 'not recorded' status an episode: {status}")
