"""The executor node: the execute_keypose action server.

A goal's keypose is checked (finite, unit quaternion, inside the workspace), the scene is
taken from the camera's point cloud (or the simulator's ground truth), IK + OMPL RRTConnect
plan a collision-free path (gravmad_core.motion, the experts' code), which goes to the arm
controller as a JointTrajectory; the node waits for arrival on /joint_states, then sets the
gripper. Refusals and failures abort the goal with the reason and go to ~/status. A keypose
outside the workspace and a planned trajectory outside the Panda's joint or velocity limits (the
last check before the arm moves) are counted: every status line ends with the count.

The waits on the world (fresh inputs, arrival, the gripper settling) count the node's clock:
simulated time under use_sim_time, so that a slow simulation is waited for; a clock that stands
still for stall_timeout_s wall seconds ends the goal as "the simulator stalled".
"""

from __future__ import annotations

import threading
import time
import traceback
from typing import Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from gravmad_core.geometry.pointcloud import depth_to_points
from gravmad_core.motion import panda
from gravmad_core.motion.collision import Obstacle
from gravmad_core.motion.keypose import (ARRIVAL_TIMEOUT_S, GOAL_TOLERANCE_RAD, KeyposePlanner, LimitViolation,
                                        OutsideWorkspace, PlanningError, TargetRefused, check_target)
from gravmad_core.motion.scene import RobotShape, SceneConfig, ground_truth_scene, scene_from_points, target_region
from gravmad_interfaces.action import ExecuteKeypose
from gravmad_interfaces.msg import Keypose

from .conversions import markers_to_obstacles, pose_to_arrays, scene_stamp_ns, seconds_to_duration, trajectory_to_msg
from .inputs import JOINT_NAMES, CameraInput, InputTimeout, JointInput, JointSample
from .node_main import BoundedMultiThreadedExecutor, run_node
from .parameters import INPUT_TIMEOUT_RANGE, check_ranges
from .qos import ACTION_QOS_ARGS
from .status import LATCHED, StatusReporter, limit_refusals_text
from .world_time import STALL_TIMEOUT_S, WorldStalled, WorldTimer

SCENE_SOURCES = ("pointcloud", "ground_truth", "none")
POLL_S = 0.005  # arrival and gripper polls: at the next joint state, at the latest this long after (wall s)
FEEDBACK_S = 0.05  # at most one feedback message per this long (wall s) while the arm moves
# The fingers must have stopped this long (node clock): still in two joint states a control period
# (0.05 s) apart, as in-process they must move less than 0.1 mm in one tick. It was 0.15 s: three
# ticks of a world at rest, which the bridge on demand steps in real time (150 ms a gripper move).
GRIPPER_SETTLE_S = 0.04
GRIPPER_OPEN_WIDTH = 0.9 * panda.FINGER_MAX  # m per finger: wider counts as open
GRIPPER_MOVED = 0.002  # m per finger: the fingers have left their start width (or are at the target)
# (lowest excluded, highest included): a value outside, inf or NaN is refused. The time limits
# are bounded so that no parameter or goal can hold the arm busy for ever.
_RANGES = {"goal_tolerance_rad": (1e-3, 0.5), "arrival_timeout_s": (0.05, 60.0), "gripper_timeout_s": (0.05, 30.0),
           "input_timeout_s": INPUT_TIMEOUT_RANGE, "planning_time_s": (0.01, 60.0), "velocity_scale": (0.01, 1.0),
           "collision_margin": (0.0, 0.1), "voxel_size": (0.002, 0.2), "target_clearance": (0.0, 0.5),
           "robot_padding": (0.0, 0.2), "stall_timeout_s": (0.5, 300.0)}
MAX_GOAL_TIMEOUT_S = 60.0  # a goal's own arrival timeout (timeout_s) may not exceed this


class GoalFailed(Exception):
    """Ends a goal with success = False and this message."""


