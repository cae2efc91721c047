"""The sensor inputs of the detector, GravMap and policy nodes: the latest checked camera frame
(colour, aligned depth, camera_info and pose matched by stamp) and the latest joint state.

A malformed message is reported on the node's status topic (throttled) and ignored: consumers only
ever see decoded, checked arrays. A camera frame's layout (encodings, sizes, K, pose) is checked on
arrival, its pixels are decoded (and depth checked for finite values) only when a consumer asks for
the frame: every node receives every frame, and most use few of them. ``wait(after=...)`` gives the
first input received after a moment (a request's arrival): the scene as it is now, not as it was
before the arm moved; or, given the node's clock at that moment, one stamped at or after it, which
may have arrived already: in simulation the bridge stamps a tick's messages with the tick's time and
publishes /clock first, so the tick's joint state or frame shows the world as it is (a wait for the
next one would cost 50 ms on average at rest, where the bridge publishes every other 50 ms tick).
Arrival order is the monotonic clock's; a wait's timeout counts the node's clock (simulated time in
simulation, gravmad_nodes.world_time), with the wall-clock guard against a stalled simulator.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState

from gravmad_core.motion import panda

from .conversions import (camera_matrix, check_depth, check_image, depth_to_metres, image_to_numpy, joint_arrays,
                          pose_to_matrix, stamp_to_ns)
from .world_time import STALL_TIMEOUT_S, WorldStalled, WorldTimer

JOINT_NAMES = (*panda.ARM_JOINT_NAMES, *panda.FINGER_JOINT_NAMES)
_KEEP_STAMPS = 4  # incomplete frames: the 4 whose first part arrived last are kept
# An input stamped further ahead of the node's clock at its receipt (a forged stamp, another clock)
# is fresh only by its arrival. Ahead at all happens: /clock and the tick's messages take different
# threads.
FUTURE_STAMP_NS = 100_000_000


def _stamp_ns(stamp: tuple[int, int]) -> int:
    """A (sec, nanosec) header stamp in nanoseconds, as conversions.stamp_to_ns of the message."""
    return stamp[0] * 1_000_000_000 + stamp[1]


class InputTimeout(Exception):
    """No fresh input within the timeout, or the simulator stalled; the message names the topics."""


def is_fresh(received: float, received_clock_ns: int, stamp_ns: int, after: float, after_ns: int | None) -> bool:
    """An input received at or after ``after`` (monotonic s), or stamped at or after ``after_ns``
    (the node's clock when asked) and not ahead of the node's clock at its receipt by more than
    FUTURE_STAMP_NS."""
    return received >= after or (after_ns is not None and after_ns <= stamp_ns <= received_clock_ns + FUTURE_STAMP_NS)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One matched frame. rgb (H, W, 3) uint8 or None when not subscribed; depth (H, W) float32 m
    (0 = no return); K (3, 3); T_base_cam (4, 4) optical frame in the base frame."""

    received: float  # time.monotonic() when the frame was complete
    received_clock_ns: int  # the node's clock then (simulated time in simulation)
    stamp: tuple[int, int]  # header stamp (sec, nanosec) shared by the parts
    rgb: np.ndarray | None
    depth: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray

    @property
    def stamp_ns(self) -> int:
        return _stamp_ns(self.stamp)


@dataclass(eq=False)
class _ArrivedFrame:
    """A complete frame whose layout passed the checks; its pixels are decoded on first use."""

    received: float
    received_clock_ns: int
    stamp: tuple[int, int]
    parts: dict[str, object]
    K: np.ndarray
    T_base_cam: np.ndarray
    frame: CameraFrame | None = None  # decoded
    bad: bool = False  # its pixels failed the checks (reported)

    @property
    def stamp_ns(self) -> int:
        return _stamp_ns(self.stamp)


@dataclass(frozen=True, eq=False)
class JointSample:
    """positions and velocities (9,) of panda_joint1..7 and the two fingers (rad, m)."""

    received: float  # time.monotonic() at receipt
    received_clock_ns: int  # the node's clock at receipt (simulated time in simulation)
    stamp_ns: int  # the message's header stamp
    positions: np.ndarray
    velocities: np.ndarray


class Latest:
    """The latest value with its receipt time, and a bounded wait for a fresh one."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value = None

    def set(self, value) -> None:
        with self._cond:
            self._value = value
            self._cond.notify_all()

    def get(self):
        with self._cond:
            return self._value

    def wait_newer(self, than: object, wall_timeout: float) -> None:
        """Returns once the value is not ``than`` (a newer one was set), or after ``wall_timeout``
        wall seconds."""
        with self._cond:
            self._cond.wait_for(lambda: self._value is not than, wall_timeout)

    def wait(self, fresh: Callable[[object], bool], timer: WorldTimer, timeout: float,
             stop: Callable[[], bool] | None):
        """The latest value once ``fresh(value)``; None after ``timeout`` s on ``timer`` or on stop;
        WorldStalled from the timer."""
        with self._cond:
            while self._value is None or not fresh(self._value):
                if timer.elapsed() >= timeout or (stop is not None and stop()):
                    return None
                self._cond.wait(0.05)
            return self._value


class CameraInput:
    """Subscribes to /<ns>/color/image_raw (if ``rgb``), /<ns>/aligned_depth_to_color/{image_raw,
    camera_info} and /<ns>/pose; keeps the latest complete, checked frame.

    Each subscription has a callback group of its own (as JointInput's): in one group, a part
    waiting while another was decoded made the executor take it again and again, a busy loop
    (rclpy 7.1.6 resubmits a callback its group refuses at once)."""

    def __init__(self, node: Node, namespace: str, report: Callable[..., None], rgb: bool = True) -> None:
        self.namespace = namespace
        self._report = report
        self._clock = node.get_clock()
        self._parts = {"depth": Image, "info": CameraInfo, "pose": PoseStamped} | ({"rgb": Image} if rgb else {})
        # stamp -> (arrival of its first part, parts). Evicted by arrival, not by stamp: parts
        # stamped in the future would otherwise outrank every real frame and never complete.
        self._pending: dict[tuple[int, int], tuple[float, dict[str, object]]] = {}
        self._lock = threading.Lock()
        self._order_lock = threading.Lock()  # frames become the latest in the order they completed
        self._pixel_lock = threading.Lock()  # a frame's pixels are decoded once
        self._latest = Latest()
        topics = {"rgb": "color/image_raw", "depth": "aligned_depth_to_color/image_raw",
                  "info": "aligned_depth_to_color/camera_info", "pose": "pose"}
        for part, msg_type in self._parts.items():
            node.create_subscription(msg_type, f"/{namespace}/{topics[part]}",
                                     lambda msg, part=part: self._on_part(part, msg), qos_profile_sensor_data,
                                     callback_group=MutuallyExclusiveCallbackGroup())

    def _on_part(self, part: str, msg: Image | CameraInfo | PoseStamped) -> None:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        with self._lock:
            _, parts = self._pending.setdefault(stamp, (time.monotonic(), {}))
            parts[part] = msg
            for old in sorted(self._pending, key=lambda k: self._pending[k][0])[:-_KEEP_STAMPS]:
                del self._pending[old]
            if len(parts) < len(self._parts):
                return
            self._pending.pop(stamp, None)  # it may just have been evicted
        with self._order_lock:
            try:
                arrived = self._check(stamp, parts, self._clock.now().nanoseconds)
            except ValueError as e:
                self._report(f"error: ignored a camera frame on /{self.namespace}: {e}", throttle=True)
                return
            self._latest.set(arrived)

    @staticmethod
    def _check(stamp: tuple[int, int], parts: dict[str, object], clock_ns: int) -> _ArrivedFrame:
        """The frame's layout checked: encodings, sizes, colour aligned to depth, K and pose."""
        depth = parts["depth"]
        check_depth(depth)
        if "rgb" in parts:
            msg = parts["rgb"]
            if msg.encoding not in ("rgb8", "bgr8"):
                raise ValueError(f"colour encoding {msg.encoding!r}; expected rgb8 or bgr8")
            check_image(msg)
            if (msg.height, msg.width) != (depth.height, depth.width):
                raise ValueError(f"colour {msg.width}x{msg.height} and depth {depth.width}x{depth.height} "
                                 "differ: depth must be aligned to colour")
        return _ArrivedFrame(time.monotonic(), clock_ns, stamp, parts, camera_matrix(parts["info"], (depth.height,
                             depth.width)), pose_to_matrix(parts["pose"].pose))

    def _decoded(self, arrived: _ArrivedFrame) -> CameraFrame | None:
        """The frame with its pixels decoded (once); None, reported, when they fail the checks."""
        with self._pixel_lock:
            if arrived.frame is None and not arrived.bad:
                try:
                    arrived.frame = self._decode(arrived)
                except ValueError as e:
                    arrived.bad = True
                    self._report(f"error: ignored a camera frame on /{self.namespace}: {e}", throttle=True)
            return arrived.frame

    @staticmethod
    def _decode(arrived: _ArrivedFrame) -> CameraFrame:
        parts = arrived.parts
        depth = depth_to_metres(parts["depth"])
        if not np.all(np.isfinite(depth)) or np.any(depth < 0):
            raise ValueError("depth has negative or non-finite values")
        rgb = None
        if "rgb" in parts:
            msg = parts["rgb"]
            rgb = image_to_numpy(msg)
            rgb = rgb[..., ::-1].copy() if msg.encoding == "bgr8" else rgb
        return CameraFrame(arrived.received, arrived.received_clock_ns, arrived.stamp, rgb, depth, arrived.K,
                           arrived.T_base_cam)

    def latest(self) -> CameraFrame | None:
        arrived = self._latest.get()
        return None if arrived is None else self._decoded(arrived)

    def wait(self, after: float, timeout: float, stop: Callable[[], bool] | None = None,
             stamp_ns: int | None = None, stall_timeout_s: float = STALL_TIMEOUT_S) -> CameraFrame:
        """The first frame received at or after ``after`` (monotonic s), or already one stamped at or
        after ``stamp_ns`` (is_fresh): the scene now, or the frame a caller has seen or a newer one.
        ``timeout`` counts the node's clock."""
        timer = WorldTimer(self._clock, stall_timeout_s)
        while True:  # a frame whose pixels fail the checks is passed over
            try:
                arrived = self._latest.wait(
                    lambda f: not f.bad and is_fresh(f.received, f.received_clock_ns, f.stamp_ns, after, stamp_ns),
                    timer, timeout, stop)
            except WorldStalled as e:
                raise InputTimeout(f"{e}, waiting for a camera frame on /{self.namespace}/...") from None
            if arrived is None:
                raise InputTimeout(f"no complete camera frame on /{self.namespace}/... within {timeout} s")
            frame = self._decoded(arrived)
            if frame is not None:
                return frame


class JointInput:
    """Subscribes to /joint_states; keeps the latest checked state of the arm and fingers."""

    def __init__(self, node: Node, report: Callable[..., None]) -> None:
        self._report = report
        self._clock = node.get_clock()
        self._latest = Latest()
        node.create_subscription(JointState, "/joint_states", self._on_joint_state, qos_profile_sensor_data,
                                 callback_group=MutuallyExclusiveCallbackGroup())

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            q, v = joint_arrays(msg, JOINT_NAMES)
        except ValueError as e:
            self._report(f"error: ignored a joint state: {e}", throttle=True)
            return
        self._latest.set(JointSample(time.monotonic(), self._clock.now().nanoseconds, stamp_to_ns(msg.header.stamp),
                                     q, v))

    def latest(self) -> JointSample | None:
        return self._latest.get()

    def wait_newer(self, than: JointSample | None, wall_timeout: float) -> None:
        """Returns once a joint state newer than ``than`` is in, or after ``wall_timeout`` wall s: a
        poll that wakes when the state changes (a sleep between polls made the executor see the
        arm arrive, and command the gripper, up to a poll period late)."""
        self._latest.wait_newer(than, wall_timeout)

    def wait(self, after: float, timeout: float, stop: Callable[[], bool] | None = None,
             stall_timeout_s: float = STALL_TIMEOUT_S, stamp_ns: int | None = None) -> JointSample:
        """The first joint state received at or after ``after`` (monotonic s), or already one stamped
        at or after ``stamp_ns`` (is_fresh); ``timeout`` counts the node's clock."""
        try:
            sample = self._latest.wait(lambda s: is_fresh(s.received, s.received_clock_ns, s.stamp_ns, after, stamp_ns),
                                       WorldTimer(self._clock, stall_timeout_s), timeout, stop)
        except WorldStalled as e:
            raise InputTimeout(f"{e}, waiting for joint states on /joint_states") from None
        if sample is None:
            last = self._latest.get()
            since = "none received yet" if last is None else f"the last {time.monotonic() - last.received:.1f} s ago"
            raise InputTimeout(f"no joint states on /joint_states within {timeout} s ({since}): is the arm (or the "
                               "sim bridge) running?")
        return sample
