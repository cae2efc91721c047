"""The policy node: the orchestrator of an episode (`ros2 run gravmad_nodes policy_node`).

An instruction on /task_instruction (std_msgs/String, reliable, transient local) or a
`run_episode` action goal starts an episode: the core's episode loop (gravmad_core.episode),
the one `gravmad-sim eval` runs in-process, here over ROS ports (`GraphPorts`):

    [reset the simulated task] -> detect -> plan -> until done or the step limit:
        GravMap of the current sub-goal -> the policy's next keypose (KeyposePredictor on the
        latest front-camera frame and joint state) -> execute_keypose -> progress tracking
        -> check success (the sim bridge's service; without it: the plan's last sub-goal reached)

A new instruction (or goal) in the middle of an episode preempts it: the running episode
stops at once (an executing keypose is cancelled, the arm holds where it is) and ends with
"preempted by a new instruction"; then the new one starts. Instructions that fail the text
checks (empty, oversized, control characters) are refused on ~/status and preempt nothing.
Every episode's result (RunEpisode.Result: success, reason, steps, per-stage timings) goes to
~/episode_result and ~/status; each predicted keypose to ~/keypose.

The episodes run on a worker thread of their own, never on the executor's threads: inference is
heavy, and the service and action calls it makes are answered through the executor meanwhile.
"""

from __future__ import annotations

import re
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future as CallResult
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.client import Client
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_msgs.msg import Header, String

from gravmad_core.episode import (EpisodeEnded, EpisodeOutcome, EpisodePorts, MotionResult, RobotState, run_episode,
                                  timed)
from gravmad_core.foundation import CameraView, DetectionError, Plan, SceneContext, SubGoal
from gravmad_core.foundation.instruction import InstructionError, check_instruction
from gravmad_core.model.checkpoint import CheckpointError
from gravmad_core.model.inference import KeyposePredictor, PredictedKeypose
from gravmad_core.motion import panda
from gravmad_core.motion.collision import CollisionChecker
from gravmad_interfaces.action import ExecuteKeypose, RunEpisode
from gravmad_interfaces.msg import Keypose, StageTiming
from gravmad_interfaces.msg import SceneContext as SceneContextMsg
from gravmad_interfaces.srv import CheckSuccess, Detect, MakeGravMap, ResetTask
from gravmad_interfaces.srv import Plan as PlanSrv

from .action_client import ActionClient
from .conversions import (context_from_msg, context_to_msg, joint_arrays, scene_stamp_ns, sub_goal_from_msg,
                          sub_goal_to_msg)
from .inputs import JOINT_NAMES, CameraFrame, CameraInput, InputTimeout, JointInput, JointSample
from .node_main import BoundedMultiThreadedExecutor, run_node
from .parameters import INPUT_TIMEOUT_RANGE, check_ranges
from .qos import ACTION_QOS_ARGS, EPISODE_RESULT_QOS, INSTRUCTION_QOS
from .service_call import CallFailed, call_service
from .status import StatusReporter

# Fingers at least this wide (m each) after a close command hold something: the joint-state
# form of sim_bridge.foundation_glue.is_holding, which `gravmad-sim eval` asks the simulator.
HOLD_GAP = 0.002
OPEN_WIDTH = 0.9 * panda.FINGER_MAX  # m per finger: wider counts as open
STALE_MARGIN_NS = 1_000_000_000  # clocks of the publisher's and this machine may differ by this much
SERVER_GONE_S = 2.0  # s without the action server in the graph: it is gone, not late
# Fast DDS may drop a response just after discovery (rmw_fastrtps#704; action_client.py keeps the
# ones rclpy#1123 dropped): the result is asked for again after this long unanswered (the server
# keeps it, so asking twice is harmless).
ASK_AGAIN_S = 3.0
MAX_STEPS = 1000  # keyposes an episode may take at most (the tasks' limits are under 30): 1e12 ran for ever
_RANGES = {"service_timeout_s": (1.0, 300.0), "execute_timeout_s": (1.0, 600.0), "input_timeout_s": INPUT_TIMEOUT_RANGE,
           "max_steps": (0, MAX_STEPS)}


@dataclass(eq=False)
class Episode:
    """One request: an instruction (topic) or a run_episode goal."""

    instruction: str
    task: str = ""
    variation: int = 0
    seed: int = 0
    max_steps: int = 0
    goal_handle: ServerGoalHandle | None = None
    stop_reason: str | None = None  # set by a preemption, a cancel or the shutdown
    done: threading.Event = field(default_factory=threading.Event)
    result: RunEpisode.Result | None = None