class ExecutorNode(Node):
    """Plans and executes one keypose at a time; everything else runs beside it."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("executor", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)
        self.declare_parameter("arm_command_topic", "/panda_arm_controller/joint_trajectory", read_only)
        self.declare_parameter("gripper_command_topic", "/panda_gripper_controller/joint_trajectory", read_only)
        self.declare_parameter("camera_namespace", "camera", read_only)
        self.declare_parameter("obstacles_topic", "/sim_bridge/obstacles", read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("scene_source", "pointcloud")
        self.declare_parameter("goal_tolerance_rad", GOAL_TOLERANCE_RAD)
        self.declare_parameter("arrival_timeout_s", ARRIVAL_TIMEOUT_S)
        self.declare_parameter("gripper_timeout_s", 2.0)
        self.declare_parameter("input_timeout_s", 2.0)
        self.declare_parameter("planning_time_s", 5.0)
        self.declare_parameter("stall_timeout_s", STALL_TIMEOUT_S)
        self.declare_parameter("velocity_scale", 1.0)
        self.declare_parameter("collision_margin", 0.005, read_only)
        self.declare_parameter("voxel_size", 0.02, read_only)
        self.declare_parameter("target_clearance", 0.05, read_only)
        self.declare_parameter("robot_padding", 0.03, read_only)
        self.declare_parameter("seed", 0)
        self.add_on_set_parameters_callback(self._validate_parameters)
        check = self._validate_parameters([self.get_parameter(n) for n in ("scene_source", "seed", *_RANGES)])
        if not check.successful:
            raise ValueError(check.reason)

        self._planner = KeyposePlanner(margin=self.get_parameter("collision_margin").value)
        self._robot_shape = RobotShape()
        self._scene_config = SceneConfig(voxel_size=self.get_parameter("voxel_size").value,
                                         target_clearance=self.get_parameter("target_clearance").value,
                                         robot_padding=self.get_parameter("robot_padding").value)
        self._lock = threading.Lock()  # guards the obstacles and the busy flag
        self._obstacles: list[Obstacle] | None = None  # the last good ground-truth obstacles
        self._busy = False
        self._goals = 0
        self._limit_refusals = 0  # goals refused for the workspace or the Panda's limits

        self._status = StatusReporter(self, lambda: limit_refusals_text(self._limit_refusals))
        self._arm_pub = self.create_publisher(JointTrajectoryMsg, self.get_parameter("arm_command_topic").value, 10)
        self._gripper_pub = self.create_publisher(JointTrajectoryMsg, self.get_parameter("gripper_command_topic").value, 10)
        # The camera only while the scene comes from its point cloud: its frames cost the node's
        # executor a callback each, beside the planning.
        self._camera: CameraInput | None = None
        self._subscribe_camera()
        self.add_post_set_parameters_callback(lambda _: self._subscribe_camera())
        self._joints = JointInput(self, self._status)
        self.create_subscription(MarkerArray, self.get_parameter("obstacles_topic").value, self.on_obstacles, LATCHED,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._server = ActionServer(
            self, ExecuteKeypose, "execute_keypose", execute_callback=self.execute,
            goal_callback=self.on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
            # Reentrant: cancel requests and new goals are served while a goal executes.
            callback_group=ReentrantCallbackGroup(), **ACTION_QOS_ARGS)
        self._status(f"ready: scene from {self.get_parameter('scene_source').value}")

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "scene_source" and param.value not in SCENE_SOURCES:
                return SetParametersResult(successful=False, reason=f"scene_source must be one of {SCENE_SOURCES}")
            if param.name == "seed" and param.value < 0:
                return SetParametersResult(successful=False, reason="seed must be >= 0")
        return check_ranges(params, _RANGES)

    # -- inputs -----------------------------------------------------------------------------
    def _subscribe_camera(self) -> None:
        """Subscribes to the camera once scene_source is pointcloud (kept if it changes again)."""
        if self._camera is None and self.get_parameter("scene_source").value == "pointcloud":
            self._camera = CameraInput(self, self.get_parameter("camera_namespace").value, self._status, rgb=False)

    def on_obstacles(self, msg: MarkerArray) -> None:
        try:
            obstacles = markers_to_obstacles(msg)
        except ValueError as e:
            self._status(f"error: ignored the obstacles (kept the last good ones): {e}", throttle=True)
            return
        with self._lock:
            self._obstacles = obstacles

    # -- the action -------------------------------------------------------------------------
    def on_goal(self, goal: ExecuteKeypose.Goal) -> GoalResponse:
        with self._lock:
            if self._busy:
                self._status("error: goal rejected: another keypose is being executed")
                return GoalResponse.REJECT
            self._busy = True
        return GoalResponse.ACCEPT

    def execute(self, goal_handle: ServerGoalHandle) -> ExecuteKeypose.Result:
        result = ExecuteKeypose.Result()
        try:
            self._execute(goal_handle, result)
            result.success = True
            goal_handle.succeed()
        except GoalFailed as e:
            result.message = str(e)
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
            else:
                goal_handle.abort()
        except Exception as e:  # a bug must not leave the client without a reason
            self.get_logger().error(f"internal error: {e!r}\n{traceback.format_exc()}")
            self._hold()
            result.message = f"internal error: {e!r}"
            goal_handle.abort()
        finally:
            with self._lock:
                self._busy = False
        self._status(("done: " if result.success else "error: ") + result.message)
        return result

    def _execute(self, goal_handle: ServerGoalHandle, result: ExecuteKeypose.Result) -> None:
        request: ExecuteKeypose.Goal = goal_handle.request
        accepted, accepted_ns = time.monotonic(), self.get_clock().now().nanoseconds
        feedback = ExecuteKeypose.Feedback(stage="validating")
        goal_handle.publish_feedback(feedback)
        k = request.target
        position, orientation = pose_to_arrays(k.pose)
        try:
            if k.motion not in (Keypose.MOTION_PLAN, Keypose.MOTION_LINEAR):
                raise TargetRefused(f"unknown motion {k.motion}")
            target = check_target(position, orientation, k.gripper_open,
                                  "linear" if k.motion == Keypose.MOTION_LINEAR else "plan", k.ignore_collisions)
            if k.header.frame_id not in ("", self.get_parameter("base_frame").value):
                raise TargetRefused(f"keypose frame {k.header.frame_id!r} is not the base frame")
            if not 0.0 <= request.timeout_s <= MAX_GOAL_TIMEOUT_S:  # False for NaN
                raise TargetRefused(f"timeout_s must be in 0..{MAX_GOAL_TIMEOUT_S:g} s (0: the node's "
                                    f"arrival_timeout_s), got {request.timeout_s}")
        except TargetRefused as e:
            if isinstance(e, OutsideWorkspace):
                self._limit_refusals += 1
            raise GoalFailed(f"refused: {e}") from e

        feedback.stage = "perceiving"
        goal_handle.publish_feedback(feedback)
        q_all, _ = self._wait_joints(accepted, accepted_ns)
        q_now, width = q_all[:panda.ARM_DOF], float(np.mean(q_all[panda.ARM_DOF:]))
        region = target_region(target.position, target.orientation)
        source = self.get_parameter("scene_source").value
        touched: list[Obstacle] = []
        if target.ignore_collisions or source == "none":
            obstacles = [self._scene_config.table()]
        elif source == "ground_truth":
            with self._lock:
                known = self._obstacles
            if known is None:
                raise GoalFailed(f"no ground-truth obstacles on {self.get_parameter('obstacles_topic').value}")
            obstacles, touched = ground_truth_scene(known, self._planner.checker, q_now, width, region,
                                                    config=self._scene_config)
        else:
            # the frame the keypose was made from, or a later one
            points = self._wait_cloud(accepted, scene_stamp_ns(k.header.stamp) or accepted_ns)
            obstacles = scene_from_points(points, self._robot_shape.link_aabbs(q_now, width), region, self._scene_config)

        feedback.stage = "planning"
        goal_handle.publish_feedback(feedback)
        self._planner.planner.config.max_time_s = self.get_parameter("planning_time_s").value
        self._planner.velocity_scale = self.get_parameter("velocity_scale").value
        t0 = time.monotonic()
        try:
            trajectory = self._planner.plan(q_now, width, target, obstacles, seed=self.get_parameter("seed").value + self._goals,
                                            touched=touched)
        except (PlanningError, TargetRefused) as e:
            raise GoalFailed(f"no motion ({len(obstacles)} obstacles): {e}") from e
        except LimitViolation as e:
            self._limit_refusals += 1
            raise GoalFailed(f"refused: the planned trajectory leaves the Panda's limits: {e}") from e
        finally:
            self._goals += 1
            result.planning_time_s = time.monotonic() - t0
        if goal_handle.is_cancel_requested:
            raise GoalFailed("canceled before moving")

        feedback.stage = "moving"
        t0 = time.monotonic()
        timer = self._timer()  # the trajectory plays out in the world's time: so does its deadline
        self._arm_pub.publish(trajectory_to_msg(trajectory, panda.ARM_JOINT_NAMES))
        q_end = trajectory.positions[-1]
        timeout = request.timeout_s or self.get_parameter("arrival_timeout_s").value
        tolerance = self.get_parameter("goal_tolerance_rad").value
        last_feedback = 0.0
        while True:
            if goal_handle.is_cancel_requested:
                self._hold()
                raise GoalFailed("canceled: the arm stopped where it was")
            sample = self._latest_sample()
            error = float(np.max(np.abs(sample.positions[:panda.ARM_DOF] - q_end)))
            elapsed = self._elapsed(timer, "while the arm moved")
            if time.monotonic() - last_feedback >= FEEDBACK_S:
                feedback.progress = float(min(1.0, elapsed / max(trajectory.duration, 1e-6)))
                feedback.joint_error = error
                goal_handle.publish_feedback(feedback)
                last_feedback = time.monotonic()
            if elapsed >= trajectory.duration and error <= tolerance:
                break
            if elapsed > trajectory.duration + timeout:
                self._hold()
                raise GoalFailed(f"the arm did not arrive within {trajectory.duration + timeout:.1f} s "
                                 f"(joint error {error:.3f} rad > {tolerance} rad)")
            self._joints.wait_newer(sample, POLL_S)

        want_open = target.gripper_open >= 0.5
        if want_open != bool(np.mean(sample.positions[panda.ARM_DOF:]) >= GRIPPER_OPEN_WIDTH):
            feedback.stage = "gripper"
            goal_handle.publish_feedback(feedback)
            sample = self._move_gripper(want_open)
        result.execution_time_s = time.monotonic() - t0

        # The state that showed the motion done (the arm arrived; the first of the fingers settled),
        # stamped as measured: the policy takes a frame stamped at or after it, which the render of
        # the world at rest (stamped once everything has stood still for a few ticks) then is. The
        # latest state here, or the one that confirmed the fingers still, could be later than that
        # render (a loaded executor; the tick after it) and the policy would wait for another frame.
        # A stamp outside [0, now] (another clock, a forged one) gives way to now.
        q, v = sample.positions, sample.velocities
        now_ns = self.get_clock().now().nanoseconds
        stamp = Time(nanoseconds=sample.stamp_ns if 0 <= sample.stamp_ns <= now_ns else now_ns)
        result.final_state = JointState(header=Header(stamp=stamp.to_msg()), name=list(JOINT_NAMES),
                                        position=q.tolist(), velocity=v.tolist())
        pos, quat = self._planner.checker.fk(q[:panda.ARM_DOF])
        result.position_error = float(np.linalg.norm(pos - target.position))
        result.orientation_error = float((Rotation.from_quat(quat) * Rotation.from_quat(target.orientation).inv()).magnitude())
        result.message = (f"reached in {result.execution_time_s:.2f} s (planning {result.planning_time_s:.2f} s, "
                          f"{len(obstacles)} obstacles); error {1000 * result.position_error:.1f} mm")

    def _move_gripper(self, open_: bool) -> JointSample:
        """Commands the fingers open or closed; the first joint state of the fingers settled."""
        width = panda.FINGER_MAX if open_ else 0.0
        sample = self._latest_sample()
        start_width = float(np.mean(sample.positions[panda.ARM_DOF:]))
        self._gripper_pub.publish(JointTrajectoryMsg(
            joint_names=list(panda.FINGER_JOINT_NAMES),
            points=[JointTrajectoryPoint(positions=[width, width], time_from_start=seconds_to_duration(0.5))]))
        timer = self._timer()
        still_since, still = None, None  # since when (node clock) the fingers are still, and that state
        while self._elapsed(timer, "while the gripper moved") < self.get_parameter("gripper_timeout_s").value:
            self._joints.wait_newer(sample, POLL_S)
            sample = self._latest_sample()
            q, v = sample.positions, sample.velocities
            now = self._elapsed(timer, "while the gripper moved")
            # Fingers that have not left their start yet are not settled: the command may not
            # have reached the arm (seen under load: a close reported done with the gripper open).
            now_width = float(np.mean(q[panda.ARM_DOF:]))
            started = abs(now_width - start_width) > GRIPPER_MOVED or abs(now_width - width) < GRIPPER_MOVED
            moving = np.max(np.abs(v[panda.ARM_DOF:])) > 0.005
            if moving or not started:
                still_since = still = None
            elif still_since is None:
                still_since, still = now, sample
            if now > GRIPPER_SETTLE_S and still_since is not None and now - still_since >= GRIPPER_SETTLE_S:
                return still
        raise GoalFailed(f"the gripper did not settle within {self.get_parameter('gripper_timeout_s').value} s")

    # -- helpers ----------------------------------------------------------------------------
    def _hold(self) -> None:
        """An empty trajectory: the controller stops the arm where it is."""
        self._arm_pub.publish(JointTrajectoryMsg(joint_names=list(panda.ARM_JOINT_NAMES)))

    def _timer(self) -> WorldTimer:
        return WorldTimer(self.get_clock(), self.get_parameter("stall_timeout_s").value)

    def _elapsed(self, timer: WorldTimer, doing: str) -> float:
        """Seconds on the node's clock since ``timer`` began; GoalFailed when the simulator stalled
        (the arm told to hold, in case the simulator resumes) or the node is shutting down."""
        if not self.context.ok():  # at once: a graph shut down with it stops the clock too
            raise GoalFailed("the executor node is shutting down")
        try:
            return timer.elapsed()
        except WorldStalled as e:
            self._hold()
            raise GoalFailed(f"{e} {doing}") from None

    def _wait_joints(self, after: float, after_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """The arm now: the first joint state received after ``after`` (monotonic s) or stamped at or
        after the node's clock then (``after_ns``)."""
        try:
            sample = self._joints.wait(after, self.get_parameter("input_timeout_s").value,
                                       stop=lambda: not self.context.ok(),
                                       stall_timeout_s=self.get_parameter("stall_timeout_s").value, stamp_ns=after_ns)
        except InputTimeout as e:
            raise GoalFailed(str(e)) from None
        return sample.positions.copy(), sample.velocities.copy()

    def _latest_sample(self) -> JointSample:
        """The latest joint state; GoalFailed when the stream stopped while the clock went on (the arm
        is unobserved). A clock that stopped too is the stall guard's to report."""
        sample = self._joints.latest()
        if self.get_clock().now().nanoseconds - sample.received_clock_ns > \
                self.get_parameter("input_timeout_s").value * 1e9:
            self._hold()
            raise GoalFailed("joint states stopped arriving on /joint_states")
        return sample

    def _wait_cloud(self, after: float, after_ns: int) -> np.ndarray:
        """Points (H, W, 3), base frame, of the first depth frame received after the goal or stamped
        at or after ``after_ns``. Back-projected here, not per frame: only goals need it."""
        try:
            frame = self._camera.wait(after, self.get_parameter("input_timeout_s").value,
                                      stop=lambda: not self.context.ok(), stamp_ns=after_ns,
                                      stall_timeout_s=self.get_parameter("stall_timeout_s").value)
        except InputTimeout as e:
            raise GoalFailed(str(e)) from None
        return depth_to_points(frame.depth, frame.K, frame.T_base_cam)

    def destroy_node(self) -> None:
        self._server.destroy()
        self._planner.close()
        self._robot_shape.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(ExecutorNode, args, executor=lambda: BoundedMultiThreadedExecutor(num_threads=3))


if __name__ == "__main__":
    main()
