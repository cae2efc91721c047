"""The sim bridge node: the PyBullet world on the topics a RealSense camera and a Franka use.

The bridge is the simulation's clock: it counts control ticks, publishes the simulated time on
/clock (rosgraph_msgs/Clock: ticks x CONTROL_DT since the node started, never reset, so it never
goes back; at every tick at a real_time_factor above 0, less often on demand) and stamps its
messages with it. The other nodes run with use_sim_time, so their waits on the world count
simulated time: a loaded machine slows the simulation, not the rules. With real_time_factor 0 the
world runs as fast as the graph consumes it: while anything moves it steps back to back (a motion
costs its physics, not its duration), and at rest it sleeps, as the in-process loop's world does
between motions: the clock still ticks once per control period of wall time, so that waits for
the world and the nodes' computing time count as at 1x, but nothing is simulated until a command
or a reset wakes it. On demand the cameras render while anything moves every MOVING_FRAME_GAP_S
of simulated time, and at the first tick at rest, REST_RENDER_DELAY_S after the world came to
rest; that render goes out again at their rate in wall time, with the tick's stamp (nothing in
view moved). A node that names the scene it means by a stamp (a reset's, a motion's end: the
executor's final state, at or before the render at rest) takes the frame at once; one that asks
for "now" waits up to a camera period, as for a real camera.

Publishes, with one stamp per control tick shared by everything taken at that tick:
  <ns>/color/image_raw (rgb8), <ns>/aligned_depth_to_color/image_raw (16UC1 mm or 32FC1 m),
  <ns>/color/camera_info, <ns>/aligned_depth_to_color/camera_info, <ns>/pose (optical frame in the base frame) for each camera
  (ns "camera" for the first by default), /joint_states, ~/obstacles (ground truth: collision
  shapes) and ~/ground_truth (the task's objects: the "Manual" scene context).
Executes trajectory_msgs/JointTrajectory on the arm and gripper controller topics like a
ros2_control trajectory controller, and refuses, as a real Panda does, arm trajectories outside
its joint or velocity limits (counted: every ~/status line ends with the count). Services
~/reset_task (a reset takes one tick: what shows the new scene is stamped at or after the
response's stamp) and ~/check_success. Errors go to ~/status (latched) and the node keeps running.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pybullet as p
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from diagnostic_msgs.msg import KeyValue
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from visualization_msgs.msg import Marker, MarkerArray

from gravmad_core.motion import panda
from gravmad_core.motion.collision import Obstacle
from gravmad_core.motion.keypose import GOAL_TOLERANCE_RAD
from gravmad_core.motion.trajectory import JointTrajectory
from gravmad_interfaces.msg import DetectedObject, SceneContext
from gravmad_interfaces.srv import CheckSuccess, ResetTask
from gravmad_nodes.conversions import camera_info_msg, matrix_to_pose, numpy_to_image
from gravmad_nodes.node_main import run_node
from gravmad_nodes.qos import SERVICE_QOS
from gravmad_nodes.status import LATCHED, StatusReporter, limit_refusals_text

from .foundation_glue import TABLE_HEIGHT
from .tasks import Task, make_task
from .world.cameras import CameraFrame
from .world.world import CONTROL_DT, World

CONTROL_RATE_HZ = 1.0 / CONTROL_DT
CONTROL_DT_NS = round(CONTROL_DT * 1e9)
MIN_RATE_HZ = 0.5  # slower camera or joint states would starve every node's input wait
# Like a joint_trajectory_controller's checks: a first point at t=0 must be where the arm is.
START_TOLERANCE = 0.05  # rad
MAX_TRAJECTORY_S = 300.0
DEPTH_ENCODINGS = ("16UC1", "32FC1")
MAX_REAL_TIME_FACTOR = 100.0
# real_time_factor 0 (on demand): bodies and joints slower than this (m/s, rad/s) are at rest; the world keeps
# stepping fast this many ticks after the last motion (a body that only turns at the top of a bounce
# is slower for a tick; it was 10 ticks, which the success check and the next frame waited for after
# every motion), then sleeps until a command or a reset; one timer
# call steps at most FAST_SLICE_S (wall s), so that commands and services are served in between,
# and the fast timer calls again after FAST_POLL_S. A command lands between calls, up to a slice
# late: 50 ms slices were faster (24 episodes, twice), but 4 of 13 episodes of meat_off_grill that
# succeed in-process failed through the graph (13 of 13 with 10 ms).
REST_SPEED = 0.005
SETTLE_TICKS = 3
FAST_SLICE_S = 0.01
FAST_POLL_S = 0.002
# While the world steps fast, /clock and the joint state go out at most this often (wall s), and at
# once when the commanded trajectory ends, when the world comes to rest and with a render: every
# node of the graph takes each /clock (0.6 to 1 ms of CPU a message in rclpy), and published after
# every slice they woke the seven nodes 80 times a second while the arm moved, on two cores beside
# the episode's own work. Nothing reads the world in between: the executor waits for the end of the
# trajectory and then for the fingers to settle, which the world at rest shows.
FAST_PUBLISH_S = 0.03
# Asleep at rest, they go out at most this often (wall s; every other tick), and with the first tick
# at rest (the render's) and with every frame: nothing moves, and the waits at rest are satisfied by
# stamp (the executor's at a goal: the latest state, stamped with the clock the node has; the
# policy's: the render at rest). A tick's /clock woke every node, 7 messages a tick, beside the
# policy's inference and the motion planning, which run while the world is at rest. Every other
# tick: 24 episodes took 8% less time, and each node 8 to 25% less CPU, than at every tick (twice
# each, alternated); every fourth tick was no faster again.
REST_PUBLISH_S = 0.09
# The first tick of a world that came to rest, and its render, wait this long (wall s), so that what
# came meanwhile is served first: the gripper command that follows an arrival waited behind a render
# it made useless (the world moves again), and so did the success check after the last motion.
REST_RENDER_DELAY_S = 0.005
# On demand an arm short of its commanded end (a hand pressed on a shut drawer) steps fast, not in
# real time, for this long after the trajectory's end (simulated s): the executor waits for its
# arrival for arrival_timeout_s (3 s by default) of simulated time, which at rest took as long on
# the wall clock, each time a keypose was out of reach. After it, once reached, or at a hold, the
# world is at rest again.
SHORT_OF_TARGET_S = 5.0
# While the world steps fast, a render this often in simulated time (s): the nodes wait for a fresh
# frame in simulated time (input_timeout_s, 2 s by default). At the camera rate in simulated time a
# motion rendered twice as long as it stepped; once a simulated second, two keyposes in three
# rendered during their motion (an arm's motion and the gripper's last about a second), 20 ms each
# that the motion waited for.
MOVING_FRAME_GAP_S = 1.5


class TrajectoryRejected(ValueError):
    """A command that is not executed; the message says why."""


def _check_points(msg: JointTrajectoryMsg, names: list[str]) -> None:
    """Every point whole and finite: as many positions as joints, velocities, accelerations and
    efforts empty or one per joint, no NaN or inf anywhere (unused fields too: a message with
    garbage in it is refused whole, not half used)."""
    if len(set(names)) != len(names):
        raise TrajectoryRejected(f"joint_names has duplicates: {names}")
    for k, point in enumerate(msg.points):
        if len(point.positions) != len(names):
            raise TrajectoryRejected(f"point {k} has {len(point.positions)} positions, expected {len(names)}")
        for field in ("positions", "velocities", "accelerations", "effort"):
            values = np.asarray(getattr(point, field), dtype=float)
            if field != "positions" and len(values) not in (0, len(names)):
                raise TrajectoryRejected(f"point {k} has {len(values)} {field}, expected 0 or {len(names)}")
            if not np.all(np.isfinite(values)):
                raise TrajectoryRejected(f"point {k} has non-finite {field}")


def parse_arm_trajectory(msg: JointTrajectoryMsg, q_now: np.ndarray) -> JointTrajectory | None:
    """The commanded trajectory from the measured ``q_now`` (7,) rad; None for an empty one (stop).

    Points are reordered to panda_joint1..7; a first point later than t=0 is reached from q_now.
    TrajectoryRejected for a malformed message; the Panda's limits are World.check_arm_command's.
    """
    if not msg.points:
        return None
    names = list(msg.joint_names)
    if sorted(names) != sorted(panda.ARM_JOINT_NAMES) or len(set(names)) != len(names):
        raise TrajectoryRejected(f"joint_names must be {list(panda.ARM_JOINT_NAMES)} (any order), got {names}")
    _check_points(msg, names)
    order = [names.index(n) for n in panda.ARM_JOINT_NAMES]
    times, positions = [], []
    for point in msg.points:
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        times.append(t)
        positions.append(np.asarray(point.positions, dtype=float)[order])
    q = np.array(positions)
    t = np.array(times)
    for k, point in enumerate(msg.points):
        # The bridge times the motion from the positions; velocities given beside them must
        # still be ones a Panda could follow, or the message is not a Panda trajectory.
        v = np.asarray(point.velocities, dtype=float)
        if len(v) and np.any(np.abs(v[order]) > panda.VELOCITY_LIMITS * (1 + 1e-6) + panda.VELOCITY_TOLERANCE):
            raise TrajectoryRejected(f"point {k} has velocities over the Panda's limits: {np.round(v, 3).tolist()}")
    if t[0] <= 0.0:
        if np.max(np.abs(q[0] - q_now)) > START_TOLERANCE:
            raise TrajectoryRejected(f"the first point (t=0) is {np.max(np.abs(q[0] - q_now)):.3f} rad from the "
                                     f"current state (tolerance {START_TOLERANCE} rad)")
        t[0] = 0.0
    else:
        # The arm may stand a hair past a limit (position control): the motion from there is
        # timed from the nearest point inside, which is what the limits check sees.
        t, q = np.concatenate([[0.0], t]), np.vstack([np.clip(q_now, panda.JOINT_LOWER, panda.JOINT_UPPER), q])
    if np.any(np.diff(t) <= 0.0):
        raise TrajectoryRejected("time_from_start must increase strictly from point to point")
    if t[-1] > MAX_TRAJECTORY_S:
        raise TrajectoryRejected(f"trajectory lasts {t[-1]:.1f} s > {MAX_TRAJECTORY_S} s")
    return JointTrajectory(t, q, np.zeros_like(q))


def parse_gripper_command(msg: JointTrajectoryMsg) -> bool:
    """Open (True) or close (False) from the last point of a finger-joint trajectory."""
    names = list(msg.joint_names)
    if not names or any(n not in panda.FINGER_JOINT_NAMES for n in names):
        raise TrajectoryRejected(f"gripper joint_names must be among {list(panda.FINGER_JOINT_NAMES)}, got {names}")
    if not msg.points:
        raise TrajectoryRejected("gripper command needs a last point with one position per joint")
    _check_points(msg, names)
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
    if np.any(np.diff(times) <= 0.0):
        raise TrajectoryRejected("time_from_start must increase strictly from point to point")
    width = np.asarray(msg.points[-1].positions, dtype=float)
    if not np.all(np.isfinite(width)) or np.any(width < -1e-6) or np.any(width > panda.FINGER_MAX + 1e-6):
        raise TrajectoryRejected(f"finger positions {width.tolist()} outside 0..{panda.FINGER_MAX} m")
    # The simulated hand opens fully or closes with its grasp force, like franka_gripper.
    return bool(np.mean(width) >= panda.FINGER_MAX / 2)


def obstacle_marker(o: Obstacle, index: int, header: Header) -> Marker:
    m = Marker(header=header, ns=o.name, id=index, action=Marker.ADD)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = o.position
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = o.orientation
    if o.shape == "box":
        m.type, (m.scale.x, m.scale.y, m.scale.z) = Marker.CUBE, (2 * s for s in o.size)
    elif o.shape == "cylinder":
        m.type, m.scale.x, m.scale.y, m.scale.z = Marker.CYLINDER, 2 * o.size[0], 2 * o.size[0], o.size[1]
    else:
        m.type, m.scale.x, m.scale.y, m.scale.z = Marker.SPHERE, *(2 * o.size[0],) * 3
    m.color.r, m.color.g, m.color.b, m.color.a = 0.5, 0.5, 0.9, 0.4
    return m


class SimBridgeNode(Node):
    """Steps the PyBullet world in (scaled) real time, or as fast as the graph consumes it; exposes it over ROS."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("sim_bridge", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)
        self.declare_parameter("task", "", read_only)
        self.declare_parameter("variation", 0, read_only)
        self.declare_parameter("seed", 0, read_only)
        self.declare_parameter("cameras", ["front"], read_only)
        self.declare_parameter("camera_namespaces", ["camera"], read_only)
        self.declare_parameter("image_size", 256, read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("arm_command_topic", "/panda_arm_controller/joint_trajectory", read_only)
        self.declare_parameter("gripper_command_topic", "/panda_gripper_controller/joint_trajectory", read_only)
        self.declare_parameter("real_time_factor", 1.0, read_only)
        self.declare_parameter("camera_rate_hz", 5.0)
        self.declare_parameter("joint_state_rate_hz", CONTROL_RATE_HZ)
        self.declare_parameter("depth_encoding", "16UC1")
        self.declare_parameter("publish_obstacles", True)
        self.declare_parameter("publish_ground_truth", True)
        self.add_on_set_parameters_callback(self._validate_parameters)
        result = self._validate_parameters([self.get_parameter(n) for n in
                                            ("camera_rate_hz", "joint_state_rate_hz", "depth_encoding")])
        rtf = self.get_parameter("real_time_factor").value
        cameras = list(self.get_parameter("cameras").value)
        namespaces = list(self.get_parameter("camera_namespaces").value)
        if not result.successful or not 0.0 <= rtf <= MAX_REAL_TIME_FACTOR or len(cameras) != len(namespaces):
            raise ValueError(result.reason or f"real_time_factor must be in [0, {MAX_REAL_TIME_FACTOR:g}] (0: as fast "
                             "as the graph consumes it) and cameras match camera_namespaces")
        self._base_frame = self.get_parameter("base_frame").value

        self.world = World(cameras=cameras, image_size=self.get_parameter("image_size").value)
        self.task: Task | None = None
        self._trajectory: JointTrajectory | None = None
        self._trajectory_start = 0.0
        self._arm_target: tuple[np.ndarray, int] | None = None  # on demand: (commanded end, last tick to reach it)
        self._tick_count = 0  # ticks since the node started: the simulated clock
        self._moving_ticks = 0  # on demand: ticks left to step fast (SETTLE_TICKS after the last motion); 0: asleep
        self._shown_tick = 0  # on demand: the moving world's render gap counts from this tick: the last render's,
        # or the last at rest before a command woke the world (the render at rest showed it until then), or a reset's
        self._last_sent_wall = 0.0  # on demand: time.monotonic() when frames last went out
        self._last_clock_wall = 0.0  # on demand: time.monotonic() when /clock last went out
        self._rest_frames: dict[str, CameraFrame] | None = None  # on demand: the last render at rest

        self._clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
        self._status = StatusReporter(self, lambda: limit_refusals_text(self.world.limit_refusals))
        self._joint_pub = self.create_publisher(JointState, "/joint_states", 10)
        self._obstacle_pub = self.create_publisher(MarkerArray, "~/obstacles", LATCHED)
        self._ground_truth_pub = self.create_publisher(SceneContext, "~/ground_truth", LATCHED)
        self._camera_pubs = {
            name: (
                self.create_publisher(Image, f"/{ns}/color/image_raw", qos_profile_sensor_data),
                self.create_publisher(Image, f"/{ns}/aligned_depth_to_color/image_raw", qos_profile_sensor_data),
                self.create_publisher(CameraInfo, f"/{ns}/color/camera_info", qos_profile_sensor_data),
                self.create_publisher(CameraInfo, f"/{ns}/aligned_depth_to_color/camera_info", qos_profile_sensor_data),
                self.create_publisher(PoseStamped, f"/{ns}/pose", qos_profile_sensor_data),
                f"{ns}_color_optical_frame",
            )
            for name, ns in zip(cameras, namespaces)
        }
        self.create_subscription(JointTrajectoryMsg, self.get_parameter("arm_command_topic").value,
                                 self.on_arm_command, 10)
        self.create_subscription(JointTrajectoryMsg, self.get_parameter("gripper_command_topic").value,
                                 self.on_gripper_command, 10)
        self.create_service(ResetTask, "~/reset_task", self.on_reset_task, qos_profile=SERVICE_QOS)
        self.create_service(CheckSuccess, "~/check_success", self.on_check_success, qos_profile=SERVICE_QOS)

        # Paced by the steady clock, never by the node's own: with use_sim_time the node's clock
        # would wait for the /clock that this timer publishes.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._fast_timer = self._rest_timer = None
        if rtf == 0:  # one tick per control period; while anything moves the fast timer steps too
            self.create_timer(CONTROL_DT, self.on_demand_tick, clock=steady)
            self._fast_timer = self.create_timer(FAST_POLL_S, self.on_fast_tick, clock=steady)
            self._fast_timer.cancel()
            self._rest_timer = self.create_timer(REST_RENDER_DELAY_S, self.on_first_rest_tick, clock=steady)
            self._rest_timer.cancel()
        else:
            self.create_timer(CONTROL_DT / rtf, self.on_tick, clock=steady)
        task = self.get_parameter("task").value
        if task:
            self._reset(task, self.get_parameter("variation").value, self.get_parameter("seed").value)
        pace = "as fast as the graph consumes it" if rtf == 0 else f"{rtf}x real time"
        self._status(f"ready: task {task or '(empty scene)'}, cameras {cameras}, {pace}")

    # -- parameters -------------------------------------------------------------------------
    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in ("camera_rate_hz", "joint_state_rate_hz") \
                    and not MIN_RATE_HZ <= param.value <= CONTROL_RATE_HZ:  # False for NaN
                return SetParametersResult(successful=False, reason=f"{param.name} must be in "
                                           f"[{MIN_RATE_HZ}, {CONTROL_RATE_HZ:g}] Hz, got {param.value}")
            if param.name == "depth_encoding" and param.value not in DEPTH_ENCODINGS:
                return SetParametersResult(successful=False,
                                           reason=f"depth_encoding must be one of {DEPTH_ENCODINGS}, got {param.value!r}")
        return SetParametersResult(successful=True)

    def _every(self, rate_parameter: str) -> int:
        """Publish every n-th control tick for the rate (Hz) in ``rate_parameter``."""
        return max(1, round(CONTROL_RATE_HZ / self.get_parameter(rate_parameter).value))

    # -- callbacks --------------------------------------------------------------------------
    def on_tick(self) -> None:
        """One control tick at the real-time factor: everything published at its rate in simulated time."""
        self._step()
        header = self._publish_state(joints=self._tick_count % self._every("joint_state_rate_hz") == 0)
        if self._tick_count % self._every("camera_rate_hz") == 0:
            self._publish_frames(header, self.world.render(list(self._camera_pubs)), rendered=True)

    def on_demand_tick(self) -> None:
        """real_time_factor 0: ticks back to back while the world moves (up to FAST_SLICE_S of wall
        time a call, the fast timer calling again at once), else, asleep, one tick of the clock per
        control period of wall time; /clock and the joint state at most every FAST_PUBLISH_S while it
        moves, every REST_PUBLISH_S at rest, and at once when the commanded trajectory has ended
        (the executor waits for that state to see the arm arrive), when the world came to rest and
        with every frame. While the
        world moves the cameras render (a render costs several ticks' physics) every
        MOVING_FRAME_GAP_S of simulated time, counted from when it began to move:
        a node waits for a fresh frame in simulated time, and a world moving for long (an object
        that slides on) must not run seconds of it without one (seen: "no complete camera frame
        ... within 2.0 s" in the main job, when they rendered at their rate in wall time only).
        Nothing in the graph uses a frame of a moving world, and those renders at the camera rate
        took a fifth of the bridge's time. When the world comes to rest they render the scene as
        the motion left it (on_first_rest_tick, or the next tick); at rest that render goes out
        again at their rate in wall time (nothing in view moved). It used to go out with every
        tick's stamp for a second, for a policy that asked for a frame stamped a tick after it:
        the executor reported the latest joint state, not the one that showed the motion done; and
        every node that takes the camera decoded each."""
        now = time.monotonic()
        was_moving = self._moving_ticks > 0
        arrived = self._step_on_demand()
        while self._moving_ticks > 0 and not arrived and time.monotonic() - now < FAST_SLICE_S \
                and not self._frame_due():
            arrived = self._step_on_demand()
        at_rest = self._moving_ticks == 0
        came_to_rest = at_rest and was_moving
        if came_to_rest:  # rendered by on_first_rest_tick, after what came meanwhile, unless due now
            rendered = self._frame_due()
        elif at_rest:  # the scene as the motion left it, once: asleep, nothing changes
            rendered = self._rest_frames is None
        else:
            rendered = self._frame_due()
        resend = at_rest and not rendered and self._rest_frames is not None \
            and now - self._last_sent_wall >= 1.0 / self.get_parameter("camera_rate_hz").value
        if came_to_rest or arrived or rendered or resend \
                or now - self._last_clock_wall >= (REST_PUBLISH_S if at_rest else FAST_PUBLISH_S):
            self._last_clock_wall = now
            # The state before the render (20 ms or more), the frames after it with the same stamp:
            # the executor, waiting for the fingers to settle, went on only after the render.
            header = self._publish_state()
            if rendered:
                self._shown_tick = self._tick_count
                frames = self.world.render(list(self._camera_pubs))
                self._rest_frames = frames if at_rest else None
                self._publish_frames(header, frames, rendered=True)
            elif resend:
                self._publish_frames(header, self._rest_frames, rendered=False)
        if came_to_rest:
            self._rest_timer.reset()

    def on_fast_tick(self) -> None:
        """The fast timer: on_demand_tick while the world moves; at rest it cancels itself. A timer is
        only ever cancelled in its own callback: rclpy 7.1.6 raises "timer is canceled" for a timer
        that was ready when another callback cancelled it (rclpy#1485), and the executor stops."""
        if self._moving_ticks == 0:
            self._fast_timer.cancel()
        else:
            self.on_demand_tick()

    def on_first_rest_tick(self) -> None:
        """real_time_factor 0: the first tick at rest, rendered (the scene as the motion left it),
        REST_RENDER_DELAY_S after the world came to rest rather than a control period later, unless
        a command woke the world or a tick rendered it since. A node that waits for two still
        states (the executor, after the gripper moved) gets the second 5 ms after the first, not
        50 ms, and the render is stamped with it."""
        self._rest_timer.cancel()
        if self._moving_ticks == 0 and self._rest_frames is None:
            self.on_demand_tick()

    def _frame_due(self) -> bool:
        """MOVING_FRAME_GAP_S of simulated time since the last tick the last render shows."""
        return (self._tick_count - self._shown_tick) * CONTROL_DT >= MOVING_FRAME_GAP_S

    def _shown_until_now(self) -> None:
        """The world at rest is about to move: the render of it at rest shows it until now (a render
        due as the motion began showed nothing new, once per motion: 25 ms of the bridge's thread
        each time, which the motion waited for)."""
        if self._moving_ticks == 0 and self._rest_frames is not None:
            self._shown_tick = self._tick_count

    def _wake(self) -> None:
        """A command: on demand, step fast from now on (the world is about to move)."""
        if self._fast_timer is not None:
            self._shown_until_now()
            self._moving_ticks = SETTLE_TICKS
            self._fast_timer.reset()

    def _step(self) -> None:
        """Advance the world one control tick along the commanded trajectory."""
        trajectory, start = self._trajectory, self._trajectory_start
        self.world.tick(None if trajectory is None else (lambda t: trajectory.sample(t - start)))
        if trajectory is not None and self.world.time - start > trajectory.duration:
            self._trajectory = None  # done: the motors keep the last target
        self._tick_count += 1

    def _step_on_demand(self) -> bool:
        """One tick: asleep (at rest), of the clock only; else of the world, and whether it still
        moves (SETTLE_TICKS more after the last motion). Whether the commanded trajectory ended in it."""
        if self._moving_ticks == 0:
            self._tick_count += 1
            return False
        following = self._trajectory is not None
        self._step()
        moving = self._trajectory is not None or self._short_of_target() or self._anything_moves()
        if moving:  # the render at rest no longer shows the world (a motion within one call did keep
            self._rest_frames = None  # it, and it went out again, stamped after the motion)
        self._moving_ticks = SETTLE_TICKS if moving else max(0, self._moving_ticks - 1)
        return following and self._trajectory is None

    def _short_of_target(self) -> bool:
        """The arm not yet within GOAL_TOLERANCE_RAD of its commanded end, for SHORT_OF_TARGET_S
        after the trajectory's end. Once reached or past that, the target is dropped (so that the
        arm's state is read no more)."""
        if self._arm_target is None:
            return False
        q_end, last_tick = self._arm_target
        q = self.world.robot.state().joint_positions
        if self._tick_count > last_tick or float(np.max(np.abs(q - q_end))) <= GOAL_TOLERANCE_RAD:
            self._arm_target = None
            return False
        return True

    def _anything_moves(self) -> bool:
        """A body or joint of the world (the robot's too) faster than REST_SPEED."""
        c = self.world.client
        for k in range(p.getNumBodies(physicsClientId=c)):
            body = p.getBodyUniqueId(k, physicsClientId=c)
            linear, angular = p.getBaseVelocity(body, physicsClientId=c)
            if max(map(abs, (*linear, *angular))) > REST_SPEED:
                return True
            joints = p.getNumJoints(body, physicsClientId=c)
            if joints and max(abs(j[1]) for j in p.getJointStates(body, range(joints), physicsClientId=c)) > REST_SPEED:
                return True
        return False

    def _publish_state(self, joints: bool = True) -> Header:
        """/clock and the joint state of the last tick; the header of what else is taken at it."""
        stamp = self._sim_time().to_msg()
        self._clock_pub.publish(ClockMsg(clock=stamp))
        header = Header(stamp=stamp, frame_id=self._base_frame)
        if joints:
            self._publish_joint_state(header)
        return header

    def _publish_frames(self, header: Header, frames: dict[str, CameraFrame], rendered: bool) -> None:
        """The frames with the ground truth, and the obstacles (latched) only with a new render: a
        frame sent again shows the same obstacles."""
        self._last_sent_wall = time.monotonic()
        self._publish_cameras(header, frames)
        if rendered and self.get_parameter("publish_obstacles").value:
            self._publish_obstacles(header)
        if self.get_parameter("publish_ground_truth").value:
            self._ground_truth_pub.publish(self._ground_truth(header))

    def on_arm_command(self, msg: JointTrajectoryMsg) -> None:
        q_now = self.world.robot.state().joint_positions
        try:
            trajectory = parse_arm_trajectory(msg, q_now)
            if trajectory is not None:
                self.world.check_arm_command(trajectory)
        except TrajectoryRejected as e:
            self._status(f"error: arm trajectory rejected, the arm holds: {e}")
            return
        except panda.LimitViolation as e:
            self._status(f"error: arm trajectory refused, outside the Panda's limits; the arm holds: {e}")
            return
        if trajectory is None:
            self.world.robot.command_arm(q_now)
            self._trajectory = self._arm_target = None
            self._status("arm: empty trajectory, holding the current position")
            return
        self._trajectory, self._trajectory_start = trajectory, self.world.time
        self._arm_target = (trajectory.positions[-1],
                            self._tick_count + math.ceil((trajectory.duration + SHORT_OF_TARGET_S) / CONTROL_DT))
        self._wake()

    def on_gripper_command(self, msg: JointTrajectoryMsg) -> None:
        try:
            open_ = parse_gripper_command(msg)
        except TrajectoryRejected as e:
            self._status(f"error: gripper command rejected: {e}")
            return
        self.world.robot.command_gripper(open_)
        self._wake()

    def on_reset_task(self, request: ResetTask.Request, response: ResetTask.Response) -> ResetTask.Response:
        try:
            task = self._reset(request.task, request.variation, request.seed)
        except (KeyError, ValueError) as e:
            response.success, response.message = False, str(e)
            self._status(f"error: reset refused: {e}")
            return response
        response.success = True
        response.message = f"reset {request.task or '(empty scene)'} variation {request.variation} seed {request.seed}"
        if task is not None:
            response.instruction = task.instruction
            response.variation_count = task.variation_count
            response.max_steps = task.max_steps
            response.objects = self._ground_truth(Header()).objects
        response.stamp = self._sim_time().to_msg()
        self._status(response.message)
        return response

    def on_check_success(self, request: CheckSuccess.Request, response: CheckSuccess.Response) -> CheckSuccess.Response:
        response.task_loaded = self.task is not None
        if self.task is None:
            response.message = "no task loaded; call ~/reset_task first"
            return response
        response.task = self.task.name
        response.success = bool(self.task.success())
        response.message = f"{self.task.name}: {'success' if response.success else 'not done'}"
        return response

    # -- helpers ----------------------------------------------------------------------------
    def _sim_time(self) -> Time:
        """The simulated time of the last tick (a reset does not set it back)."""
        return Time(nanoseconds=self._tick_count * CONTROL_DT_NS)

    def _reset(self, task: str, variation: int, seed: int) -> Task | None:
        """Rebuild the world (empty scene for task ''); the arm is home, the gripper open. The reset
        takes a tick of the clock: everything stamped before it shows the old scene."""
        self._trajectory = self._rest_frames = self._arm_target = None
        if task:
            self.task = make_task(task, self.world, int(variation), int(seed))
        else:
            self.task = None
            self.world.reset()
        self._tick_count += 1
        self._shown_tick = self._tick_count
        self._wake()  # the new scene's objects may settle: it steps fast, then renders at rest
        header = Header(stamp=self._sim_time().to_msg(), frame_id=self._base_frame)
        self._clock_pub.publish(ClockMsg(clock=header.stamp))
        self._publish_obstacles(header)
        self._ground_truth_pub.publish(self._ground_truth(header))
        return self.task

    def _ground_truth(self, header: Header) -> SceneContext:
        """The task's objects (none without a task), base frame; kind and attributes as the task lists them."""
        msg = SceneContext(header=header, instruction=self.task.instruction if self.task else "",
                           table_height=TABLE_HEIGHT)
        for o in self.task.objects() if self.task else ():
            attributes = dict(o.attributes)
            d = DetectedObject(name=o.name, mark_id=-1, color=o.color or "", score=1.0, kind=attributes.pop("kind", ""),
                               attributes=[KeyValue(key=k, value=v) for k, v in sorted(attributes.items())])
            d.position.x, d.position.y, d.position.z = o.position
            d.extent.x, d.extent.y, d.extent.z = o.extent
            msg.objects.append(d)
        return msg

    def _publish_joint_state(self, header: Header) -> None:
        joints = self.world.robot.state()
        msg = JointState(header=header, name=[*panda.ARM_JOINT_NAMES, *panda.FINGER_JOINT_NAMES])
        msg.position = [*joints.joint_positions.tolist(), *joints.finger_positions.tolist()]
        # PandaState has no finger velocities; the executor needs them to see the hand settle.
        fingers = p.getJointStates(self.world.robot.body_id, list(panda.FINGER_JOINTS),
                                   physicsClientId=self.world.client)
        msg.velocity = [*joints.joint_velocities.tolist(), *(float(f[1]) for f in fingers)]
        self._joint_pub.publish(msg)

    def _publish_cameras(self, header: Header, frames: dict[str, CameraFrame]) -> None:
        depth_encoding = self.get_parameter("depth_encoding").value
        for name, frame in frames.items():
            rgb_pub, depth_pub, info_pub, depth_info_pub, pose_pub, optical_frame = self._camera_pubs[name]
            cam_header = Header(stamp=header.stamp, frame_id=optical_frame)
            depth = frame.depth if depth_encoding == "32FC1" else np.round(frame.depth * 1000.0).astype(np.uint16)
            rgb_pub.publish(numpy_to_image(frame.rgb, "rgb8", cam_header))
            depth_pub.publish(numpy_to_image(depth, depth_encoding, cam_header))
            info = camera_info_msg(frame.K, frame.depth.shape, cam_header)
            info_pub.publish(info)
            depth_info_pub.publish(info)  # aligned to colour: the same intrinsics
            pose_pub.publish(PoseStamped(header=header, pose=matrix_to_pose(frame.T_base_cam)))

    def _publish_obstacles(self, header: Header) -> None:
        markers = MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL)])
        markers.markers += [obstacle_marker(o, i, header) for i, o in enumerate(self.world.obstacles())]
        self._obstacle_pub.publish(markers)

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(SimBridgeNode, args)


if __name__ == "__main__":
    main()