class PolicyNode(Node):
    """Runs one episode at a time on its worker thread; a new request preempts the running one."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("policy", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)

        def described(text: str, ro: bool = False) -> ParameterDescriptor:
            return ParameterDescriptor(description=text, read_only=ro)

        self.declare_parameter("checkpoint", "models/gravmad_base12", described("policy checkpoint folder", True))
        self.declare_parameter("sampling_steps", 0, described("diffusion steps; 0 = the checkpoint's fast setting", True))
        self.declare_parameter("seed", 0, described("policy sampling seed; each episode uses seed + its own seed"))
        self.declare_parameter("max_steps", 25, described("keypose limit of an episode without a task (topic)"))
        self.declare_parameter("camera_namespace", "camera", read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("reset_service", "/sim_bridge/reset_task", read_only)
        self.declare_parameter("check_success_service", "/sim_bridge/check_success", described(
            "'' = no success service: an episode is done when the plan's last sub-goal is reached", True))
        self.declare_parameter("service_timeout_s", 30.0, described("detect, plan, GravMap, reset: answer deadline"))
        self.declare_parameter("execute_timeout_s", 120.0, described("one keypose's execution deadline"))
        self.declare_parameter("input_timeout_s", 2.0, described("s to wait for a fresh camera frame / joint state"))
        self.declare_parameter("record_dir", "", described(
            "a folder: each episode's traffic (every visible topic) into a bag of its own there; '' = none", True))
        self.add_on_set_parameters_callback(self._validate_parameters)
        check = self._validate_parameters([self.get_parameter(n) for n in ("seed", *_RANGES)])
        if not check.successful:
            raise ValueError(check.reason)
        checkpoint = self.get_parameter("checkpoint").value
        try:
            self._predictor = KeyposePredictor.from_checkpoint(checkpoint, self.get_parameter("sampling_steps").value or None)
        except (CheckpointError, KeyError) as e:
            raise ValueError(f"checkpoint {checkpoint!r}: {e}") from None
        self._kinematics = CollisionChecker()  # forward kinematics of the measured joints only

        self._report = StatusReporter(self)
        self._camera = CameraInput(self, self.get_parameter("camera_namespace").value, self._report)
        self._joints = JointInput(self, self._report)
        self._started_ns = time.time_ns()
        self.create_subscription(String, "/task_instruction", self.on_instruction, INSTRUCTION_QOS,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        calls = ReentrantCallbackGroup()  # answers arrive while the worker waits for them
        self._detect = self.create_client(Detect, "detect", callback_group=calls)
        self._plan = self.create_client(PlanSrv, "plan", callback_group=calls)
        self._gravmap = self.create_client(MakeGravMap, "make_gravmap", callback_group=calls)
        # The GravMap node's call runs here, beside the policy's inference (GraphPorts.make).
        self._background_calls = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gravmap_call")
        self._reset = self.create_client(ResetTask, self.get_parameter("reset_service").value, callback_group=calls)
        check_name = self.get_parameter("check_success_service").value
        self._check = self.create_client(CheckSuccess, check_name, callback_group=calls) if check_name else None
        self._executor_client = ActionClient(self, ExecuteKeypose, "execute_keypose", callback_group=calls,
                                             **ACTION_QOS_ARGS)
        self._keypose_pub = self.create_publisher(PoseStamped, "~/keypose", 10)
        self._result_pub = self.create_publisher(RunEpisode.Result, "~/episode_result", EPISODE_RESULT_QOS)
        self._server = ActionServer(self, RunEpisode, "run_episode", execute_callback=self.execute_goal,
                                    cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=calls,
                                    **ACTION_QOS_ARGS)

        self._recorded = 0  # episodes recorded so far: numbers the bags
        self._queue: deque[Episode] = deque()
        self._current: Episode | None = None
        self._cond = threading.Condition()
        self._closing = False
        self._worker = threading.Thread(target=self._work, name="episodes", daemon=True)
        self._worker.start()
        self._report(f"ready: checkpoint {checkpoint}")

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "seed" and param.value < 0:
                return SetParametersResult(successful=False, reason=f"{param.name} out of range: {param.value}")
        return check_ranges(params, _RANGES)

    # -- requests ---------------------------------------------------------------------------
    def on_instruction(self, msg: String, info: dict) -> None:
        # The topic is latched, so a (re)started node receives the last instruction of an earlier
        # run: acting on it would move the arm on a scene it was not meant for.
        if info["source_timestamp"] < self._started_ns - STALE_MARGIN_NS:
            self._report("ignored the latched instruction sent before this node started: publish it again "
                         f"to run it ({msg.data[:80]!r})")
            return
        try:
            check_instruction(msg.data)
        except InstructionError as e:
            self._report(f"error: instruction refused, nothing started or stopped: {e}")
            return
        self._submit(Episode(msg.data))

    def execute_goal(self, goal_handle: ServerGoalHandle) -> RunEpisode.Result:
        g = goal_handle.request
        episode = Episode(g.instruction, g.task, g.variation, g.seed, g.max_steps, goal_handle)
        self._submit(episode)
        while not episode.done.wait(0.05):
            if goal_handle.is_cancel_requested and episode.stop_reason is None:
                episode.stop_reason = "canceled"
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif episode.result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return episode.result

    def _submit(self, episode: Episode) -> None:
        with self._cond:
            for earlier in (self._current, *self._queue):
                if earlier is not None and earlier.stop_reason is None:
                    earlier.stop_reason = "preempted by a new instruction"
            self._queue.append(episode)
            self._cond.notify_all()

    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if self._closing:
                    for episode in self._queue:
                        episode.result = RunEpisode.Result(message="the policy node shut down")
                        episode.done.set()
                    return
                self._current = episode = self._queue.popleft()
            episode.result = r = self._run(episode)
            with self._cond:
                self._current = None
            stages = ", ".join(f"{t.stage} {t.seconds:.2f} s" for t in r.timings)
            try:
                self._result_pub.publish(r)
                self._report(("done: " if r.success else "error: episode failed: ")
                             + f"{r.message} ({r.steps} steps, {r.duration_s:.1f} s; {stages})")
            except RCLError:  # Ctrl-C shut the context down under the episode: nothing to publish to (seen in CI)
                if self.context.ok():
                    raise
            finally:
                episode.done.set()

    # -- one episode ------------------------------------------------------------------------
    def _run(self, episode: Episode) -> RunEpisode.Result:
        result = RunEpisode.Result()
        timings: dict[str, list[float]] = {}
        start = time.monotonic()
        try:
            if episode.stop_reason is not None:
                raise EpisodeEnded(f"{episode.stop_reason} before it started")
            with self._recording(episode):
                outcome = self._episode(episode, timings)
            result.success, result.message, result.steps = outcome.success, outcome.reason, outcome.steps
            timings.update(outcome.timings)
        except EpisodeEnded as e:
            result.success, result.message = False, str(e)
        except Exception as e:  # a bug must end the episode with a reason, not kill the worker
            self.get_logger().error(f"internal error: {e!r}\n{traceback.format_exc()}")
            result.success, result.message = False, f"internal error: {e!r}"
        result.duration_s = time.monotonic() - start
        result.timings = [StageTiming(stage=s, seconds=sum(v), count=len(v)) for s, v in timings.items()]
        return result

    @contextmanager
    def _recording(self, episode: Episode) -> Iterator[None]:
        """With record_dir set: a recorder node in this process, on this node's executor, writes
        every topic into <record_dir>/<date-time>-<number>-<task>.mcap while the episode runs.
        A bag that cannot be written is reported once; the episode runs all the same."""
        folder = self.get_parameter("record_dir").value
        if not folder:
            yield
            return
        from .recorder_node import RecorderNode  # mcap and rosbags load only when recording

        self._recorded += 1
        task = episode.task if re.fullmatch(r"[a-z0-9_]{1,64}", episode.task) else "instruction"
        bag = Path(folder) / f"{time.strftime('%Y%m%d-%H%M%S')}-{self._recorded:04d}-{task}.mcap"
        try:
            bag.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            self._report(f"error: episode not recorded: {e}")
            yield
            return
        recorder = RecorderNode("policy_recorder", context=self.context,
                                parameter_overrides=[Parameter("output", value=str(bag))])
        self.executor.add_node(recorder)
        try:
            yield
        finally:
            self.executor.remove_node(recorder)
            line = recorder.close_bag()
            recorder.destroy_node()
            if recorder.failure:
                self._report(f"error: episode not recorded: {recorder.failure}")
            elif line:
                self._report(f"recorded the episode: {line}")

    def _episode(self, episode: Episode, timings: dict[str, list[float]]) -> EpisodeOutcome:
        """The request's checks and the simulated task's reset, then the core's episode loop."""
        if episode.seed < 0 or not 0 <= episode.max_steps <= MAX_STEPS:
            raise EpisodeEnded(f"refused: seed must be >= 0 and max_steps in 0..{MAX_STEPS}, got {episode.seed} and "
                               f"{episode.max_steps}")
        instruction, max_steps = episode.instruction, episode.max_steps or self.get_parameter("max_steps").value
        scene: Time | None = None  # the reset's stamp: frames stamped from it on show the new scene
        if episode.task:
            if instruction:  # refused before anything moves
                _checked(instruction)
            self._feedback(episode, "reset")
            with timed(timings, "reset"):
                reset = self._call(self._reset, ResetTask.Request(task=episode.task, variation=episode.variation,
                                                                  seed=episode.seed), episode)
            if not reset.success:
                raise EpisodeEnded(f"reset refused: {reset.message}")
            instruction, max_steps = instruction or reset.instruction, episode.max_steps or reset.max_steps
            scene = reset.stamp
        instruction = _checked(instruction)
        self._report(f"episode: {instruction!r}" + (f" on {episode.task} variation {episode.variation} seed "
                                                      f"{episode.seed}" if episode.task else ""))
        graph = GraphPorts(self, episode, scene)
        check = self._check is not None and self._check.wait_for_service(timeout_sec=1.0)
        ports = EpisodePorts(perception=graph, context=graph, planner=graph, policy=self._predictor, motion=graph,
                             success=graph if check else None, gravmap=graph)

        def on_stage(stage: str, step: int, sub_goal: int, keypose: PredictedKeypose | None) -> None:
            self._feedback(episode, stage, step, sub_goal, None if keypose is None else graph.target(keypose))

        return run_episode(instruction, max_steps, self.get_parameter("seed").value + episode.seed, ports, on_stage)

    def _keypose(self, predicted: PredictedKeypose, stamp: Time) -> Keypose:
        """The keypose message, stamped with the camera frame it was predicted from."""
        target = Keypose(header=Header(stamp=stamp, frame_id=self.get_parameter("base_frame").value),
                         gripper_open=1.0 if predicted.gripper_open > 0.5 else 0.0,
                         motion=Keypose.MOTION_LINEAR if predicted.motion == "linear" else Keypose.MOTION_PLAN,
                         ignore_collisions=predicted.ignore_collisions)
        p, q = target.pose.position, target.pose.orientation
        p.x, p.y, p.z = (float(v) for v in predicted.position)
        q.x, q.y, q.z, q.w = (float(v) for v in predicted.quat_xyzw)
        return target

    def _succeeded(self, episode: Episode) -> bool:
        answer = self._call(self._check, CheckSuccess.Request(), episode)
        if not answer.task_loaded:
            raise EpisodeEnded(f"success check: {answer.message}")
        return answer.success

    def _feedback(self, episode: Episode, stage: str, step: int = 0, sub_goal: int = 0,
                  keypose: Keypose | None = None) -> None:
        if episode.goal_handle is not None:
            episode.goal_handle.publish_feedback(RunEpisode.Feedback(
                stage=stage, step=step, sub_goal_index=sub_goal, keypose=keypose or Keypose()))

    def _fresh(self, source: CameraInput | JointInput, since: float, episode: Episode,
               stamp_ns: int | None) -> CameraFrame | JointSample:
        """The first input received after ``since`` or stamped at or after ``stamp_ns``; EpisodeEnded
        on timeout or when the episode is stopped."""
        try:
            return source.wait(since, self.get_parameter("input_timeout_s").value,
                               stop=lambda: episode.stop_reason is not None, stamp_ns=stamp_ns)
        except InputTimeout as e:
            raise EpisodeEnded(episode.stop_reason or str(e)) from None

    # -- calls ------------------------------------------------------------------------------
    def _wait(self, future: Future, timeout: float, episode: Episode, what: str,
              server_ready: Callable[[], bool] | None = None, ask_again: Callable[[], Future] | None = None) -> Any:
        """The future's result; EpisodeEnded on timeout, when the episode is stopped, or when
        ``server_ready()`` has been False for SERVER_GONE_S (the server's node died).
        ``ask_again``: a request that is harmless to repeat, sent again every ASK_AGAIN_S while
        unanswered (the first answer counts)."""
        done = threading.Event()
        futures = [future]
        future.add_done_callback(lambda _: done.set())
        deadline = time.monotonic() + timeout
        seen = asked = time.monotonic()
        while not done.wait(0.05):
            if episode.stop_reason is not None:
                raise EpisodeEnded(episode.stop_reason)
            now = time.monotonic()
            if server_ready is None or server_ready():
                seen = now
            elif now - seen > SERVER_GONE_S:
                raise EpisodeEnded(f"{what}: the server went away while it worked (its node stopped?)")
            if now > deadline:
                raise EpisodeEnded(f"{what}: no answer within {timeout:.0f} s")
            if ask_again is not None and now - asked > ASK_AGAIN_S:
                futures.append(ask_again())
                futures[-1].add_done_callback(lambda _: done.set())
                asked = now
        return next(f for f in futures if f.done()).result()

    def _call(self, client: Client, request: Any, episode: Episode) -> Any:
        """A service call from the worker thread, answered through the executor (never spun here)."""
        timeout = self.get_parameter("service_timeout_s").value
        if not client.wait_for_service(timeout_sec=min(timeout, 5.0)):
            raise EpisodeEnded(f"the service {client.srv_name} is not available: is its node running?")
        try:
            return call_service(client, request, timeout, stop=lambda: episode.stop_reason)
        except CallFailed as e:
            raise EpisodeEnded(str(e)) from None

    def _execute(self, target: Keypose, episode: Episode) -> ExecuteKeypose.Result:
        timeout = self.get_parameter("execute_timeout_s").value
        if not self._executor_client.wait_for_server(timeout_sec=min(timeout, 5.0)):
            raise EpisodeEnded("the execute_keypose action server is not available: is the executor running?")
        deadline = time.monotonic() + timeout
        while True:  # the executor takes one goal at a time: one of a previous episode may still run
            handle = self._wait(self._executor_client.send_goal_async(ExecuteKeypose.Goal(target=target)), timeout,
                                episode, "execute_keypose (goal)", server_ready=self._executor_client.server_is_ready)
            if handle.accepted:
                break
            if time.monotonic() > deadline:
                raise EpisodeEnded("the executor kept rejecting the keypose (busy)")
            self._report("the executor is busy: retrying the keypose", throttle=True)
            time.sleep(0.5)
        try:
            return self._wait(handle.get_result_async(), max(0.0, deadline - time.monotonic()), episode,
                              "execute_keypose", server_ready=self._executor_client.server_is_ready,
                              ask_again=handle.get_result_async).result
        except EpisodeEnded:
            handle.cancel_goal_async()  # the executor stops the arm where it is
            raise

    def destroy_node(self) -> None:
        with self._cond:
            self._closing = True
            if self._current is not None and self._current.stop_reason is None:
                self._current.stop_reason = "the policy node shut down"
            self._cond.notify_all()
        self._worker.join(timeout=10.0)
        self._background_calls.shutdown(wait=False, cancel_futures=True)
        self._server.destroy()
        self._executor_client.destroy()
        self._kinematics.close()
        super().destroy_node()


class GraphPorts:
    """The core episode loop's ports over the graph, for one episode: the camera and joint topics
    (perception), the detect, plan and make_gravmap services, the execute_keypose action (motion)
    and the success service. Inputs must arrive after the episode started or after the last
    motion ended, or be stamped at or after the scene's stamp: the reset's, then each motion's end
    (the executor's final state); a frame the bridge sent before the policy asked then counts, and
    nothing waits for the camera's next period. A stop request (cancel, preemption, shutdown) ends
    every wait with its reason."""

    name = "planner node"  # as the Planner port

    def __init__(self, node: PolicyNode, episode: Episode, scene: Time | None) -> None:
        self._node, self._episode = node, episode
        self._since = time.monotonic()  # inputs from before this moment show an older scene
        self._scene = scene  # ... as do those stamped before this one
        self._gripper_open: float | None = None  # commanded; read from the fingers at the start
        self._frame: CameraFrame | None = None
        self._context = SceneContextMsg()
        self._gravmap: CallResult | None = None  # the GravMap node's answer, while it is pending

    def observe(self) -> tuple[CameraView, RobotState]:
        node = self._node
        scene_ns = scene_stamp_ns(self._scene)
        self._frame = frame = node._fresh(node._camera, self._since, self._episode, scene_ns)
        joints = node._fresh(node._joints, self._since, self._episode, scene_ns)
        if self._gripper_open is None:
            self._gripper_open = 1.0 if np.mean(joints.positions[panda.ARM_DOF:]) >= OPEN_WIDTH else 0.0
        position, orientation = node._kinematics.fk(joints.positions[:panda.ARM_DOF])
        return (CameraView("front", frame.rgb, frame.depth, frame.K, frame.T_base_cam),
                RobotState(position, orientation, self._gripper_open))

    def detect(self, instruction: str) -> SceneContext:
        request = Detect.Request(instruction=instruction)
        if self._scene is not None:
            request.scene_stamp = self._scene
        answer = self._node._call(self._node._detect, request, self._episode)
        if not answer.success:  # the detector node words it as the loop does: one prefix
            raise DetectionError(answer.message.removeprefix("detection failed: "))
        self._context = answer.context
        try:
            return context_from_msg(answer.context)
        except ValueError as e:
            raise EpisodeEnded(f"the scene context is unusable: {e}") from None

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        request = PlanSrv.Request(instruction=instruction,
                                  context=context_to_msg(context, instruction, self._context.header))
        answer = self._node._call(self._node._plan, request, self._episode)
        if not answer.success:  # the planner node words it as the loop does: one prefix
            return Plan.refused(instruction, self.name, answer.message.removeprefix("plan refused: "))
        try:
            goals = tuple(sub_goal_from_msg(g) for g in answer.sub_goals)
        except ValueError as e:
            raise EpisodeEnded(f"the plan is unusable: {e}") from None
        return Plan(instruction=instruction, subgoals=goals, backend=self.name)

    def make(self, goal: SubGoal) -> None:
        """Asks the GravMap node for the sub-goal's map (RViz shows it) and returns at once: the
        policy builds its own from the same frame, so the call runs beside its inference (a round
        trip of 30 ms a keypose, more than the map). The answer is awaited before the arm moves
        (execute): a map the node refuses still ends the episode with nothing moved."""
        request = MakeGravMap.Request(sub_goal=sub_goal_to_msg(goal), context=self._context,
                                      scene_stamp=self._frame_stamp())
        node = self._node
        self._gravmap = node._background_calls.submit(node._call, node._gravmap, request, self._episode)

    def _gravmap_made(self) -> float:
        """Seconds waited for the pending GravMap answer; EpisodeEnded when the node refused."""
        if self._gravmap is None:
            return 0.0
        pending, self._gravmap = self._gravmap, None
        t0 = time.perf_counter()
        answer = pending.result()  # the call's EpisodeEnded (no answer, the episode stopped) comes out here
        if not answer.success:
            raise EpisodeEnded(answer.message)
        return time.perf_counter() - t0

    def target(self, keypose: PredictedKeypose) -> Keypose:
        """The keypose message, stamped with the frame it was predicted from."""
        return self._node._keypose(keypose, self._frame_stamp())

    def _frame_stamp(self) -> Time:
        """The stamp of the frame last observed."""
        sec, nanosec = self._frame.stamp
        return Time(sec=sec, nanosec=nanosec)

    def execute(self, keypose: PredictedKeypose) -> MotionResult:
        node = self._node
        gravmap_s = self._gravmap_made()
        target = self.target(keypose)
        node._keypose_pub.publish(PoseStamped(header=target.header, pose=target.pose))
        executed = node._execute(target, self._episode)
        stage_s = {"gravmap_wait": gravmap_s, "motion_planning": executed.planning_time_s,
                   "execution": executed.execution_time_s}
        if not executed.success:
            return MotionResult(False, executed.message, stage_s=stage_s)
        self._gripper_open = target.gripper_open
        self._since, self._scene = time.monotonic(), executed.final_state.header.stamp
        q, _ = joint_arrays(executed.final_state, JOINT_NAMES)
        position, _ = node._kinematics.fk(q[:panda.ARM_DOF])
        holding = target.gripper_open < 0.5 and float(np.min(q[panda.ARM_DOF:])) >= HOLD_GAP
        return MotionResult(True, ee_position=position, gripper_open=target.gripper_open, holding=holding,
                            stage_s=stage_s)

    def succeeded(self) -> bool:
        return self._node._succeeded(self._episode)


def _checked(instruction: str) -> str:
    try:
        return check_instruction(instruction)
    except InstructionError as e:
        raise EpisodeEnded(f"instruction refused: {e}") from None


def main(args: list[str] | None = None) -> None:
    run_node(PolicyNode, args, executor=lambda: BoundedMultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    main()
